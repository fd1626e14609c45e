"""The control laws (Section 3), the plant, the sampled-data loop and its linearised check."""
import casadi as ca
import numpy as np
import pytest
from conftest import PRISMATIC_ROBOT, PRISMATIC_VARIANTS, ROBOTS, ROOT, dynamics_rounding, random_states, term_scale

import generator
from firmware_sim.loop import simulate
from firmware_sim.plant import Plant
from firmware_sim.runs import run
from generator.control.factory import make_law
from firmware_sim.sampled import check, stability_limit
from generator import bounds as eqs
from generator.control import LAWS, ExactAdaptiveLaw, lyapunov, load_gains, make_gains
from generator.dynamics import last_link
from generator.errors import InputError
from generator.recursive import inverse_dynamics
from generator.robot import load_robot, parse_robot


@pytest.fixture(scope="module")
def arm():
    return generator.exact_model("bartoszewicz3"), generator.load_trajectory("bartoszewicz3_default")


def V_of(m, g, cl):
    D = m.D(cl.q)
    return np.array([lyapunov(D[k], g, cl.qe[k], cl.qde[k]) for k in range(len(cl.t))])


@pytest.mark.parametrize("name", ROBOTS)
def test_recursive_dynamics_is_the_exact_model(name):
    """The plant's recursion equals the Lagrange-Euler model (and its theta scaling of the last link) to rounding."""
    m = generator.exact_model(name)
    n = m.n
    q, qd, qdd = (ca.SX.sym(k, n) for k in ("q", "qd", "qdd"))
    Q, QD, QDD = random_states(m.robot, 40, 11)
    for scale in (1.0, 1.2):
        f = ca.Function("id", [q, qd, qdd], [inverse_dynamics(m.robot, q, qd, qdd, scale)])
        theta = m.theta.copy()
        theta[last_link(n)] *= scale
        s = m.symbolic
        ref = np.array(ca.Function("t", [s.q, s.qd, s.qdd, s.theta], [s.tau - s.B @ s.qd]).map(40)(Q.T, QD.T, QDD.T, theta)).T
        got = np.array(f.map(40)(Q.T, QD.T, QDD.T)).T
        assert np.abs(got - ref).max() <= 1e-12 * np.abs(ref).max()
    plant = Plant(m)
    tau = m.tau(Q, QD, QDD)
    rounding = dynamics_rounding(m)
    for k in range(5):
        xd = plant.derivative(np.concatenate([Q[k], QD[k]]), tau[k])
        # the two dynamics differ by rounding (dynamics_rounding x term_scale per joint), which D^-1 carries into
        # qdd, plus the solve's own n cond(D) u (measured: 2.4e-15 of |qdd|; the former limit was 1e-9)
        D = m.D(Q[k])
        tol = (np.linalg.norm(np.linalg.inv(D), 2) * np.sqrt(n) * rounding * term_scale(m, Q[k], QD[k], QDD[k])
               + n * np.linalg.cond(D) * 2.0**-53 * np.abs(QDD[k]).max())
        assert np.abs(xd[n:] - QDD[k]).max() <= tol


def test_plant_interval_is_repeated_steps(arm):
    m, _ = arm
    p = Plant(m, 1.1)
    x = np.r_[0.3, -0.2, 0.5, 0.1, 0.0, -0.3]
    tau = np.array([1.0, 20.0, 5.0])
    y = x.copy()
    for _ in range(7):
        y = p.step(y, tau, 1e-3)
    assert np.array_equal(p.advance(x, tau, 1e-3, 7), y)



