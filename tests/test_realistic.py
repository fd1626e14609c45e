"""The realistic loop (firmware_sim.realistic): each imperfection changes a LINEAR loop as the hand analysis
predicts, and bad values are refused with one line and status 2.

The linear case is one revolute joint turning about the vertical (gravity along its axis: no gravity
torque), no viscous friction, D = m |c|^2 + armature = 1 * 0.5^2 + 0.75 = 1 kg m^2, so qdd = tau. RK4 on
it is exact with the torque held (the solution is quadratic in time), so the loop is the discrete-time
system of the hand analysis up to rounding.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from conftest import needs

from generator.cli import main
from generator.errors import InputError
from generator.model import exact_model
from generator.robot import parse_robot
from firmware_sim import realistic as R
from firmware_sim import realistic_report as RR
from firmware_sim.loop import simulate as ideal_simulate
from firmware_sim.plant import Plant

ONE = """
name = "one"
gravity = [0.0, 0.0, -9.81]
viscous_friction = [0.0]
[[joints]]
name = "q1"
type = "revolute"
origin = {{ xyz = [0.0, 0.0, 0.0], rpy = [0.0, 0.0, 0.0] }}
axis = [0.0, 0.0, 1.0]
limits = {{ position = [-3.0, 3.0], velocity = 2.0, acceleration = 20.0{effort} }}
armature = 0.75
link = {{ mass = 1.0, com = [0.5, 0.0, 0.0], inertia = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0] }}
"""
TS = 0.002


class Still:
    """A reference at rest at 0 (a trajectory as loop.reference reads it)."""

    tf = 1.0

    def sample(self, t):
        z = np.zeros((np.size(t), 1)) if np.ndim(t) else np.zeros(1)
        return z, z, z


class Sine:
    """q_r = A sin(w t) over one period: the peak of D qdd_r = A w^2 falls on a sample of peak_torques' grid."""

    A, w = 0.3, 2.0 * math.pi
    tf = 1.0

    def sample(self, t):
        t = np.asarray(t, dtype=float)
        q = self.A * np.sin(self.w * t)
        qd = self.A * self.w * np.cos(self.w * t)
        qdd = -self.A * self.w**2 * np.sin(self.w * t)
        shape = (-1, 1) if t.ndim else (1,)
        return q.reshape(shape), qd.reshape(shape), qdd.reshape(shape)


@pytest.fixture(scope="module")
def one(tmp_path_factory):
    path = tmp_path_factory.mktemp("one") / "one.toml"
    path.write_text(ONE.format(effort=""))
    return exact_model(str(path))


@pytest.fixture(scope="module")
def limited(tmp_path_factory):
    path = tmp_path_factory.mktemp("one") / "one_limited.toml"
    path.write_text(ONE.format(effort=", effort = 0.5"))
    return exact_model(str(path))


class PD:
    """tau = -kp (q - qr) - kd (qd - qdr), recording what it was given and what it asked for."""

    def __init__(self, kp: float, kd: float) -> None:
        self.kp, self.kd, self.seen, self.asked = kp, kd, [], []

    def initial_state(self):
        return None

    def step(self, state, q, qd, qr, qdr, qddr):
        self.seen.append((np.array(q), np.array(qd)))
        tau = -self.kp * (q - qr) - self.kd * (qd - qdr)
        self.asked.append(np.array(tau))
        return tau


NONE = R.Imperfections.ideal()


def run(m, law, imp, t_final=1.0, qe0=0.2, traj=None, plant=None):
    traj = traj or Still()
    p = plant or Plant(m)
    return R.simulate(p, law.step, traj, imp, t_final, TS, 0.001, qe0)


def test_the_ideal_realistic_loop_is_the_ideal_loop(one):
    a = ideal_simulate(Plant(one), PD(100.0, 20.0).step, Still(), 1.0, TS, 0.001, 0.2)
    b = run(one, PD(100.0, 20.0), NONE)
    assert np.array_equal(a.q, b.q) and np.array_equal(a.tau, b.tau)  # the same arithmetic, step by step


