"""Bounds for the controllers: Eq. 10 over E_q, Eqs. 41-43, Eqs. 26-33 and Eq. 44."""
import itertools

import numpy as np
import pytest
from conftest import ROBOTS

import generator
from generator import bounds
from generator.bounds import attach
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
    s = attach(simplify(m, 1, traj), errors=es, payload=(0.8, 1.2), friction_uncertainty=0.2)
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


# --- Eq. 41 for the adaptive laws (Section 3.3): V_max carries 1/2 theta~(0)^T P_theta theta~(0) ---

G0 = 9.81  # m/s^2, the shipped arm's gravity
# Table 1, link 3 (bartoszewicz3.toml): mass, first moment along x3, second moments int x^2, y^2, z^2 dm
M3, MX3, XX3, YY3, ZZ3 = 3.5, -0.3, 0.120, 0.0000563, 0.0000563
A2, A3 = 0.5, 0.6  # m, the DH lengths of links 2 and 3


def _scaled_arm(tmp_path, scale: float):
    """bartoszewicz3 built afresh with its third link's Table 1 entries times `scale` (not through K_last)."""
    from pathlib import Path

    text = (Path(generator.__file__).parent / "robots" / "bartoszewicz3.toml").read_text()
    old = "link = { mass = 3.5, first_moment = [-0.3, 0.0, 0.0], second_moment = [0.120, 0.0000563, 0.0000563] }"
    assert old in text
    new = (f"link = {{ mass = {M3 * scale!r}, first_moment = [{MX3 * scale!r}, 0.0, 0.0], "
           f"second_moment = [{XX3 * scale!r}, {YY3 * scale!r}, {ZZ3 * scale!r}] }}")
    path = tmp_path / f"arm{scale:g}.toml"
    path.write_text(text.replace(old, new).replace('name = "bartoszewicz3"', f'name = "arm{scale:g}"'.replace(".", "_")))
    return generator.exact_model(path, use_cache=False)


def _link3_terms() -> dict[tuple[str, str], float]:
    """Link 3's part of the exact coefficients that the zeta = 2 model keeps whole, by hand (Lagrange-Euler
    in the plane of joints 2 and 3, x' = x + a3 measured from joint 3): (coefficient, function) -> value."""
    xx = XX3 + 2 * A3 * MX3 + M3 * A3**2  # int x'^2 dm
    mx = MX3 + M3 * A3  # int x' dm
    inertia = xx + YY3  # int (x'^2 + y^2) dm about joint 3's axis
    b = A2 * mx
    return {("d22", "1"): M3 * A2**2 + inertia, ("d22", "cos(q3)"): 2 * b, ("d23", "1"): inertia, ("d23", "cos(q3)"): b,
            ("d33", "1"): inertia, ("h223", "sin(q3)"): -b, ("h233", "sin(q3)"): -b, ("h322", "sin(q3)"): b,
            ("g2", "cos(q2)"): G0 * M3 * A2, ("g2", "cos(q2 + q3)"): G0 * mx, ("g3", "cos(q2 + q3)"): G0 * mx}