def test_plants_share_their_functions_only_by_content(arm, tmp_path):
    """Plants of one robot's content and payload scale share their CasADi functions (firmware_sim.plant._BUILT), so a
    second plant costs no symbolic build; and the shared functions give, bit for bit, what a plant built alone gives
    (with the memo off). Another payload scale, another robot content or an actuation get their own."""
    import firmware_sim.plant as P

    m, _ = arm
    x = np.r_[0.3, -0.2, 0.5, 0.1, 0.0, -0.3]
    tau = np.array([1.0, 20.0, 5.0])
    a, b = Plant(m, 1.2), Plant(generator.exact_model("bartoszewicz3"), 1.2)  # another model object, the same content
    assert a._step is b._step and a._advance is b._advance
    mp = pytest.MonkeyPatch()
    mp.setattr(P, "PLANTS", 0)
    mp.setattr(P, "_BUILT", type(P._BUILT)())
    try:
        alone = Plant(m, 1.2)
        assert alone._step is not a._step
        assert np.array_equal(alone.advance(x, tau, 1e-3, 3), b.advance(x, tau, 1e-3, 3))
    finally:
        mp.undo()
    assert Plant(m, 1.0)._step is not a._step
    text = (ROOT / "generator" / "robots" / "bartoszewicz3.toml").read_text()
    assert text.count("viscous_friction = [0.0, 0.0, 0.0]") == 1
    other = tmp_path / "bartoszewicz3.toml"  # the same arm with viscous friction: another content, another B
    other.write_text(text.replace("viscous_friction = [0.0, 0.0, 0.0]", "viscous_friction = [0.5, 0.5, 0.5]"))
    c = Plant(generator.exact_model(str(other)), 1.2)
    assert c._step is not a._step and not np.array_equal(c.advance(x, tau, 1e-3, 3), a.advance(x, tau, 1e-3, 3))
    assert Plant(m, 1.2, actuation=lambda z, t: t)._step is not a._step


def test_gains_solve_p12_and_k_once_and_read_only():
    """A step reads P_12 (and the laws K) from the gains: solved once, the value Eq. 12 and 16 give, and read-only
    (a caller writing into the shared array would change every later step of every law on these gains)."""
    g = make_gains(3, W=[[40.0, 1.0, 0.0], [1.0, 30.0, 0.0], [0.0, 0.0, 20.0]], Pqq=[[4.0, 1.0, 0.0], [1.0, 3.0, 0.0], [0.0, 0.0, 2.0]],
                   Omega=[[2.0, 0.5, 0.0], [0.5, 1.0, 0.0], [0.0, 0.0, 1.0]])
    assert g.P12 is g.P12 and g.feedback is g.feedback
    assert np.array_equal(g.P12, np.linalg.solve(g.Pqq, g.Omega))
    assert np.array_equal(g.feedback, g.W + g.Pqq @ np.linalg.solve(g.Omega, g.Pqq))
    for a in (g.P12, g.feedback):
        with pytest.raises(ValueError, match="read-only"):
            a[0, 0] = 1.0


def test_all_laws_agree_when_nothing_is_simplified(model):
    """At zeta = p with nominal parameters, the five laws give the same torque (to rounding)."""
    m = model
    traj = generator.load_trajectory(generator.default_trajectory(m.robot.name))
    g = make_gains(m.n)
    qr, qdr, qddr = traj.sample(1.0)
    q, qd = qr + 0.1, qdr - 0.2
    taus = []
    for name in LAWS:
        law = make_law(name, m, g, traj, zeta=m.p)
        taus.append(law.step(law.initial_state(), q, qd, qr, qdr, qddr))
    for t in taus[1:3]:  # exact-adaptive, simplified (its bounds are zero at zeta = p)
        assert np.allclose(t, taus[0], rtol=1e-10, atol=1e-10)
    # robust and adaptive add the payload-set terms: dC1 = k I and the sign term (left out by smooth=True)
    sv = qd - qdr + g.P12 @ (q - qr)
    for name in ("robust", "adaptive"):
        law = make_law(name, m, g, traj, zeta=m.p)
        smooth = law.step(law.initial_state(), q, qd, qr, qdr, qddr, smooth=True)
        assert np.allclose(smooth, taus[0] - law.k * sv, rtol=1e-10, atol=1e-10)


def test_exact_law_decreases_V_when_sampled_finely(arm):
    """h = T_s = 1 ms: V (Eq. 12) decreases at every sample."""
    m, traj = arm
    g = make_gains(3, dt=0.001)
    cl, _ = run("exact", m, g, traj, 3.0)
    V = V_of(m, g, cl)
    assert np.all(np.diff(V) < 0)


