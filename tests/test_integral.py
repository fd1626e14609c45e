"""Integral action (generator.control.integral): what it removes, what the sampled-data check sees of it, the tube
the robust laws' bounds are taken over, and the generated C that carries it."""
import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, one_joint_model

import generator
from firmware_sim import sampled
from firmware_sim.loop import simulate
from firmware_sim.plant import Plant
from generator.bounds import ErrorSet
from generator.control import make_gains
from generator.control.design import INTEGRAL_RATIO, design
from generator.control.factory import make_law
from generator.control.integral import IntegralLaw, widened
from generator.control.sensing import Sensing
from generator.trajectory import parse_trajectory

TS = 0.002
# the one-joint arm (conftest.ONE_JOINT: its link along x, gravity along -y) held at rest: its gravity torque is
# m g c_x cos(q), so a payload error is a constant torque there, the case integral action is for
HOLD = b'kind = "quintic"\nwaypoints = [[0.5], [0.5]]\ndurations = [6.0]\n'


def _zetagen(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "generator", *args], cwd=ROOT, capture_output=True, text=True)


def _hold():
    return parse_trajectory(HOLD, "hold.toml", "hold", "toml")


def test_integral_action_removes_the_offset_a_payload_leaves_at_rest():
    """The exact law at rest at q_r = 0.5 rad on a plant whose link is 1.2x its mass: the law's model misses
    dG(q) = 0.2 m g c_x cos(q) (hand value at q_r: 0.2 * 2 * 9.81 * 0.3 * cos 0.5 = 1.033 N m), so without integral
    action the loop stops where the stiffness K P_12 - P_qq holds it, q_e = -dG(q) / (K P_12 - P_qq) at the q where it
    stops (to 1e-3: after 6 s its modes have decayed by e^-20 and more, and RK4's error is far below). With the
    design's integral action (k_i = lambda') the same run ends below 1e-3 of that offset: after 6 s the slowest mode,
    the shift's at k_i or the law's at lambda' (both >= 4 1/s), has decayed by e^-20 and more."""
    m = one_joint_model()
    traj = _hold()
    dG = 0.2 * 2.0 * 9.81 * 0.3 * np.cos(0.5)
    assert dG == pytest.approx(1.033, abs=5e-4)
    ends = {}
    for integral in (False, True):
        d = design(m, traj, TS, integral=integral)
        law = make_law("exact", m, d.gains, traj)
        assert isinstance(law, IntegralLaw) == integral
        run = simulate(Plant(m, 1.2), law.step, traj, 6.0, TS, 0.001, 0.0, state=law.initial_state())
        g = d.gains
        stiffness = float(g.feedback[0, 0] * g.P12[0, 0] - g.Pqq[0, 0])
        q_end = float(run.q[-1, 0])
        ends[integral] = float((run.q - run.qr)[-1, 0]), -0.2 * 2.0 * 9.81 * 0.3 * np.cos(q_end) / stiffness
    (without, predicted), (with_, _) = ends[False], ends[True]
    assert without == pytest.approx(predicted, rel=1e-3), ends
    assert abs(with_) < 1e-3 * abs(dG / stiffness), ends


def test_the_sampled_check_linearises_the_shift_and_predicts_what_a_simulation_shows():
    """The one-joint arm at rest through the drive's chain (one sample of delay, the filtered difference), the exact law
    on the designed gains with integral action: the spectral radius of the sampled map, the shift w among its states,
    agrees with the decay per sample of |q_e| in a simulation from 1e-4 rad once the faster modes have died (to 1e-3
    in rho: the slow pair is close, so their beat is read over a second), and not with the radius of the same check
    with w frozen (the check without `dynamic_state`, as it saw every law's state before): the check's own handling
    of w is what is tested. A k_i of 0.9 / T_s, which the design would never give, is predicted unstable, and its
    simulation grows."""
    m = one_joint_model()
    traj = _hold()
    d = design(m, traj, TS)
    assert d.integral == pytest.approx(INTEGRAL_RATIO * d.placed)
    law = make_law("exact", m, d.gains, traj)
    rho = sampled.check(Plant(m), law, traj, TS, points=3, sensing=Sensing()).spectral_radius
    assert rho < 1.0
    run = _chain_run(m, law, traj, 4.0, qe0=1e-4)
    e = np.abs(run.q - run.qr)[:, 0]
    k0, k1 = int(2.0 / TS), int(3.0 / TS)
    measured = (e[k1] / e[k0]) ** (1.0 / (k1 - k0))
    frozen = sampled.check(Plant(m), _Frozen(law), traj, TS, points=3, sensing=Sensing()).spectral_radius
    assert measured == pytest.approx(rho, abs=1e-3) and abs(measured - frozen) > 3e-3, (measured, rho, frozen)
    g = d.gains
    fast = make_gains(1, g.W, g.Pqq, g.Omega, dt=TS, integral=0.9 / TS, integral_limit=1.0)
    bad = make_law("exact", m, fast, traj)
    check = sampled.check(Plant(m), bad, traj, TS, points=3, sensing=Sensing())
    assert check.spectral_radius > 1.0, check.summary()
    grown = _chain_run(m, bad, traj, 1.0, qe0=1e-4)
    assert grown.diverged or np.abs(grown.q - grown.qr)[-1, 0] > 1e-3, np.abs(grown.q - grown.qr)[-1, 0]