def test_quantization_error_is_within_half_a_count_and_is_what_the_law_sees(one):
    counts = 2**10  # coarse, so that the errors are visible against the motion
    law = PD(100.0, 20.0)
    r = run(one, law, replace(NONE, counts_per_rev=counts))
    c = 2.0 * math.pi / counts
    err = np.abs(r.qm - r.q)
    # rounding to the nearest count: |error| <= c / 2, up to the rounding of q / c (eps x |q| / c counts)
    assert err.max() <= c / 2 * (1 + 1e-12) + 1e-15
    assert err.max() > 0.4 * c  # it does quantize (a uniform error over 500 samples reaches 0.4 c)
    assert np.allclose(r.qm / c, np.round(r.qm / c), rtol=0, atol=1e-9)  # whole counts
    assert np.array_equal(np.array([s[0] for s in law.seen]), r.qm)  # the law got the encoder's q


def _lowpass(cutoff: float):
    a = math.exp(-2.0 * math.pi * cutoff * TS)
    return a, R.Encoder(np.zeros(1), np.zeros(1), "filtered", cutoff, TS, 0)


def test_filtered_velocity_has_the_first_order_filters_gain_and_phase():
    cutoff, f = 50.0, 5.0
    a, enc = _lowpass(cutoff)
    w, N = 2.0 * math.pi * f, 2000
    k = np.arange(N)
    q = 0.1 * np.sin(w * k * TS)
    enc.start(q[0:1], np.array([0.1 * w]))
    y = np.array([enc.read(q[i:i + 1], np.zeros(1))[1][0] for i in range(N)])
    # steady state (a^1000 ~ 1e-270: the start has died away): fit y = Re(Y e^{j w k T_s})
    tail = k >= N // 2
    M = np.stack([np.cos(w * k[tail] * TS), -np.sin(w * k[tail] * TS)], axis=1)
    re, im = np.linalg.lstsq(M, y[tail], rcond=None)[0]
    Y = complex(re, im)
    # by hand: the backward difference (1 - z^-1) / T_s then (1 - a) / (1 - a z^-1), on 0.1 sin = Re(-0.1j e^{jwt})
    z = np.exp(1j * w * TS)
    H = (1 - 1 / z) / TS * (1 - a) / (1 - a / z)
    assert abs(Y - (-0.1j) * H) <= 1e-10 * abs(Y)  # rounding of 2000 filter steps on values ~1
    # and the continuous first-order formula: gain 1 / sqrt(1 + (f / f_c)^2), phase -atan(f / f_c). The filter is
    # the step-invariant one advanced a sample (it uses u_k, not u_k-1): its phase -atan(w / w_c) - w T_s / 2 (the
    # hold) + w T_s, and the difference's -w T_s / 2 cancels the rest; both within (w T_s)^2 = 4e-3, the next order
    gain, phase = abs(Y) / (0.1 * w), np.angle(Y / (-0.1j * 1j))
    assert gain == pytest.approx(1 / math.hypot(1, f / cutoff), rel=(w * TS) ** 2)
    assert phase == pytest.approx(-math.atan(f / cutoff), abs=(w * TS) ** 2)


def test_filtered_velocity_lags_a_ramp_by_half_a_sample_and_the_filters_time_constant():
    cutoff, acc = 20.0, 3.0
    a, enc = _lowpass(cutoff)
    enc.start(np.zeros(1), np.zeros(1))
    t = np.arange(400) * TS
    q = 0.5 * acc * t**2
    y = np.array([enc.read(q[i:i + 1], np.zeros(1))[1][0] for i in range(len(t))])
    # the difference of a parabola is its slope half a sample back; a first-order filter lags a ramp by a / (1 - a)
    # samples in steady state (a^200 ~ 1e-47 later)
    lag = TS / 2 + a * TS / (1 - a)
    assert np.allclose(y[200:], acc * (t[200:] - lag), rtol=1e-12, atol=1e-12)