def test_adaptive_error_set_adds_the_parameter_term_computed_by_hand(tmp_path):
    """Eq. 41 + 1/2 theta~^T P_theta theta~ on bartoszewicz3 at zeta = 2, P_theta = I, payload 0.8-1.2: the exact rows'
    parameter errors by hand from Table 1, the re-estimated rows' from arms rebuilt at 0.8 and 1.2, and V(0) by
    enumerating the initial-error vertices on those arms' own D."""
    from generator.control import make_gains
    from generator.control.adaptive import parameter_pattern
    from generator.control.factory import error_set_for, make_law

    m = generator.exact_model("bartoszewicz3")
    traj = generator.load_trajectory("bartoszewicz3_default")
    q0 = initial_position(traj)
    s = simplify(m, 2, traj)
    hand = _link3_terms()
    arms = {c: _scaled_arm(tmp_path, c) for c in (0.8, 1.2)}
    pattern = parameter_pattern(s)
    fits = dict(zip(s.simplified, s.fits))
    assert {(m.coefficients[r], m.basis[l]) for r, l in pattern if r not in fits} == set(hand)
    assert not np.any(m.B)  # no friction parameters on this arm
    V_theta, V_state = {}, {}
    for c, arm in arms.items():
        te = []
        for r, l in pattern:
            key = (m.coefficients[r], m.basis[l])
            if key in hand:  # kept whole: theta_hat(0) - theta = (1 - c) x link 3's part
                te.append((1.0 - c) * hand[key])
            else:  # re-estimated on its own functions for the plant at c, from the rebuilt arm's coefficients
                cols = list(fits[r])
                refit = s.metric.fit(cols, arm.K[r])
                te.append(s.K[r, l] - refit[cols.index(l)])
        te = np.array(te)
        V_theta[c] = 0.5 * float(te @ te)
        vertices = 0.2 * np.array(list(itertools.product((-1.0, 1.0), repeat=3)))
        sv = vertices / 4.0  # s = P_12 q_e with P_12 = I/4 and no initial velocity error
        V_state[c] = max(0.5 * (v @ arm.D(q0 + e) @ v + 4.0 * e @ e) for e, v in zip(vertices, sv))
    # the gravity terms carry most of it: 0.2 x 9.81 x (1.75, 1.8, 1.8) kg m
    assert 0.5 * 0.04 * G0**2 * (1.75**2 + 2 * 1.8**2) / V_theta[1.2] > 0.95
    expected = max(V_state[c] + V_theta[c] for c in arms)
    g = make_gains(3)
    es = error_set_for("adaptive", m, g, q0, 0.2, 0.0, s=s)
    # sums of ~20 products of O(20) numbers against a rebuilt model: rounding is ~1e-14 relative
    assert es.V_max == pytest.approx(expected, rel=1e-11)
    assert es.V_theta == pytest.approx(max(V_theta.values()), rel=1e-11)
    assert 18.9 < es.V_theta < 19.1 and es.V_max > 70 * bounds.error_set(m, q0, 0.2).V_max  # the 19 against 0.26
    assert np.allclose(es.radius, np.sqrt(2 * expected / 4.0), rtol=1e-11)
    # the law the factory builds carries that E_q and its bounds are taken over it
    law = make_law("adaptive", m, g, traj, 2)
    assert law.errors.V_max == es.V_max
    # P_theta scales the term: P_theta = 0.01 I gives a hundredth of it
    es_small = error_set_for("adaptive", m, make_gains(3, Ptheta=0.01), q0, 0.2, 0.0, s=s)
    assert es_small.V_theta == pytest.approx(0.01 * es.V_theta, rel=1e-12)


def test_exact_adaptive_parameter_term_by_hand():
    """The exact law's theta~(0) is (1 - c) times link 3's ten inertial parameters: mass, first moment and the
    inertia tensor about its frame (Table 1: I_xx = int (y^2 + z^2) dm, ...), armatures and friction untouched."""
    from generator.control import make_gains
    from generator.control.factory import error_set_for

    m = generator.exact_model("bartoszewicz3")
    q0 = initial_position(generator.load_trajectory("bartoszewicz3_default"))
    tensor = [YY3 + ZZ3, XX3 + ZZ3, XX3 + YY3]  # the off-diagonal products are zero
    norm2 = M3**2 + MX3**2 + sum(v * v for v in tensor)
    es = error_set_for("exact-adaptive", m, make_gains(3), q0)
    assert es.V_theta == pytest.approx(0.5 * 0.2**2 * norm2, rel=1e-12)
    assert es.V_max == pytest.approx(bounds.error_set(m, q0, 0.2, payload=(0.8, 1.2)).V_max + es.V_theta, rel=1e-12)
    # on an arm with armatures and friction those stay nominal: the PUMA 560's theta past its last link's ten
    from generator.control.exact_adaptive import true_parameters

    puma = generator.exact_model("puma560")
    extra = puma.theta[10 * puma.n :]
    assert np.count_nonzero(extra) > 0
    th = true_parameters(puma, 1.2)
    assert np.array_equal(th[10 * puma.n :], extra) and np.array_equal(th[: 10 * (puma.n - 1)], puma.theta[: 10 * (puma.n - 1)])
    assert np.array_equal(th[10 * (puma.n - 1) : 10 * puma.n], 1.2 * puma.theta[10 * (puma.n - 1) : 10 * puma.n])


def test_payload_error_set_covers_the_heavier_plant(tmp_path):
    """With a payload set, V(0) is taken on the plant's own D: at the heavy end it is above the nominal V_max."""
    m = generator.exact_model("bartoszewicz3")
    q0 = initial_position(generator.load_trajectory("bartoszewicz3_default"))
    heavy = _scaled_arm(tmp_path, 1.2)
    es = bounds.error_set(m, q0, 0.2, 0.1, payload=(0.8, 1.2))
    assert es.V_max == pytest.approx(bounds.error_set(heavy, q0, 0.2, 0.1).V_max, rel=1e-12)
    assert es.V_max > bounds.error_set(m, q0, 0.2, 0.1).V_max
    with pytest.raises(ValueError, match="theta_errors needs"):
        bounds.error_set(m, q0, 0.2, theta_errors=np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"expected \(2, d\)"):
        bounds.error_set(m, q0, 0.2, payload=(0.8, 1.2), theta_errors=np.zeros(3), Ptheta=1.0)