def test_simplified_law_decreases_V_within_its_bounds(arm):
    """With the Eq. 10 bounds over E_q, V falls over every 20 ms (the sign term chatters from sample to sample at 1 ms)."""
    m, traj = arm
    g = make_gains(3, dt=0.001)
    cl, _ = run("simplified", m, g, traj, 3.0)
    V = V_of(m, g, cl)
    assert np.all(np.diff(V[::20]) < 0)
    assert np.diff(V).max() < 0.01 * V[0]  # and never jumps by more than 1% of where it started


def test_slow_mode_is_the_measured_decay_rate(arm):
    """Paper's gains: slow eigenvalue about -(P12 - Pqq/K) = -0.179 1/s; the error decays at that rate within 10 %."""
    m, traj = arm
    g = make_gains(3, dt=0.002)
    predicted = -(0.25 - 4.0 / 56.0)
    c = check(Plant(m), make_law("exact", m, g, traj), traj, 0.002, points=11)
    assert c.slow == pytest.approx(predicted, rel=0.05)
    cl, _ = run("exact", m, g, traj, 20.0)
    worst = np.abs(cl.qe).max(axis=1)
    keep = cl.t >= 5.0  # after the fast transient and the motion
    rate = np.polyfit(cl.t[keep], np.log(worst[keep]), 1)[0]
    assert rate == pytest.approx(predicted, rel=0.10)


def test_fast_gains_converge_within_two_seconds(arm):
    """P_12 = 4I (Omega = 16I): every |q_e| below 0.01 rad within 2 s from 0.2 rad."""
    m, traj = arm
    g = make_gains(3, Omega=16.0, dt=0.002)
    cl, s = run("exact", m, g, traj, 4.0)
    assert s.converged_at is not None and s.converged_at <= 2.0


def test_sampled_check_agrees_with_simulation_on_both_sides(arm):
    m, traj = arm
    law_at = lambda ts: make_law("exact", m, make_gains(3, dt=ts), traj)  # noqa: E731
    limit = stability_limit(Plant(m), law_at(0.004), traj, points=11)
    assert 0.004 < limit < 0.008  # 5.6 ms for this arm and the paper's gains
    for ts, stable in ((round(0.8 * limit, 4), True), (round(1.25 * limit, 4), False)):
        assert check(Plant(m), law_at(ts), traj, ts, points=11).stable == stable
        cl = simulate(Plant(m), law_at(ts).step, traj, 8.0, ts, ts / 10, 0.2)
        late = np.abs(cl.qe[cl.t >= 6.0]).max() if not cl.diverged else np.inf
        # stable: the slow mode has taken 0.2 rad to ~0.07 rad; unstable: the fast mode grows past the start
        assert (late < 0.1) == stable, (ts, late)


def test_exact_adaptive_keeps_V1_decreasing(arm):
    """Eq. 24 with the true parameters of a 1.2x payload: V1 does not increase, theta_e stays bounded."""
    m, traj = arm
    g = make_gains(3, dt=0.001)
    law = ExactAdaptiveLaw(m, g)
    truth = m.theta.copy()
    truth[20:30] *= 1.2
    state = law.initial_state()
    cl = simulate(Plant(m, 1.2), law.step, traj, 3.0, 0.001, 0.001, 0.2, state=state)
    the = np.array(cl.states) - truth
    V1 = V_of(m, g, cl) + 0.5 * np.einsum("ki,ki->k", the, the)
    assert np.all(np.diff(V1) <= 0)
    assert np.linalg.norm(the, axis=1).max() <= np.sqrt(2 * V1[0])


def test_simplified_adaptive_keeps_V1_from_rising(arm):
    """Eq. 48 with the re-estimated simplified parameters of a 1.2x payload: V1 falls over every 50 ms."""
    m, traj = arm
    g = make_gains(3, dt=0.001)
    law = make_law("adaptive", m, g, traj)
    s = law.simplified
    truth = law.parameters(eqs.refitted(s, eqs.payload_scaled_K(s, 1.2)), m.B)
    state = law.initial_state()
    cl = simulate(Plant(m, 1.2), law.step, traj, 3.0, 0.001, 0.001, 0.2, state=state)
    the = np.array(cl.states) - truth
    V1 = V_of(m, g, cl) + 0.5 * np.einsum("ki,ki->k", the, the)
    assert np.all(np.diff(V1[::50]) < 0)
    assert np.diff(V1).max() < 1e-4 * V1[0]
    assert np.linalg.norm(the, axis=1).max() <= np.sqrt(2 * V1[0])