class _Frozen:
    """A law as the check saw every law's state before `dynamic_state`: frozen at its initial value."""

    def __init__(self, law):
        self.law, self.n = law, law.n

    def initial_state(self):
        return self.law.initial_state()

    def step(self, state, *args, **kw):
        return self.law.step(state, *args, **kw)


def _chain_run(m, law, traj, t_final, qe0):
    from dataclasses import replace

    from firmware_sim import realistic

    c = Sensing().at(TS)
    imp = replace(realistic.Imperfections.ideal(), velocity=c.velocity, cutoff=c.cutoff, delay=c.delay)
    return realistic.simulate(Plant(m), law.step, traj, imp, t_final, TS, 0.001, qe0, state=law.initial_state())


def test_the_widened_error_set_holds_every_point_of_the_sum_and_is_tight():
    """`widened` against the definition: for random P_qq and V_max, every point e + b with e in E_q (on its boundary,
    random directions) and b in the box [-L, L]^n (its vertices and random interior points) lies in the widened set;
    and the bound is attained: e on E_q's boundary along the box's largest vertex in the P_qq norm, plus that vertex,
    lies on the widened boundary (to 1e-12 relative: one triangle inequality taken with equality)."""
    rng = np.random.default_rng(7)
    for n in (1, 3, 6):
        A = rng.normal(size=(n, n))
        P = A @ A.T + n * np.eye(n)
        E = ErrorSet(V_max=0.3, Pqq=P, margin=0.05)
        L = 0.05
        W = widened(E, L)
        norm = lambda x: np.sqrt(x @ P @ x)  # noqa: E731
        r = np.sqrt(2.0 * E.V_max)
        vertices = np.array(np.meshgrid(*[[-L, L]] * n)).reshape(n, -1).T
        for _ in range(200):
            u = rng.normal(size=n)
            e = r * u / norm(u)
            b = vertices[rng.integers(len(vertices))] if rng.random() < 0.5 else rng.uniform(-L, L, n)
            assert 0.5 * norm(e + b) ** 2 <= W.V_max * (1 + 1e-12)
        best = max(vertices, key=norm)
        x = r * best / norm(best) + best
        assert 0.5 * norm(x) ** 2 == pytest.approx(W.V_max, rel=1e-12)


def test_generated_c_with_integral_action_verifies_and_carries_the_shift(tmp_path):
    """A gains file with `integral`: `generate` emits the shift in the C's state (theta, with its comment), report.json's
    spec records k_i and the clamp, and `verify` passes every check, among them the C's torques and closed loop
    against the Python law (IntegralLaw) rebuilt from that spec, and the executed operation count."""
    gains = tmp_path / "g.toml"
    gains.write_text("W = 20.0\nPqq = 8.0\nOmega = 16.0\nintegral = 5.0\nintegral_limit = 0.02\ndt = 0.002\n")
    out = tmp_path / "c"
    g = _zetagen("generate", "planar2", "--law", "robust", "--zeta", "2", "--gains", str(gains), "--out", str(out))
    assert g.returncode == 0, g.stderr
    header = (out / "planar2.h").read_text()
    assert "theta[2]; /* the integral's reference shift w (rad, one per joint) */" in header
    spec = json.loads((out / "report.json").read_text())["spec"]
    assert spec["integral"] == 5.0 and spec["integral_limit"] == 0.02
    v = _zetagen("verify", str(out))
    assert v.returncode == 0 and "all checks passed" in v.stdout, v.stdout + v.stderr


