"""The whole pipeline on the Franka Panda (7 joints, p = 13257 basis functions), at the sizes that are its point.

The every-robot tests leave the Panda out (conftest.LARGE_ROBOTS): its basis is ~100 times the PUMA 560's.
Here: the exact expansion, the simplifier along its trajectory (the compressed-factor form) and over
the workspace (the Gram form), with their proved bounds checked at fresh points, and a table-form
controller compiled, counted and checked against the law (the whole `zetagen verify` at the demo's
zeta, with the closed loop and the sanitizers, takes minutes: benchmarks/panda_controller.py).
"""
import numpy as np
import pytest
from conftest import ROOT, needs_verify

import generator
from generator.basis import ROUNDING
from generator.control.factory import default_zeta
from generator.simplify import simplify

# one worker runs this file: its module fixtures are built once (pyproject: --dist loadgroup)
pytestmark = pytest.mark.xdist_group("panda")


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
    # a proved bound (search.SubspaceTrajectoryMax): no fresh value exceeds it beyond the rounding of
    # evaluating alpha - alpha_ itself (a sum of some 10^4 terms: 1e-12 of the coefficients' size)
    assert np.all(err <= s.bounds["alpha"] + 1e-12 * np.abs(m.K).max())
    rows = list(s.simplified)
    # and it is tight: within 2 % of the largest value the search evaluated (measured: 0.9 % on the rows that
    # matter), plus 1e-3 of the largest row's bound, the search's absolute resolution: with the exact transform
    # constants (issue 21) two rows of 7.8e-9 (1/39 of the largest, 3.0e-7) are 3.6 % above their found value, a
    # gap of 2.8e-10 that no row's tightness is about
    b, f = s.bounds["alpha"][rows], s.bounds["alpha_found"][rows]
    assert np.all(b >= f)
    assert np.all(b - f <= 0.02 * f + 1e-3 * f.max()), np.max((b - f) / f)


@pytest.fixture(scope="module")
def workspace(panda):
    """The workspace simplification at zeta = 1000 (the demo's 3064 takes 100 s: benchmarks/panda_controller.py)."""
    return simplify(panda[0], 1000, workspace=True)


def test_workspace_simplification_bounds_hold(panda, workspace):
    """Over the joint-limit box (the Gram form: p x p, no factor) at zeta = 1000: Eq. 9 over the box holds
    at 5000 fresh random points."""
    m, _ = panda
    s = workspace
    assert s.metric.gram is not None and s.metric.R is None and len(s.selected) == 1000
    lim = m.robot.position_limits
    q = np.random.default_rng(9).uniform(lim[:, 0], lim[:, 1], (5000, m.n))
    err = np.abs(m.alpha(q) - s.alpha(q)).max(axis=0)
    # a proved bound (search.BoxMax: its cells' budget spent, looser than along the trajectory, see
    # docs/bounds.md): no fresh value exceeds it beyond the rounding of evaluating alpha - alpha_ itself
    assert np.all(err <= s.bounds["alpha"] + 1e-12 * np.abs(m.K).max())
    assert np.all(s.bounds["alpha"] >= s.bounds["alpha_found"])


@needs_verify
def test_a_table_form_controller_compiles_counts_and_computes_the_law(panda, workspace, tmp_path):
    """The robust law on the workspace simplification at zeta = 1000 (ONE step of some 10^5 multiply-adds):
    `--tables auto` takes the table form; the C passes the strict gcc and clang compiles, the instrumented
    build executes exactly report.json's counts, and the compiled step gives the Python law's torques to
    1e-10 relative at the trajectory's states and random ones (verify's torque check). The whole
    `zetagen verify` at the demo's zeta, closed loop and sanitizers included: benchmarks/panda_controller.py."""
    from firmware_sim.cbuild import CController
    from generator.app.verify import check_compilers, check_op_count, check_torques
    from generator.control import load_gains, make_gains
    from generator.control.factory import law_bounds, simplified_law
    from generator.emit import render, write

    m, traj = panda
    g0 = load_gains(str(ROOT / "docs" / "examples" / "panda_gains.toml"), m.n)
    g = make_gains(m.n, g0.W, g0.Pqq, g0.Omega, g0.ptheta_spec, 0.001, g0.boundary_layer, g0.payload_range, g0.source)
    law = simplified_law("robust", workspace, g, law_bounds("robust", workspace, g, None), None, None, "alternative")
    gen = render(law, "robust", "double", None, None)
    assert gen.report["form"] == "basis-table" and gen.report["ops"]["total"] > 50_000
    write(gen, tmp_path)
    checks = {c.name: c for c in check_compilers(tmp_path, gen.prefix)}
    assert set(checks) == {"gcc strict", "clang strict", "cortex-m4 build", "no allocator"}
    assert all(c.passed is True for c in checks.values()), checks
    count = check_op_count(tmp_path, gen.report)
    assert count.passed, count.detail
    torques = check_torques(CController(tmp_path, gen.prefix), law, traj, m, "double", np.random.default_rng(10))
    assert torques.passed, torques.detail