@pytest.mark.parametrize("name", LAWS)
def test_laws_reject_bad_inputs(arm, name):
    m, traj = arm
    law = make_law(name, m, make_gains(3), traj)
    st = law.initial_state()
    good = np.zeros(3)
    with pytest.raises(ValueError, match=r"qd has shape \(2,\); expected \(3,\)"):
        law.step(st, good, np.zeros(2), good, good, good)
    with pytest.raises(ValueError, match="qr = .*non-finite"):
        law.step(st, good, good, np.array([0.0, np.nan, 0.0]), good, good)


def test_gains_files(tmp_path):
    def gains(text):
        p = tmp_path / "g.toml"
        p.write_text(text)
        return load_gains(p, 3)

    g = gains('W = 20\nPqq = [4, 5, 6]\nOmega = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\ndt = 0.002\nboundary_layer = 0.05\npayload_range = [0.9, 1.1]\n')
    assert np.allclose(g.W, 20 * np.eye(3)) and np.allclose(np.diag(g.P12), [0.25, 0.2, 1 / 6])
    assert g.dt == 0.002 and g.boundary_layer == 0.05 and g.payload_range == (0.9, 1.1)
    cases = [("Wx = 1\n", "Wx"), ("W = -1\n", "positive definite"), ("Pqq = [1, 2]\n", "3 diagonal entries"),
             ("Pqq = [[2, 1.9, 0], [1.9, 2, 0], [0, 0, 1]]\n", "nonnegative entries"), ("dt = 0\n", "dt"),
             ("payload_range = [1.2, 0.8]\n", "payload_range"), ("W = [\n", "valid TOML")]
    for text, what in cases:
        with pytest.raises(InputError, match=what) as e:
            gains(text)
        assert str(tmp_path / "g.toml") in str(e.value) and "\n" not in str(e.value)