@pytest.mark.parametrize("text,field", [
    ("integral = -1.0\ndt = 0.002\n", "integral"),
    ("integral = 500.0\ndt = 0.002\n", "integral"),  # k_i T_s = 1: the update is no longer a stable filter
    ("integral = 5.0\nintegral_limit = 0.0\ndt = 0.002\n", "integral_limit"),
    ("integral = true\n", "integral"),
])
def test_bad_integral_values_in_a_gains_file_are_one_line_errors(tmp_path, text, field):
    gains = tmp_path / "bad.toml"
    gains.write_text(text)
    r = subprocess.run([sys.executable, "-m", "generator", "generate", "planar2", "--law", "exact", "--gains", str(gains),
                        "--out", str(tmp_path / "x")], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert str(gains) in r.stderr and field in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "x").exists()


def test_generated_adaptive_c_keeps_the_shift_and_the_estimates_in_one_state(tmp_path):
    """The adaptive law (Eqs. 46/49) with integral action: the C's state is the shift (n entries) then the estimates,
    its comment says so, and `verify` passes, the torques and closed loop against the Python IntegralLaw around
    SimplifiedAdaptiveLaw (whose estimates the loop updates through the same state array)."""
    gains = tmp_path / "g.toml"
    gains.write_text("W = 20.0\nPqq = 8.0\nOmega = 16.0\nintegral = 4.0\ndt = 0.002\n")
    out = tmp_path / "c"
    g = _zetagen("generate", "planar2", "--law", "adaptive", "--zeta", "2", "--gains", str(gains), "--out", str(out))
    assert g.returncode == 0, g.stderr
    report = json.loads((out / "report.json").read_text())
    assert "the integral's reference shift w (rad, one per joint), then the adaptive estimates" in (out / "planar2.h").read_text()
    assert report["state_size"] > 2
    v = _zetagen("verify", str(out))
    assert v.returncode == 0 and "all checks passed" in v.stdout, v.stdout + v.stderr


def test_the_constant_rho_bound_holds_on_the_shifted_reference():
    """rho "constant" with integral action (`bounds.rho_bound`'s integral terms): at 20000 random states of planar2's
    robust law (q_e in its E_q's box, |qd| within the velocity limits, the shift w within its clamp, t along the
    motion), the braces of Eq. 34 the inner law evaluates, on the shifted reference (qdd_r - k_i qd_e,
    qd_e + k_i q_e), stay below the constant: it is an upper bound, sampled here, not only at the reference. The
    same constant without the shift's terms is exceeded at some of them, so the terms are needed."""
    m = generator.exact_model("planar2")
    traj = generator.load_trajectory("planar2_default", m.robot)
    g = make_gains(2, 20.0, 8.0, 16.0, dt=TS, integral=5.0, integral_limit=0.05)
    law = make_law("robust", m, g, traj, 2, rho="constant")
    assert isinstance(law, IntegralLaw) and law.rho_max is not None
    from generator.bounds import rho_bound
    from generator.prune import motion

    mo = motion(m, traj)
    b = {"B": law.dB, "C": law.dC, "G": law.dG, "D": law.dD}
    plain = rho_bound(b, g.P12, m.robot.velocity_limits, mo.qd_hi, mo.qdd_hi)  # the same bounds, no shift terms
    rng = np.random.default_rng(3)
    radius, v = law.errors.radius, m.robot.velocity_limits
    t = rng.uniform(0.0, float(traj.tf), 20000)
    qr, qdr, qddr = traj.sample(t)
    qe = rng.uniform(-1.0, 1.0, qr.shape) * radius
    qd = rng.uniform(-1.0, 1.0, qr.shape) * v
    qde = qd - qdr
    a_qdd = np.abs(qddr - g.integral * qde)
    a_qde = np.abs(qde + g.integral * qe)
    braces = (np.abs(qd) @ (law.dB + law.dC).T + law.dG + (a_qdd + a_qde @ np.abs(g.P12).T) @ law.dD.T)
    assert np.all(braces <= law.rho_max * (1 + 1e-12))
    assert np.any(braces > plain * (1 + 1e-9))


def test_the_encoder_entry_point_runs_the_shift_too(tmp_path):
    """`--gains designed` (integral action by default) with `--velocity-filter`: the C's P_step_encoder estimates qd and
    runs the step with its shift; `verify` passes, its operation count executing the encoder entry point too."""
    out = tmp_path / "c"
    g = _zetagen("generate", "planar2", "--law", "exact", "--gains", "designed", "--dt", "0.002", "--velocity-filter", "50",
            "--out", str(out))
    assert g.returncode == 0, g.stderr
    assert json.loads((out / "report.json").read_text())["spec"]["integral"] > 0
    v = _zetagen("verify", str(out))
    assert v.returncode == 0 and "all checks passed" in v.stdout and "planar2_step_encoder" in v.stdout, v.stdout + v.stderr