def test_adaptive_tube_leaves_the_joint_limits_and_says_so():
    """With the paper's P_theta = I the adaptive E_q reaches past bartoszewicz3's +-170 deg: tube_note names it."""
    from generator.control import make_gains
    from generator.control.factory import make_law, tube_note

    m = generator.exact_model("bartoszewicz3")
    traj = generator.load_trajectory("bartoszewicz3_default")
    law = make_law("adaptive", m, make_gains(3), traj, 2)
    qr = traj.sample(np.linspace(0, traj.tf, 2001))[0]
    reach_hi = qr.max(axis=0) + law.errors.radius
    assert np.any(reach_hi > np.radians(170.0))
    note = tube_note(law, traj)
    assert note is not None and "leaves the joint limits" in note and "parameter term" in note
    assert tube_note(make_law("robust", m, make_gains(3), traj, 2), traj) is None


def test_an_exact_laws_wide_tube_note_does_not_speak_of_bounds():
    """From 1.5 rad both tubes leave the limits; the robust law's bounds are taken over its tube, the exact law has
    none (issue 22: the Panda's exact law was warned about "the law's bounds")."""
    from generator.control import make_gains
    from generator.control.factory import make_law, tube_note

    m = generator.exact_model("bartoszewicz3")
    traj = generator.load_trajectory("bartoszewicz3_default")
    g = make_gains(3, dt=0.002)
    exact = tube_note(make_law("exact", m, g, traj, None, 1.5), traj, 1.5)
    robust = tube_note(make_law("robust", m, g, traj, 2, 1.5), traj, 1.5)
    assert "leaves the joint limits" in exact and "leaves the joint limits" in robust
    assert "bounds are taken" in robust and "bounds are taken" not in exact and "no bounds" in exact


def test_the_search_memo_is_keyed_by_everything_the_result_depends_on(monkeypatch):
    """search.MEMO keeps proved maxima per process: a tube of another shape, another trajectory with the
    same name and another budget must each be computed afresh, and equal what a search without the memo gives."""
    from dataclasses import replace

    from generator import search

    m = generator.exact_model("bartoszewicz3")
    traj = generator.load_trajectory("bartoszewicz3_default")
    dk = np.random.default_rng(5).normal(size=(4, m.p))  # errors whose maxima move with the tube
    shape = 0.05 * np.eye(m.n)
    first = search.TubeMax(m, traj, shape, times=51).both(dk)
    other_traj = replace(traj, _curve=replace(traj._curve, coef=traj._curve.coef * 1.1))
    # a budget of 10 evaluations cannot look at every cell: the bounds stay the triangle inequality's
    cases = [(traj, 2.0 * shape, {}), (other_traj, shape, {}), (traj, shape, {"TUBE_BUDGET": 10})]
    memoised = []
    for t, a, constants in cases:
        with monkeypatch.context() as mp:
            for k, v in constants.items():
                mp.setattr(search, k, v)
            memoised.append(search.TubeMax(m, t, a, times=51).both(dk))
    monkeypatch.setattr(search, "MEMO", 0)
    for (t, a, constants), got in zip(cases, memoised):
        with monkeypatch.context() as mp:
            for k, v in constants.items():
                mp.setattr(search, k, v)
            fresh = search.TubeMax(m, t, a, times=51).both(dk)
        assert np.array_equal(got.bound, fresh.bound) and np.array_equal(got.found, fresh.found)
        assert not np.array_equal(got.bound, first.bound)
    again = search.TubeMax(m, traj, shape, times=51).both(dk)  # without the memo: a recomputation equals the first
    assert np.array_equal(again.bound, first.bound) and np.array_equal(again.found, first.found)


def test_an_error_that_vanishes_along_the_trajectory_is_bounded_at_once(monkeypatch):
    """A trajectory that holds q2 at 0 and the error 1 - cos(q2) + sin(q2), zero all along it: found is 0, and the
    proof stops at cells below search.FLOOR of the triangle bound instead of halving them until the budget is spent
    (with the budget raised to 1e12 evaluations the search would not return without the floor)."""
    from generator import search
    from generator.trajectory import parse_trajectory

    monkeypatch.setattr(search, "BUDGET", 10**12)
    m = generator.exact_model("planar2")
    traj = parse_trajectory(b'kind = "quintic"\nwaypoints = [[0.0, 0.0], [1.0, 0.0], [0.0, 0.0]]\ndurations = [1.0, 1.0]\n',
                            "still.toml", "still", "toml")
    names = [str(b) for b in m.basis]
    dk = np.zeros((1, m.p))
    dk[0, names.index("1")], dk[0, names.index("cos(q2)")], dk[0, names.index("sin(q2)")] = 1.0, -1.0, 1.0
    mx = search.TrajectoryMax(m, traj).both(dk)
    assert mx.found[0] == 0.0
    assert 0.0 <= mx.bound[0] <= search.FLOOR * 3.0 * (1 + 1e-12)  # the triangle bound: |1| + |-1| + |1|