def test_the_alternative_to_dC1_below_Eq_40(arm):
    """dc1="alternative" replaces -k I s by -SG(s) dC |s|; the rest of Eq. 34 is the same."""
    m, traj = arm
    from generator.control import SimplifiedLaw

    s = generator.simplify(m, 2, traj)
    g = make_gains(3)
    a, b = SimplifiedLaw(s, g), SimplifiedLaw(s, g, dc1="alternative")
    qr, qdr, qddr = traj.sample(0.7)
    q, qd = qr + np.array([0.05, -0.02, 0.1]), qdr + np.array([0.3, 0.1, -0.2])
    sv = qd - qdr + g.P12 @ (q - qr)
    diff = b.step(None, q, qd, qr, qdr, qddr) - a.step(None, q, qd, qr, qdr, qddr)
    assert a.k > s.bounds["C"].sum()
    assert np.allclose(diff, a.k * sv - np.sign(sv) * (s.bounds["C"] @ np.abs(sv)), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name", ROBOTS)
def test_slotine_li_recursion_is_a_valid_factorisation(name):
    """With v = qd and a = qdd it is the exact model; its D is the model's; Ddot - 2 C~ is skew-symmetric."""
    from generator.recursive import slotine_li_terms

    m = generator.exact_model(name)
    n = m.n
    q, qd, a, v = (ca.SX.sym(k, n) for k in ("q", "qd", "a", "v"))
    y = slotine_li_terms(m.robot, m.B, q, qd, a, v)
    f = ca.Function("f", [q, qd, a, v], [y, ca.jacobian(y, v), ca.jacobian(y, a)])
    Q, QD, QDD = random_states(m.robot, 10, 4)
    for k in range(10):
        tau, Cv, Da = (np.array(x) for x in f(Q[k], QD[k], QDD[k], QD[k]))
        assert np.allclose(tau.ravel(), m.tau(Q[k], QD[k], QDD[k]), rtol=1e-12, atol=1e-10)
        assert np.allclose(Da, m.D(Q[k]), rtol=1e-12, atol=1e-12)
        C = Cv  # y is linear in v through C~(q, qd) v alone
        eps = 1e-6
        Ddot = (m.D(Q[k] + eps * QD[k]) - m.D(Q[k] - eps * QD[k])) / (2 * eps)
        N = Ddot - 2 * C
        # central differences: 1e-9 of the entries' size covers their truncation and rounding
        assert np.abs(N + N.T).max() <= 1e-7 * max(1.0, np.abs(Ddot).max())


_VARIANTS = {  # the prismatic arm, and with the first joint prismatic, tilted, or gravity across its axis
    **PRISMATIC_VARIANTS,
    "gravity": PRISMATIC_ROBOT.replace("gravity = [0.0, 0.0, -9.81]", "gravity = [1.0, 2.0, -9.81]"),
}


@pytest.mark.parametrize("name", ROBOTS + sorted(_VARIANTS))
def test_regrouped_inertias_give_the_same_terms(name):
    """base_bodies changes neither D a + C~ v + G (v != qd) nor the Christoffel terms, and zeroes constants."""
    from generator.recursive import base_bodies, christoffel_terms, slotine_li_terms

    robot = parse_robot(_VARIANTS[name].encode(), f"{name}.toml") if name in _VARIANTS else load_robot(name)
    n = robot.n
    assert [j.kind for j in robot.joints][:1] == (["prismatic"] if name == "pp" else ["revolute"])
    B = np.zeros((n, n))
    q, qd, a, v = (ca.SX.sym(k, n) for k in ("q", "qd", "a", "v"))
    full, base = robot.bodies(), base_bodies(robot)
    f = ca.Function("f", [q, qd, a, v], [slotine_li_terms(robot, B, q, qd, a, v, full), slotine_li_terms(robot, B, q, qd, a, v),
                                         christoffel_terms(robot, B, q, qd, a, v)])
    Q, QD, QDD = random_states(robot, 20, 5)
    V = random_states(robot, 20, 6)[1]
    for k in range(20):
        ref, sl, ch = (np.array(x).ravel() for x in f(Q[k], QD[k], QDD[k], V[k]))
        # the same sums in another order: rounding only (1e-12 of the largest torque)
        assert np.abs(sl - ref).max() <= 1e-12 * np.abs(ref).max()
        if k < 3:  # v = qd: the Christoffel form, on the same regrouped inertias, gives the model's torque too
            r2, _, c2 = (np.array(x).ravel() for x in f(Q[k], QD[k], QDD[k], QD[k]))
            assert np.abs(c2 - r2).max() <= 1e-12 * np.abs(r2).max()
    def nonzero(bodies):  # the constants the recursion multiplies by
        return sum(np.count_nonzero(np.triu(b.inertia_origin)) + np.count_nonzero(b.first_moment) + (b.mass != 0) for b in bodies)

    assert nonzero(base) < nonzero(full)


def test_slotine_li_law_decreases_V(arm):
    """The exact law with the recursion's factorisation keeps V decreasing (h = T_s = 1 ms)."""
    m, traj = arm
    g = make_gains(3, dt=0.001)
    law = make_law("exact", m, g, traj, coriolis="slotine-li")
    cl, _ = run("exact", m, g, traj, 2.0, law=law)
    assert np.all(np.diff(V_of(m, g, cl)) < 0)


def test_adaptive_tube_warning_on_the_command_line():
    """`zetagen simulate --law adaptive` with the paper's P_theta = I says on stderr that E_q (Eq. 41 with the
    parameter term) leaves the joint limits; the exact law's E_q stays inside and draws no such line."""
    import subprocess
    import sys

    from conftest import ROOT

    def zetagen(*args):
        return subprocess.run([sys.executable, "-m", "generator", *args], cwd=ROOT, capture_output=True, text=True)

    out = zetagen("simulate", "bartoszewicz3", "--law", "adaptive", "--zeta", "2", "--dt", "0.002", "--t-final", "0.05")
    assert out.returncode == 0, out.stderr
    line = next(l for l in out.stderr.splitlines() if "E_q" in l)
    assert "parameter term" in line and "leaves the joint limits" in line and "Eq. 43 ratio" in line
    quiet = zetagen("simulate", "bartoszewicz3", "--law", "exact", "--dt", "0.002", "--t-final", "0.05")
    assert quiet.returncode == 0 and "E_q" not in quiet.stderr, quiet.stderr


@pytest.mark.parametrize("robot, name", [("bartoszewicz3", "adaptive"), ("bartoszewicz3", "exact-adaptive"),
                                         ("puma560", "exact-adaptive")])
def test_estimates_envelope_is_the_lyapunov_ball_of_the_adaptive_V_max(robot, name):
    """The fixed-point envelope of the estimates is [min theta - r, max theta + r] over the payload set with
    r = sqrt(2 V_max / lambda_min(P_theta)), V_max Eq. 41 with the parameter term (Eq. 48: V_1 does not grow);
    theta at the ends from the plant's parameters directly: the last link's ten scaled, the rest nominal."""
    from generator.control.factory import law_error_set
    from generator.fixed import envelope

    m = generator.exact_model(robot)
    traj = generator.load_trajectory(generator.default_trajectory(robot), m.robot)
    g = make_gains(m.n, dt=0.002, Ptheta=0.5)
    law = make_law(name, m, g, traj, 2 if robot == "bartoszewicz3" else None)
    es = law_error_set(law, traj.sample(0.0)[0])
    assert es.V_theta > 0 and es.V_max > es.V_theta
    lo, hi = envelope(law, traj)["theta"]
    r = np.sqrt(2 * es.V_max / 0.5)
    if name == "exact-adaptive":
        last = slice(10 * (m.n - 1), 10 * m.n)
        ends = np.tile(m.theta, (2, 1))
        ends[0, last] *= 0.8
        ends[1, last] *= 1.2
        # the initial error by hand: 0.2 of the last link's ten parameters, P_theta = 0.5 I
        assert es.V_theta == pytest.approx(0.5 * 0.5 * 0.2**2 * float(m.theta[last] @ m.theta[last]), rel=1e-12)
    else:
        ends = np.array([law.true_parameters(c) for c in (0.8, 1.2)])
    # min/max of the same numbers, then one addition of r (~1) to values of ~20: a few ulps
    assert np.allclose(lo, ends.min(axis=0) - r, rtol=0, atol=1e-13 * (1 + np.abs(ends).max()))
    assert np.allclose(hi, ends.max(axis=0) + r, rtol=0, atol=1e-13 * (1 + np.abs(ends).max()))
    # and the q envelope is the adaptive tube's (TUBE_MARGIN times its radius past the reference's range)
    from generator.fixed import TUBE_MARGIN

    q_lo, q_hi = envelope(law, traj)["q"]
    qr = traj.sample(np.linspace(0.0, float(traj.tf), 20001))[0]
    assert np.all(q_lo <= qr.min(axis=0) - TUBE_MARGIN * es.radius + 1e-9)
    assert np.all(q_hi >= qr.max(axis=0) + TUBE_MARGIN * es.radius - 1e-9)


def test_pruned_adaptive_candidates_are_the_laws_make_law_rebuilds():
    """Each pruned adaptive candidate carries its own E_q (the parameter term of its kept terms), so the law
    `generate --budget` emits is the one make_law (and verify's rebuild from report.json) builds: same bounds."""
    from generator.control.factory import law_error_set
    from generator.app.front import candidates

    m = generator.exact_model("bartoszewicz3")
    traj = generator.load_trajectory("bartoszewicz3_default")
    g = make_gains(3, dt=0.002)
    _, cands = candidates(m, traj, g, "adaptive", thresholds=(0.1, 0.02), rho_forms=("state",))
    for c in cands:
        again = make_law("adaptive", m, g, traj, threshold=c.threshold)
        assert c.law.errors.V_max == again.errors.V_max == law_error_set(again, traj.sample(0.0)[0]).V_max
        assert c.law.errors.V_theta > 0
        for k in ("dD", "dC", "dG", "dB"):
            assert np.array_equal(getattr(c.law, k), getattr(again, k)), (c.threshold, k)
        assert np.array_equal(c.law.initial_state(), again.initial_state())
