"""Bounds for the controllers: Eq. 10 over E_q, Eqs. 41-43, Eqs. 26-33 and Eq. 44."""
import itertools

import numpy as np
import pytest
from conftest import ROBOTS

import generator
from generator import bounds
from generator.simplify import simplify

# Both sides of each comparison are maxima of the same smooth functions found by
# the same kind of search; 1e-12 of the coefficients' size covers rounding.
ROUND = 1e-12


@pytest.fixture(scope="module", params=ROBOTS)
def case(request):
    m = generator.exact_model(request.param)
    traj = generator.load_trajectory(generator.default_trajectory(request.param))
    return m, traj


def initial_position(traj):
    return traj.sample(0.0)[0]


def test_error_set_is_the_maximum_of_V_over_the_initial_errors(case):
    """V_max (Eq. 41) bounds V(0) at random initial errors and is attained (at a vertex)."""
    m, traj = case
    q0 = initial_position(traj)
    es = bounds.error_set(m, q0, 0.2, 0.1)
    rng = np.random.default_rng(4)
    qe = rng.uniform(-0.2, 0.2, (20000, m.n))
    qde = rng.uniform(-0.1, 0.1, (20000, m.n))

    def V(qe, qde):
        s = qde + qe / 4.0  # P_12 = P_qq^-1 Omega = I / 4
        return 0.5 * (np.einsum("ki,kij,kj->k", s, m.D(q0 + qe), s) + 4.0 * np.einsum("ki,ki->k", qe, qe))

    assert V(qe, qde).max() <= es.V_max
    vertices = np.array([v for v in itertools.product((-1.0, 1.0), repeat=2 * m.n)])
    assert V(0.2 * vertices[:, : m.n], 0.1 * vertices[:, m.n :]).max() == pytest.approx(es.V_max, rel=1e-12)
    base = 0.5 * 0.2**2 * 4 * m.n
    assert es.margin == pytest.approx((es.V_max - base) / base)
    # Eq. 42: E_q's extent per joint
    assert np.allclose(es.radius, np.sqrt(2 * es.V_max / 4))
    u = rng.normal(size=(1000, m.n))
    on_boundary = (u / np.linalg.norm(u, axis=1, keepdims=True)) @ es.shape.T
    assert np.allclose(0.5 * np.einsum("ki,ij,kj->k", on_boundary, es.Pqq, on_boundary), es.V_max)


def test_paper_setup_on_the_3dof_arm():
    """0.2 rad initial error, zero velocity error, P_qq = 4I, Omega = I: V_max = 0.24 + the small kinetic part."""
    m = generator.exact_model("bartoszewicz3")
    es = bounds.error_set(m, initial_position(generator.load_trajectory("bartoszewicz3_default")), 0.2)
    assert 0.24 < es.V_max < 0.24 * 1.1
    assert es.margin < 0.1  # Eq. 43 holds comfortably


def test_gains_are_validated():
    m = generator.exact_model("planar2")
    with pytest.raises(ValueError, match="Pqq.*positive definite"):
        bounds.error_set(m, np.zeros(2), 0.2, Pqq=[1.0, -1.0])
    with pytest.raises(ValueError, match="Omega.*2 diagonal entries"):
        bounds.error_set(m, np.zeros(2), 0.2, Omega=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match=">= 0"):
        bounds.error_set(m, np.zeros(2), -0.2)