def test_the_filter_passes_the_share_of_the_count_noise_the_docs_state():
    """White noise of one count through the difference: the raw qd has variance 2 c^2 / T_s^2, the filtered
    (1 - a)^2 / (1 + a) of it (the sum of the squared impulse response of (1 - z^-1)(1 - a) / (1 - a z^-1),
    by hand); at the default f_c = 1 / (10 T_s) that is 14 %."""
    a = math.exp(-2.0 * math.pi / R.DEFAULT_CUTOFF_SAMPLES)
    c = 2.0 * math.pi / 2**18
    raw = R.Encoder(np.zeros(1), np.array([c]), "difference", None, TS, 0)
    lp = R.Encoder(np.zeros(1), np.array([c]), "filtered", 1.0 / (R.DEFAULT_CUTOFF_SAMPLES * TS), TS, 0)
    for enc in (raw, lp):
        enc.start(np.zeros(1), np.zeros(1))
    N = 10000
    yr = np.array([raw.read(np.zeros(1), np.zeros(1))[1][0] for _ in range(N)])
    yf = np.array([lp.read(np.zeros(1), np.zeros(1))[1][0] for _ in range(N)])  # the same seed: the same noise
    assert (1 - a) ** 2 / (1 + a) == pytest.approx(0.142, abs=5e-4)  # the docs: 14 %, RMS 38 %
    # sample variances of 10000 correlated samples: within 5 / sqrt(N / 10) = 16 % at 5 sigma (10 samples of
    # correlation time at most)
    assert np.var(yr[100:]) == pytest.approx(2 * c**2 / TS**2, rel=0.16)
    assert np.var(yf[100:]) / np.var(yr[100:]) == pytest.approx((1 - a) ** 2 / (1 + a), rel=0.16)


def _delay_matrix(kp: float, kd: float, d: float) -> np.ndarray:
    """The loop with delay d = w T_s + r (0 < r <= T_s, or d = 0) by hand: D = 1, x = [e, ed], PD u = -K x,
    z_k = [x_k, u_k-1, ..., u_k-w-1]; over [t_k, t_k+1) u_k-w-1 acts until t_k + r, then u_k-w:
    x_k+1 = Phi(T) x_k + Phi(T - r) Gamma(r) u_k-w-1 + Gamma(T - r) u_k-w (the smallest state: order 3 + w)."""
    def phi(s):
        return np.array([[1.0, s], [0.0, 1.0]])

    def gamma(s):
        return np.array([s * s / 2, s])

    w = max(0, math.ceil(d / TS - 1e-9) - 1)
    r = d - w * TS
    K = np.array([kp, kd])
    size = 2 + w + 1
    M = np.zeros((size, size))
    M[:2, :2] = phi(TS)
    now, late = 1 + w, 2 + w  # the columns of u_k-w (u_k itself when w = 0: folded into -K) and u_k-w-1
    if w == 0:
        M[:2, :2] -= np.outer(gamma(TS - r), K)
    else:
        M[:2, now] += gamma(TS - r)
    M[:2, late] += phi(TS - r) @ gamma(r)
    M[2, :2] = -K  # u_k = -K x_k becomes the first past input
    for j in range(3, size):
        M[j, j - 1] = 1.0  # the older ones shift down
    return M


@pytest.mark.parametrize("fraction", [0.5, 1.0, 1.5])
def test_a_delay_moves_the_closed_loop_poles_as_the_discrete_characteristic_polynomial_says(one, fraction):
    kp, kd, d = 400.0, 30.0, fraction * TS
    r = run(one, PD(kp, kd), replace(NONE, delay=d), t_final=0.12)
    e = r.qe[:, 0]
    expected = np.poly(_delay_matrix(kp, kd, d))[1:]
    order = len(expected)
    # e_k obeys the recurrence of the characteristic polynomial of the hand-derived loop (Cayley-Hamilton):
    # fit its coefficients by least squares on the first samples (well above rounding)
    n = 50
    A = np.stack([e[order - 1 - j:n + order - 1 - j] for j in range(order)], axis=1)
    fit = np.linalg.lstsq(A, -e[order:n + order], rcond=None)[0]
    # RK4 is exact here, so only rounding (1e-16 x the condition number of A, ~1e5) separates them
    assert np.allclose(fit, expected, rtol=0, atol=1e-7)
    # and the delay did move them: without it the loop is second order, the third root at 0
    assert not np.allclose(expected[:3], np.poly(_delay_matrix(kp, kd, 0.0))[1:], atol=1e-3)


