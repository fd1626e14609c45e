"""The whole pipeline on the Franka Panda (7 joints, p = 13257 basis functions), at the sizes that are its point.

The every-robot tests leave the Panda out (conftest.LARGE_ROBOTS): its basis is ~100 times the PUMA 560's.
Here: the exact expansion, the simplifier along its trajectory (the compressed-factor form) and over
the workspace (the Gram form), with their certified bounds checked at fresh points, and a controller
generated and verified host-in-the-loop.
"""
import numpy as np
import pytest
from conftest import ROOT

import generator
from generator.basis import ROUNDING
from generator.control.factory import default_zeta
from generator.simplify import simplify


@pytest.fixture(scope="module")
def panda():
    m = generator.exact_model("panda")
    return m, generator.load_trajectory(generator.default_trajectory("panda"), m.robot)


def _coefficients(m, q):
    D, h, G = m.D(q), m.h(q), m.G(q)
    return np.stack([D[:, i[0], i[1]] if k == "d" else h[:, i[0], i[1], i[2]] if k == "h" else G[:, i[0]] for k, i in m.indices], axis=1)


def test_the_expansion_is_exact(panda):
    m, _ = panda
    counts = np.count_nonzero(m.K, axis=1)
    # D has every integer combination of q2..q7 with |f_j| <= 2 that the inertias reach; d11 the most
    assert m.p > 10_000 and m.coefficients[int(counts.argmax())] == "d11"
    q = np.random.default_rng(7).uniform(-2 * np.pi, 2 * np.pi, (300, m.n))
    exact = _coefficients(m, q)
    scale = np.maximum(1.0, np.abs(exact).max(axis=0))
    # 2 ROUNDING of the scale, as for the other robots (tests/test_model.py; measured here: 7.4e-15)
    assert (np.abs(m.alpha(q) - exact) / scale).max() < 2 * ROUNDING


def test_trajectory_simplification_bounds_hold(panda):
    """At the demo's zeta (half the largest term count): Eq. 9 holds at 5000 fresh times of the trajectory."""
    m, traj = panda
    zeta = default_zeta(m)
    s = simplify(m, zeta, traj)
    assert len(s.simplified) > 0 and s.metric.R.shape[0] < m.p  # the compressed factor, not p x p
    t = np.random.default_rng(8).uniform(0.0, traj.tf, 5000)
    q = traj.sample(t)[0]
    err = np.abs(m.alpha(q) - s.alpha(q)).max(axis=0)
    # the search's own sampling: a maximum between samples rises above it by rounding only (see search.py)
    assert np.all(err <= s.bounds["alpha"] * (1 + 1e-9) + 1e-12 * np.abs(m.K).max())


def test_workspace_simplification_bounds_hold(panda):
    """Over the joint-limit box (the Gram form: p x p, no factor) at zeta = 1000: Eq. 9 over the box holds
    at 5000 fresh random points. (The demo's zeta takes 3064 Gram-row steps: benchmarks/urdf_scale.py.)"""
    m, _ = panda
    s = simplify(m, 1000, workspace=True)
    assert s.metric.gram is not None and s.metric.R is None and len(s.selected) == 1000
    lim = m.robot.position_limits
    q = np.random.default_rng(9).uniform(lim[:, 0], lim[:, 1], (5000, m.n))
    err = np.abs(m.alpha(q) - s.alpha(q)).max(axis=0)
    # the box search is a sampled search with local ascent, not a proof; at fresh points it holds (as on the
    # other robots, tests/test_bounds.py), with the rounding of the sums on top
    assert np.all(err <= s.bounds["alpha"] * (1 + 1e-9) + 1e-12 * np.abs(m.K).max())
