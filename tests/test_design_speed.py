"""The robust design's speed-up (issue 20) leaves its gains bit-identical, and `factory.with_gains` builds what
`make_law` builds."""
import json

import numpy as np
import pytest
from conftest import ROOT

from generator.control.design import design
from generator.control.factory import make_law, with_gains
from generator.control.gains import make_gains
from generator.model import exact_model
from generator.trajectory import default_trajectory, load_trajectory

# recorded by the code before the speed-up (the file names its command and commit): the design must give the same
# floats, so == and no tolerance
REFERENCE = json.loads((ROOT / "tests" / "data" / "design_gains.json").read_text())


def _setup(robot):
    m = exact_model(robot)
    return m, load_trajectory(default_trajectory(robot), m.robot)


@pytest.mark.parametrize("robot", sorted(REFERENCE["designs"]))
def test_robust_design_is_bit_identical_to_the_recorded_one(robot):
    ref = REFERENCE["designs"][robot]
    m, traj = _setup(robot)
    # without integral action, which came after the recording: the speed-up's path, and its floats, are what is tested
    d = design(m, traj, ref["dt"], law=ref["law"], integral=False)
    g = d.gains
    for field in ("W", "Pqq", "Omega"):
        assert getattr(g, field).tolist() == ref[field], field
    assert (g.boundary_layer, g.dt, g.dc1, g.ptheta_spec) == (ref["boundary_layer"], ref["dt"], ref["dc1"], ref["Ptheta"])
    assert (d.placed, d.fast, d.tracking_placed, d.layer_bound, d.floor) == \
        (ref["placed"], ref["fast"], ref["tracking_placed"], ref["layer_bound"], ref["floor"])


@pytest.mark.parametrize("law", ["robust", "adaptive"])
def test_with_gains_equals_a_fresh_make_law(law):
    # the design's second law: new gains on the first law's simplified model, against make_law's own build on them
    m, traj = _setup("planar2")
    first = make_law(law, m, make_gains(2, dc1="alternative"), traj)
    g = make_gains(2, W=60.0, Pqq=[[9.0, 1.0], [1.0, 7.0]], Omega=[[3.0, 0.5], [0.5, 2.0]], Ptheta=0.5,
                   dc1="alternative")
    new, fresh = with_gains(first, g, traj), make_law(law, m, g, traj)
    assert new.simplified is first.simplified  # reused, not simplified again
    for b in ("dD", "dC", "dG", "dB"):
        assert np.array_equal(getattr(new, b), getattr(fresh, b)), b
    assert np.array_equal(new.simplified.K, fresh.simplified.K)
    assert (new.errors.V_max, new.errors.radius.tolist()) == (fresh.errors.V_max, fresh.errors.radius.tolist())
    assert (new.gains, new.dc1, new.boundary_layer, new.k) == (g, fresh.dc1, fresh.boundary_layer, fresh.k)
    # the bounds changed with the gains: the test would not notice a with_gains that ignored them otherwise
    assert not np.array_equal(new.dD, first.dD) or not np.array_equal(new.dG, first.dG)


def test_with_gains_refuses_a_pruned_law():
    m, traj = _setup("planar2")
    pruned = make_law("robust", m, make_gains(2), traj, threshold=0.01)
    with pytest.raises(ValueError, match="with_gains"):
        with_gains(pruned, make_gains(2, W=50.0), traj)


@pytest.mark.parametrize("seed", range(6))
def test_round_head_takes_what_the_full_sort_takes(seed):
    # search._smallest_first replaces the branch-and-bound's full stable sort of its pool: a round must take the same
    # cells in the same order. Keys with many ties (cells of one row share bounds) and nearly sorted runs, NaN-free and
    # with NaN, rooms from one cell to the whole pool
    from generator import search

    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 50_000))
    key = np.round(rng.normal(size=n), int(rng.integers(0, 4)))
    if seed % 2:
        key[: n // 2] = np.sort(key[: n // 2])
    if seed == 5:
        key[rng.integers(0, n, 3)] = np.nan
    work = rng.integers(1, 40, size=n)
    full = np.argsort(key, kind="stable")
    for room in (0, 1, 2 * int(work.max()), int(0.01 * 2 * work.sum()), int(0.3 * 2 * work.sum()), 10 * int(work.sum())):
        head = search._smallest_first(key, work, lambda first: room)
        take = head[np.cumsum(2 * work[head]) <= room]
        assert np.array_equal(take, full[np.cumsum(2 * work[full]) <= room]), room
        assert np.array_equal(head, full[: len(head)])  # a prefix of the full order, not only the same take