def test_a_one_sample_delay_destabilises_the_loop_the_polynomial_calls_unstable(one):
    kp, kd = 1e4, 700.0  # kd T_s = 1.4: spectral radius 0.971 without delay, 1.19 with one sample
    assert np.abs(np.linalg.eigvals(_delay_matrix(kp, kd, 0.0))).max() < 0.98
    assert np.abs(np.linalg.eigvals(_delay_matrix(kp, kd, TS))).max() > 1.1
    calm = run(one, PD(kp, kd), NONE, t_final=0.5)
    late = run(one, PD(kp, kd), replace(NONE, delay=TS), t_final=0.5)
    assert np.abs(calm.qe[-1]).max() < 0.2 * 0.98**250  # 250 samples at a radius below 0.98
    assert late.diverged  # 1.1^250 = 2e10 times 0.2 rad passes the 1e3 rad limit


def test_saturation_clamps_the_torque_and_counts_its_time(limited, one):
    law = PD(100.0, 20.0)
    r = run(limited, law, replace(NONE, saturation=True), t_final=1.0)
    asked = np.array(law.asked)[:, 0]
    assert np.abs(r.tau).max() <= 0.5
    over = np.abs(asked) > 0.5
    assert over.sum() > 10  # the 0.2 rad error asks for 20 N m at first
    assert np.array_equal(r.tau[over, 0], 0.5 * np.sign(asked[over]))
    assert r.saturation_time == pytest.approx(over.sum() * TS, rel=1e-12)
    # while clamped from rest, qdd = -0.5 (D = 1): q = 0.2 - t^2 / 4 at the samples (RK4 exact on a parabola)
    first = np.flatnonzero(~over)[0]
    t = r.t[:first]
    assert np.allclose(r.q[:first, 0], 0.2 - 0.25 * t**2, rtol=0, atol=1e-14)
    # no limits.effort: nothing is clamped
    free = run(one, PD(100.0, 20.0), replace(NONE, saturation=True))
    assert free.saturation_time == 0.0 and np.abs(free.tau).max() > 10
    # with the limit but saturation off: nothing clamped either
    assert run(limited, PD(100.0, 20.0), NONE).saturation_time == 0.0


def test_coulomb_friction_and_ripple_act_on_the_plant_as_stated(one):
    traj = Sine()
    imp = replace(NONE, coulomb=0.1, ripple=0.05)
    p = R.plant(one, traj, imp)
    Fc = 0.1 * traj.A * traj.w**2  # by hand: D = 1, the peak of |qdd_r|, no gravity or viscous friction
    assert R.coulomb_levels(one, traj, imp)[0] == pytest.approx(Fc, rel=1e-12)
    for q, qd, tau in ((0.0, 0.5, 0.0), (0.3, -0.2, 1.0), (1.1, 0.05, -2.0)):
        qdd = p.derivative(np.array([q, qd]), np.array([tau]))[1]
        ripple = tau * (1 + 0.05 * math.sin(36.0 * q))  # 36 periods per turn
        assert qdd == pytest.approx(ripple - Fc * math.copysign(1.0, qd), rel=1e-12, abs=1e-12)
    # coasting from 0.5 rad/s with no torque: qd falls by F_c per second (RK4 exact on a constant deceleration)
    coast = R.simulate(p, lambda *a: np.zeros(1), traj, imp, 0.2, TS, 0.001, 0.0, 0.5 - traj.A * traj.w)
    assert np.allclose(coast.qd[:, 0], 0.5 - Fc * coast.t, rtol=0, atol=1e-12)


def test_coulomb_friction_makes_a_spring_stick_at_the_edge_of_its_stiction_band(one):
    """A PD loop about 0 from 0.2 rad with Coulomb friction F_c: the arm stops where the spring's force first
    falls to F_c, |q| = F_c / k_p (approached from outside when the loop is overdamped), and sticks there."""
    kp, kd = 100.0, 30.0
    imp = replace(NONE, coulomb=5.0 / (Sine.A * Sine.w**2))  # F_c = 5 N m
    p = R.plant(one, Sine(), imp)
    r = R.simulate(p, PD(kp, kd).step, Still(), imp, 6.0, TS, 0.001, 0.2)
    band = 5.0 / kp
    end = r.t >= 5.0
    # sticking: within the band, and still over the last second (the dither of qd is F_c h / D = 5e-3 rad/s
    # per RK4 step at the most, and where it sticks it is far below)
    assert np.abs(r.q[end, 0]).max() <= band * (1 + 1e-6)
    assert np.ptp(r.q[end, 0]) < 1e-6
    assert abs(r.q[-1, 0]) > 0.9 * band  # it did not creep on towards 0 (viscous-like smoothing does)