def test_tracking_bounds_hold_over_the_tube(case):
    """Eq. 10: at 1e5 random (t, q_e in E_q) the error stays below Delta alpha_max, which is >= Eq. 9."""
    m, traj = case
    s = simplify(m, max(1, m.p // 8), traj)
    es = bounds.error_set(m, initial_position(traj), 0.1)
    big = bounds.tracking_bounds(s, es)
    assert np.all(big >= s.bounds["alpha"] - ROUND * np.abs(m.K).max())
    rng = np.random.default_rng(6)
    t = rng.uniform(0, traj.tf, 100_000)
    u = rng.normal(size=(len(t), m.n))
    u *= (rng.uniform(size=(len(t), 1)) ** (1 / m.n)) / np.linalg.norm(u, axis=1, keepdims=True)
    q = traj.sample(t)[0] + u @ es.shape.T
    err = np.abs(s.alpha(q) - m.alpha(q)).max(axis=0)
    assert np.all(err <= big + ROUND * np.abs(m.K).max())


def test_simplify_uses_the_widest_bounds_it_was_asked_for(case):
    m, traj = case
    es = bounds.error_set(m, initial_position(traj), 0.1)
    s = simplify(m, 1, traj, errors=es, payload=(0.8, 1.2), friction_uncertainty=0.2)
    assert s.bounds["source"] == "Eq. 44"
    D, h, G = generator.model.assemble(m, s.bounds["payload"])
    assert np.array_equal(s.bounds["D"], D) and np.array_equal(s.bounds["G"], G)
    assert np.allclose(s.bounds["C"], h @ m.robot.velocity_limits)  # Eq. 30
    assert np.allclose(s.bounds["B"], 0.2 * np.abs(m.B))
    # the payload set holds the nominal scale, so its maximum is at least the tube's; each bound sits
    # up to search.CELL_TOL above its own maximum, so the proved payload bound is compared with what
    # the tube search found (a value the error takes), not with the tube's bound
    assert np.all(s.bounds["payload"] >= s.bounds["Dalpha_found"] - ROUND * np.abs(m.K).max())
    assert np.all(s.bounds["payload"] >= s.bounds["payload_found"]) and np.all(s.bounds["Dalpha"] >= s.bounds["Dalpha_found"])


def test_payload_search_holds_at_fresh_points(case):
    """Eq. 44 (nominal estimates): |alpha(theta') - alpha_| at random times and mass scales in [0.8, 1.2]."""
    m, traj = case
    s = simplify(m, 1, traj)
    found = bounds.payload_search(s)
    rng = np.random.default_rng(9)
    worst = np.zeros(len(m.coefficients))
    for scale in rng.uniform(0.8, 1.2, 20):
        q = traj.sample(rng.uniform(0, traj.tf, 5000))[0]
        K = bounds.payload_scaled_K(s, scale)
        worst = np.maximum(worst, np.abs(m.phi(q) @ (K - s.K).T).max(axis=0))
    assert np.all(worst <= found + ROUND * np.abs(m.K).max())
    # at the nominal mass alone the search is Eq. 9
    assert np.allclose(bounds.payload_search(s, 1.0, 1.0), s.bounds["alpha"], rtol=1e-12, atol=ROUND * np.abs(m.K).max())


@pytest.mark.parametrize("refit", [False, True])
def test_the_k_m_shortcut_is_never_smaller_than_the_search(case, refit):
    m, traj = case
    for zeta in sorted({1, 2, 3, max(1, m.p // 8)} & set(range(1, m.p + 1))):
        s = simplify(m, zeta, traj)
        search = bounds.payload_search(s, 0.8, 1.2, refit=refit)
        shortcut = bounds.payload_shortcut(s, 0.8, 1.2, refit=refit)
        # the two come from separate maximum searches; the refinement settles each to ~1e-9
        assert np.all(shortcut >= search * (1 - 1e-9) - ROUND * np.abs(m.K).max()), zeta


def test_the_literal_k_m_factor_is_not_a_bound():
    """Why the shortcut splits the error: k_m * delta alpha falls below the search for puma560_3's g2 at zeta = 1."""
    m = generator.exact_model("puma560_3")
    s = simplify(m, 1, generator.load_trajectory("puma560_3_default"))
    r = m.coefficients.index("g2")
    assert 1.2 * s.bounds["alpha"][r] < bounds.payload_search(s, refit=True)[r]
    assert bounds.payload_shortcut(s, refit=True)[r] >= bounds.payload_search(s, refit=True)[r]


def test_workspace_has_no_tube():
    m = generator.exact_model("planar2")
    s = simplify(m, 1, workspace=True)
    with pytest.raises(ValueError, match="Eq. 10 needs the trajectory"):
        bounds.tracking_bounds(s, bounds.error_set(m, np.zeros(2), 0.1))


def test_the_split_evaluation_of_large_bases_is_the_direct_one(monkeypatch):
    """search._Halves (exp(i f.q) from two half tables, for large bases) forced on ur5: the same errors and tube maxima."""
    from generator import search

    m = generator.exact_model("ur5")
    traj = generator.load_trajectory("ur5_default")
    basis = search._Basis(m.decomposition.terms)
    dk, _ = basis.take(m.K)
    q = np.random.default_rng(3).uniform(-3.0, 3.0, (500, m.n))
    samples = search._Samples(basis, q, keep=False)
    direct = samples.errors(samples.plan(dk), 0, len(q))
    tube = search.tube_max(m, traj, m.K, 0.05 * np.eye(m.n), times=51)
    monkeypatch.setattr(search, "FACTOR", 0)
    monkeypatch.setattr(search, "COS", 1e6)  # the split always wins
    plan = samples.plan(dk)
    assert all(g.halves is not None for g in plan)
    scale = np.abs(dk).sum(axis=1).max()
    assert np.allclose(samples.errors(plan, 0, len(q)), direct, rtol=0.0, atol=1e-14 * scale)
    assert np.allclose(search.tube_max(m, traj, m.K, 0.05 * np.eye(m.n), times=51), tube, rtol=1e-12, atol=0.0)
