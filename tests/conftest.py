import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

import generator  # noqa: E402

ROBOTS = generator.shipped_robots()


@pytest.fixture(scope="session", params=ROBOTS)
def model(request):
    return generator.exact_model(request.param)


def random_states(robot, count, seed):
    """Positions inside the joint limits, velocities and accelerations up to twice their limits."""
    import numpy as np

    rng = np.random.default_rng(seed)
    lim = robot.position_limits
    q = rng.uniform(lim[:, 0], lim[:, 1], (count, robot.n))
    qd = rng.uniform(-2, 2, (count, robot.n)) * robot.velocity_limits
    qdd = rng.uniform(-2, 2, (count, robot.n)) * robot.acceleration_limits
    return q, qd, qdd