def test_sensor_noise_has_its_standard_deviation_and_is_reproducible(one):
    imp = replace(NONE, noise=3.0)
    a, b = run(one, PD(100.0, 20.0), imp), run(one, PD(100.0, 20.0), imp)
    c = run(one, PD(100.0, 20.0), replace(imp, seed=1))
    assert np.array_equal(a.qm, b.qm)
    assert not np.array_equal(a.qm, c.qm)
    sd = 3.0 * 2.0 * math.pi / 2**18  # 3 counts of the default encoder (q is read exactly otherwise)
    # 501 samples: a sample standard deviation is within 5 / sqrt(2 N) = 16 % of the true one at 5 sigma
    assert np.std(a.qm - a.q) == pytest.approx(sd, rel=0.16)


def test_the_margin_search_brackets_the_change_to_its_resolution():
    for threshold in (0.0, 0.37, 2.9, 100.0):
        lo, hi = RR._search(lambda v: v <= threshold, 0.0, 0.25, lambda v: 2 * v, 8.0,
                            lambda lo, hi: None if hi - lo <= 0.01 else 0.5 * (lo + hi))
        if threshold >= 8.0:
            assert (lo, hi) == (8.0, None)
        else:
            assert lo <= threshold < hi and hi - lo <= 0.01
    assert RR._search(lambda v: False, 1.0, 2.0, lambda v: 2 * v, 8.0, lambda lo, hi: None) == (None, 1.0)


def test_a_shipped_arm_with_designed_gains_converges_on_the_realistic_loop():
    """planar2, the exact law (the paper's, no integral action) with gains designed for 2 ms, every default
    imperfection: it converges from 0.2 rad
    into the band where the unmodelled Coulomb friction can hold it, |q_e| <= |S^-1| F_c with S the law's static
    stiffness at rest (at rest the law is tau = G(q) - S q_e to first order, and sticking needs |tau - G| <= F_c
    on every joint), and it takes the Coulomb friction to leave that much: without it the same loop ends at least
    ten times closer."""
    from generator.control.design import design
    from generator.control.factory import make_law
    from generator.trajectory import default_trajectory, load_trajectory
    from firmware_sim.loop import reference

    m = exact_model("planar2")
    traj = load_trajectory(default_trajectory("planar2"), m.robot)
    g = design(m, traj, TS, integral=False).gains
    law = make_law("exact", m, g, traj)
    imp = R.Imperfections().at(TS)
    r = RR.report(m, law, "exact", g, traj, imp)
    assert not r.summary.diverged
    # S from the law itself, by central differences at the final rest position (step 1e-6 rad: error ~1e-6 of S)
    qr, qdr, qddr = reference(traj, float(traj.tf) + 1.0)
    zero = np.zeros((1, m.n))

    def held(q):
        return law.step(law.initial_state(), q, np.zeros(m.n), qr, qdr, qddr) - m.tau(q[None], zero, zero)[0]

    S = -np.array([(held(qr + e) - held(qr - e)) / 2e-6 for e in 1e-6 * np.eye(m.n)]).T
    band = np.abs(np.linalg.inv(S)) @ R.coulomb_levels(m, traj, imp)
    final = r.summary.max_error_final_second
    # plus what the sensor side adds at rest: the noise and counts (1e-5 rad) through S, and the 2 % ripple
    assert final <= 1.05 * band.max() + 1e-4
    assert final < 0.2 / 2  # well inside the initial error: converged, into the band
    no_friction = RR.report(m, law, "exact", g, traj, replace(imp, coulomb=0.0))
    assert no_friction.summary.max_error_final_second < final / 10


@pytest.mark.parametrize("flags, field", [
    (["--counts-per-rev", "-5"], "--counts-per-rev"),
    (["--counts-per-rev", "inf"], "--counts-per-rev"),
    (["--delay", "0.0021"], "--delay"),
    (["--delay=-0.001"], "--delay"),
    (["--noise", "nan"], "--noise"),
    (["--ripple", "1"], "--ripple"),
    (["--velocity-filter", "0"], "--velocity-filter"),
    (["--seed", "1.5"], "--seed"),
    (["--tolerance", "-1"], "--tolerance"),
])
def test_bad_realistic_values_are_one_line_errors_with_status_2(flags, field, capsys):
    code = main(["simulate", "planar2", "--law", "exact", "--dt", "0.002", "--realistic", *flags])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and f"{field} = " in err


def test_a_realistic_flag_without_realistic_is_refused(capsys):
    assert main(["simulate", "planar2", "--law", "exact", "--delay", "0.001"]) == 2
    assert "--delay = '0.001': expected --realistic with it" in capsys.readouterr().err


def test_imperfections_refuse_bad_values_in_python_too():
    for kw in ({"counts_per_rev": 0}, {"counts_per_rev": -1.0}, {"delay": -1e-3}, {"noise": float("inf")},
               {"coulomb": -0.1}, {"velocity": "guessed"}, {"seed": -1}, {"ripple": 1.5}):
        with pytest.raises(InputError):
            R.Imperfections(**kw)
    with pytest.raises(InputError, match="--delay"):
        R.Imperfections(delay=0.003).at(TS)


@pytest.mark.parametrize("effort", ["0.0", "-3.0", '"90"', "nan", "true"])
def test_a_bad_effort_limit_is_a_one_line_error(effort):
    text = ONE.format(effort=f", effort = {effort}")
    with pytest.raises(InputError) as e:
        parse_robot(text.encode(), "arm.toml")
    assert "limits.effort" in str(e.value) and "\n" not in str(e.value)


def test_effort_limits_are_read_and_inf_where_absent(one, limited):
    assert limited.robot.effort_limits.tolist() == [0.5]
    assert one.robot.effort_limits.tolist() == [math.inf]
    from generator.robot import load_robot

    assert load_robot("ur5").effort_limits.tolist() == [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]  # its URDF's


@pytest.fixture(scope="module")
def planar2_c(tmp_path_factory):
    d = tmp_path_factory.mktemp("planar2")
    assert main(["generate", "planar2", "--law", "exact", "--gains", "designed", "--dt", str(TS), "--out", str(d)]) == 0
    return d


@needs("gcc")
def test_the_compiled_controller_runs_the_realistic_loop_as_the_python_law_does(planar2_c, monkeypatch):
    from firmware_sim.cbuild import CController
    from generator.app.verify import check_realistic, load, rebuild

    report, d = load(planar2_c)
    law, m, traj = rebuild(report)
    c = CController(d, report["prefix"], report["scalar"])
    imp = R.Imperfections().at(TS)
    a = RR.report(m, c, "exact", law.gains, traj, imp).summary
    b = RR.report(m, law, "exact", law.gains, traj, imp).summary
    # the same loop and noise; the C torques differ from Python's by rounding (1e-10 of them, the ideal loop's check),
    # which can move an encoder reading by a count now and then: the figures agree to well within 1 %
    assert a.rms_error == pytest.approx(b.rms_error, rel=1e-2)
    assert a.max_error_final_second == pytest.approx(b.max_error_final_second, rel=1e-2)
    assert a.chattering == pytest.approx(b.chattering, rel=1e-2)
    # verify's check, its margin searches cut short (the full ones take some 25 runs): the wiring and the verdict
    monkeypatch.setattr(RR, "DELAY_STEPS", 1)
    monkeypatch.setattr(RR, "NOISE_CAP", 1.0)
    monkeypatch.setattr(RR, "PAYLOAD_CAP", 1.25)
    loose = check_realistic(report, d, imp, tolerance=0.1)  # the Coulomb band is 0.069 rad on joint 2 (test above)
    strict = check_realistic(report, d, imp)
    assert loose.passed and "delay >= 2 ms" in loose.detail and "payload >= 1.25 x nominal" in loose.detail
    assert strict.passed is False and "delay: none" in strict.detail  # 0.061 rad of Coulomb offset > 1e-3


def test_verify_refuses_bad_realistic_values_before_checking(planar2_c, capsys):
    assert main(["verify", str(planar2_c), "--delay", "0.001"]) == 2
    assert main(["verify", str(planar2_c), "--realistic", "--delay", "0.003"]) == 2  # T_s = 2 ms in report.json
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "--delay = '0.003'" in err[1] and "T_s = 0.002 s" in err[1]


def test_counts_per_metre_make_the_count_of_a_prismatic_joint():
    from conftest import PRISMATIC_ROBOT

    robot = parse_robot(PRISMATIC_ROBOT.encode(), "rp.toml")
    c = R.count_size(robot, R.Imperfections())
    assert c.tolist() == [2 * math.pi / 2**18, 1e-6, 2 * math.pi / 2**18]
    assert R.count_size(robot, R.Imperfections(counts_per_metre=None)).tolist()[1] == 0.0  # read exactly


def test_simulate_realistic_json_holds_the_figures(capsys):
    import json

    assert main(["simulate", "planar2", "--law", "exact", "--gains", "designed", "--dt", str(TS), "--realistic",
                 "--coulomb", "0", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["imperfections"]["delay"] == TS and out["imperfections"]["cutoff"] == pytest.approx(50.0)
    assert out["passed"] == (out["summary"]["max_error_final_second"] <= out["tolerance"]) and not out["summary"]["diverged"]
    assert out["limits"] == [None, None] and out["saturation_time"] == 0.0


def test_ops_on_the_realistic_loop_reduces_to_the_ideal_loop_when_nothing_is_added(capsys, tmp_path):
    """`zetagen ops --realistic` with every imperfection switched off runs `realistic.simulate` on the same loop that
    `loop.simulate` runs for the plain sweep: the RMS and last-second figures agree to rounding (1e-9 relative: the
    same RK4 steps, the torque applied as the same held value), and each row gains a chattering column; with the
    defaults the figures move (the Coulomb friction alone leaves planar2 centimetres off, docs/realistic-loop.md). One
    gains file for all three (`--gains designed` would design each for its own measurement chain)."""
    import json

    gains = tmp_path / "g.toml"
    try:  # status 1 when the design misses its tracking target on this chain (it does: the file is written either way)
        main(["gains", "planar2", "--dt", str(TS), "--write", str(gains)])
    except SystemExit:
        pass
    capsys.readouterr()
    base = ["ops", "planar2", "--zeta-sweep", "--zetas", "1,2", "--gains", str(gains), "--json"]
    off = ["--realistic", "--counts-per-rev", "off", "--counts-per-metre", "off", "--velocity-filter", "exact", "--delay", "0",
           "--coulomb", "0", "--ripple", "0", "--noise", "0", "--no-saturation"]
    runs = {}
    for name, extra in (("ideal", []), ("off", off), ("realistic", ["--realistic"])):
        assert main(base + extra) == 0
        runs[name] = json.loads(capsys.readouterr().out)
    for a, b in zip(runs["ideal"]["rows"] + [runs["ideal"]["exact"]], runs["off"]["rows"] + [runs["off"]["exact"]]):
        assert b["rms_error"] == pytest.approx(a["rms_error"], rel=1e-9)
        assert b["max_error_last_second"] == pytest.approx(a["max_error_last_second"], rel=1e-9)
        assert b["chattering"] > 0 and b["saturation_time"] == 0.0
    assert runs["off"]["loop"] == "realistic" and runs["ideal"]["loop"] == "ideal"
    assert runs["realistic"]["exact"]["max_error_last_second"] > 10 * runs["ideal"]["exact"]["max_error_last_second"]


def test_pareto_on_the_realistic_loop_judges_chattering_too(tmp_path, capsys):
    """`zetagen pareto --realistic` (planar2, one pruning threshold, designed gains): the table and pareto.json carry
    each candidate's chattering from the initial error on the realistic loop, and the figures are of that loop:
    finite (the designed loop does not diverge), and the exact law's RMS from rest is centimetres, the Coulomb
    friction's band (docs/realistic-loop.md), where the ideal loop from rest leaves the model error alone (~1e-4)."""
    import json

    assert main(["pareto", "planar2", "--law", "robust", "--realistic", "--gains", "designed", "--dt", str(TS),
                 "--thresholds", "0.05", "--out", str(tmp_path / "p")]) == 0
    text = capsys.readouterr().out
    assert "on the realistic loop" in text and "| chattering (N m/s) |" in text
    data = json.loads((tmp_path / "p" / "pareto.json").read_text())
    rows = data["candidates"]
    assert data["loop"] == "realistic"
    assert rows and all(0 < r["chattering"] < float("inf") and r["rms_from_rest"] < 0.2 for r in rows)
    assert 1e-3 < data["exact"]["rms_from_rest"] < 0.2 and data["exact"]["chattering"] > 0
