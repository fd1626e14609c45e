"""Designed gains (generator.control.design): the margins they claim, checked on the sampled loop and in simulation."""
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, one_joint_model

import generator
from firmware_sim import sampled
from firmware_sim.loop import simulate
from firmware_sim.plant import Plant
from generator.control import make_gains
from generator.control.design import design
from generator.control.factory import make_law
from generator.control.sensing import IDEAL, Sensing, split
from generator.trajectory import parse_trajectory

TS = 0.002  # s: the period issue 20 asks every shipped arm to be stable at


def test_designed_gains_meet_their_margins_on_every_shipped_arm(model):
    """At T_s = 2 ms and a 1 s settling time, the exact law on the designed gains, linearised on the plant
    (firmware_sim.sampled, central differences of the real plant and law, not the design's formulas): stable at
    T_s and at 2 T_s (the period margin), slow modes at least 0.8 of the -4 1/s asked for (the design puts the
    slowest configuration's at -4 1/s; 0.8 allows for what the scalar cascade model leaves out: D's coupling and
    its variation along the motion). From the demo's 0.2 rad initial error the simulated loop settles: max |q_e|
    over the last second, which starts 2 s (= 8 settling time constants, e^-8 x 0.2 rad = 7e-5 rad) after the
    reference stops, is below 1e-3 rad; with the paper's gains the same loop is still above 1e-2 rad there (or,
    on the UR5 at 2 ms, diverges)."""
    m = model
    traj = generator.load_trajectory(generator.default_trajectory(m.robot.name))
    d = design(m, traj, TS, settle=1.0, sensing=IDEAL)  # the ideal loop's design: the loop simulated here
    law = make_law("exact", m, d.gains, traj)
    plant = Plant(m)
    at_ts, at_twice = sampled.check(plant, law, traj, TS), sampled.check(plant, law, traj, 2 * TS, h=TS)
    assert at_ts.stable and at_twice.stable, (at_ts.summary(), at_twice.summary())
    assert at_ts.slow <= -0.8 * 4.0, at_ts.summary()
    t_final = float(traj.tf) + 3.0
    runs = {}
    for g in (d.gains, make_gains(m.n, dt=TS)):
        lw = make_law("exact", m, g, traj)
        run = simulate(plant, lw.step, traj, t_final, TS, 0.001, 0.2, state=lw.initial_state())
        runs[g.source] = run.diverged, np.abs(run.q - run.qr)[run.t >= run.t[-1] - 1.0].max()
    assert not runs["designed"][0] and runs["designed"][1] <= 1e-3, runs
    assert runs["gains"][0] or runs["gains"][1] > 1e-2, runs  # the paper's: not settled (or, on the UR5, diverged)


def test_the_design_places_the_cascade_modes_it_states():
    """A one-joint arm (constant D, so K = omega D exactly and mu_lo = mu_hi = 1): the linearised loop's modes are
    the roots of x^2 + (2 lambda' + omega) x + lambda' omega, computed here by hand from the design's numbers, to the
    central differences' accuracy (1e-6 steps: ~1e-6 relative); the slow one is -lambda = -4 1/s."""
    m = one_joint_model()
    traj = parse_trajectory(b'kind = "quintic"\nwaypoints = [[0.0], [1.0]]\ndurations = [2.0]\n', "t.toml", "t", "toml")
    d = design(m, traj, TS, settle=1.0)
    assert d.spread[0] == pytest.approx(1.0, rel=1e-12) and d.spread[1] == pytest.approx(1.0, rel=1e-12)
    lam, omega = d.placed, d.fast
    expected = np.sort(np.roots([1.0, 2 * lam + omega, lam * omega]).real)
    c = sampled.check(Plant(m), make_law("exact", m, d.gains, traj), traj, TS, points=5)
    assert c.slow == pytest.approx(expected[-1], rel=1e-5) and c.fast == pytest.approx(expected[0], rel=1e-5)
    assert expected[-1] == pytest.approx(-4.0, rel=1e-12)


@pytest.mark.parametrize("args, field", [(["--dt", "-0.002"], "--dt"), (["--dt", "0.002", "--settle", "0"], "--settle"),
                                         (["--dt", "0.002", "--settle", "nan"], "--settle"),
                                         (["--dt", "0.002", "--delay", "-0.001"], "--delay"),
                                         (["--dt", "0.002", "--delay", "0.003"], "--delay"),
                                         (["--dt", "0.002", "--velocity-filter", "0"], "--velocity-filter")])
def test_bad_design_values_are_one_line_errors(args, field):
    r = subprocess.run([sys.executable, "-m", "generator", "gains", "bartoszewicz3", *args], cwd=ROOT, capture_output=True,
                       text=True)
    assert r.returncode == 2 and field in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_gains_command_writes_a_gains_file_that_loads_back(tmp_path):
    """`zetagen gains --write FILE` gives a gains file that `--gains FILE` reads back to the same matrices."""
    from generator.control import load_gains

    out = tmp_path / "g.toml"
    r = subprocess.run([sys.executable, "-m", "generator", "gains", "bartoszewicz3", "--dt", "0.002", "--write", str(out),
                        "--delay", "0", "--velocity-filter", "exact"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "gains: pass" in r.stdout
    m = generator.exact_model("bartoszewicz3")
    d = design(m, generator.load_trajectory("bartoszewicz3_default"), TS, sensing=IDEAL)
    g = load_gains(out, 3)
    for a, b in ((g.W, d.gains.W), (g.Pqq, d.gains.Pqq), (g.Omega, d.gains.Omega)):
        assert np.array_equal(a, b)  # repr of every float: read back bit for bit
    assert g.dt == TS
    assert g.integral == d.gains.integral > 0 and g.integral_limit == d.gains.integral_limit  # the integral action too


def _tv(tau: np.ndarray, duration: float) -> float:
    """Total variation of tau per second summed over the joints (N m / s), computed here from the torques."""
    return float(np.abs(np.diff(tau, axis=0)).sum() / duration)


def _robust_checked(m, traj, zeta=None):
    """The designed robust gains, the law built on them, and its sampled-data checks at T_s and 2 T_s."""
    from generator.control.factory import default_zeta

    zeta = default_zeta(m) if zeta is None else zeta
    d = design(m, traj, TS, law="robust", zeta=zeta, sensing=IDEAL)  # checked and simulated on the ideal loop here
    law = make_law("robust", m, d.gains, traj, zeta)
    plant = Plant(m)
    return d, law, sampled.check(plant, law, traj, TS), sampled.check(plant, law, traj, 2 * TS, h=TS)


def _rest_error(m, law, traj, payload=1.0):
    """max |q_e| over the second after the motion (from 0.2 rad), and whether the run diverged."""
    tf = float(traj.tf)
    run = simulate(Plant(m, payload), law.step, traj, tf + 1.0, TS, 0.001, 0.2, state=law.initial_state())
    return run, (np.abs(run.q - run.qr)[run.t > tf].max() if not run.diverged else np.inf)


def test_designed_robust_gains_are_stable_with_the_margin_on_every_shipped_arm(model):
    """The robust law (Eq. 34, Eq. 44 bounds, the default zeta) on gains designed for it, with the boundary layer the
    design chose travelling in the gains: the sampled-data check (central differences of the real plant and law, the
    layer's saturation included) finds it stable at T_s = 2 ms and at 2 T_s, and from 0.2 rad the simulated loop
    converges: over the second after the motion max |q_e| is below 1 % of the initial error (the slow modes are -4 1/s
    or faster, so of the initial error at most e^-20 is left after tf + 1 >= 5 s; what remains is the offset the
    simplified model leaves at rest, which the tracking target is about and `zetagen gains` reports)."""
    m = model
    traj = generator.load_trajectory(generator.default_trajectory(m.robot.name))
    d, law, at_ts, at_twice = _robust_checked(m, traj)
    assert d.gains.boundary_layer is not None and law.boundary_layer == d.gains.boundary_layer and law.dc1 == "alternative"
    assert at_ts.stable and at_twice.stable, (at_ts.summary(), at_twice.summary())
    run, rest = _rest_error(m, law, traj)
    assert not run.diverged and rest <= 0.01 * 0.2, rest


def test_the_demo_arm_meets_the_issues_figure_with_the_designed_robust_gains():
    """Issue 20's figure for the demo (bartoszewicz3, robust law, zeta = 2, its trajectory, T_s = 2 ms): from 0.2 rad
    with the last link at 1.2x its mass, max |q_e| over the last second of the motion (what the demo prints) <= 1e-3
    rad, and the chattering (total variation of tau per second, computed here from the run's torques) at most 1.5x the
    exact law's on the same gains, payload and motion. The paper's gains on the same loop miss the figure by far
    (0.09 rad at 10 ms in the issue; at 2 ms as well), so the test can fail."""
    m = generator.exact_model("bartoszewicz3")
    traj = generator.load_trajectory("bartoszewicz3_default")
    d, law, at_ts, at_twice = _robust_checked(m, traj, zeta=2)
    assert at_ts.stable and at_twice.stable, (at_ts.summary(), at_twice.summary())
    tf = float(traj.tf)
    figures = {}
    for name, g in (("designed", d.gains), ("paper", make_gains(m.n, dt=TS))):
        lw = law if name == "designed" else make_law("robust", m, g, traj, 2)
        run = simulate(Plant(m, 1.2), lw.step, traj, tf, TS, 0.001, 0.2, state=lw.initial_state())
        ex = make_law("exact", m, g, traj)
        ref = simulate(Plant(m, 1.2), ex.step, traj, tf, TS, 0.001, 0.2, state=ex.initial_state())
        last = run.t >= tf - 1.0
        figures[name] = (run.diverged, np.abs(run.q - run.qr)[last].max(), _tv(run.tau, tf) / _tv(ref.tau, tf))
    diverged, worst, ratio = figures["designed"]
    assert not diverged and worst <= 1e-3 and ratio <= 1.5, figures
    assert figures["paper"][0] or figures["paper"][1] > 1e-2, figures


def test_designed_robust_gains_travel_into_the_generated_controller(tmp_path):
    """`generate --gains designed --law robust` writes the boundary layer and dC1 form the design chose into report.json
    (what verify rebuilds the law from), equal to design()'s here."""
    import json

    r = subprocess.run([sys.executable, "-m", "generator", "generate", "bartoszewicz3", "--law", "robust", "--zeta", "2",
                        "--gains", "designed", "--dt", str(TS), "--out", str(tmp_path / "g")], cwd=ROOT, capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    report = json.loads((tmp_path / "g" / "report.json").read_text())
    m = generator.exact_model("bartoszewicz3")
    d = design(m, generator.load_trajectory("bartoszewicz3_default"), TS, law="robust", zeta=2)
    assert report["gains"]["boundary_layer"] == d.gains.boundary_layer and report["dc1"] == "alternative", report["gains"]


SO101 = "so_arm_description/urdf/so101.urdf"
SO101_MOTION = b"""kind = "quintic"
waypoints = [
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.5],
    [0.8, -0.6, 0.7, 0.5, 1.0, 1.0],
    [-0.6, 0.5, -0.5, -0.4, -0.8, 0.2],
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.5],
]
durations = [1.2, 1.4, 1.2]
"""


def test_the_so101_from_example_robot_data_gets_a_stable_robust_controller(tmp_path):
    """Issue 20: the SO-101 imported from example-robot-data's URDF (`import-urdf`, the chain to the moving jaw: six
    joints, links of 12 to 104 g, no armature) got spectral radius 2909 at 2 ms with the paper's gains. With gains
    designed for the robust law: stable at T_s and at 2 T_s by the sampled-data check, and from 0.2 rad the simulated
    loop converges: over the second after the motion max |q_e| is below 1 % of the initial error (as on the shipped
    arms; a pick-and-place written here, inside the joint limits)."""
    from test_urdf import DATA

    if not (DATA / SO101).exists():
        pytest.skip("example-robot-data is not installed")
    robot = tmp_path / "so101.toml"
    r = subprocess.run([sys.executable, "-m", "generator", "import-urdf", str(DATA / SO101), "--tip", "moving_jaw_so101_v1_link",
                        "--out", str(robot)], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    (tmp_path / "motion.toml").write_bytes(SO101_MOTION)
    m = generator.exact_model(str(robot))
    traj = generator.load_trajectory(str(tmp_path / "motion.toml"), m.robot)
    d, law, at_ts, at_twice = _robust_checked(m, traj)
    assert at_ts.stable and at_twice.stable, (at_ts.summary(), at_twice.summary())
    run, rest = _rest_error(m, law, traj)
    assert not run.diverged and rest <= 0.01 * 0.2, rest


def test_robust_gains_file_carries_the_boundary_layer_and_dc1(tmp_path):
    """`zetagen gains --law robust --write FILE`: the file reads back (`load_gains`) with the design's boundary layer and
    dC1 form, bit for bit, so `--gains FILE` runs the law the design assessed."""
    from generator.control import load_gains

    out = tmp_path / "g.toml"
    r = subprocess.run([sys.executable, "-m", "generator", "gains", "bartoszewicz3", "--dt", str(TS), "--law", "robust",
                        "--write", str(out), "--delay", "0", "--velocity-filter", "exact"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr  # the ideal loop's design passes its assessment (the chain's: below)
    g = load_gains(out, 3)
    d = design(generator.exact_model("bartoszewicz3"), generator.load_trajectory("bartoszewicz3_default"), TS, law="robust",
               sensing=IDEAL)
    assert g.boundary_layer == d.gains.boundary_layer and g.dc1 == d.gains.dc1 == "alternative"
    assert np.array_equal(g.Omega, d.gains.Omega)


def test_a_bad_dc1_in_a_gains_file_is_a_one_line_error(tmp_path):
    bad = tmp_path / "g.toml"
    bad.write_text('dc1 = "sometimes"\n')
    r = subprocess.run([sys.executable, "-m", "generator", "simulate", "planar2", "--law", "exact", "--gains", str(bad)],
                       cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 2 and "dc1" in r.stderr and "sometimes" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def _chain_run(m, law, traj, t_final, qe0=0.2, chain=Sensing()):
    """A run through the measurement chain only (delay, filtered difference): no quantization, noise, friction or clamp."""
    from dataclasses import replace

    from firmware_sim import realistic

    c = chain.at(TS)
    imp = replace(realistic.Imperfections.ideal(), velocity=c.velocity, cutoff=c.cutoff, delay=c.delay)
    return realistic.simulate(Plant(m), law.step, traj, imp, t_final, TS, 0.001, qe0, state=law.initial_state())


def test_designed_gains_are_stable_through_the_measurement_chain_on_every_shipped_arm(model):
    """The design's default chain (one sample of delay, the encoder's difference through the filter at 1 / (10 T_s)):
    the exact law on the gains designed for it is stable through that chain by the sampled-data check (its Jacobian of
    the sensed map) at T_s and at 2 T_s with the delay doubled, and the simulated loop through the same chain
    (`realistic.simulate`, a different code path: the nonlinear plant stepped sample by sample) converges from 0.2 rad:
    3 s after the motion (12 time constants of the -4 1/s slow mode: e^-12 x 0.2 rad = 1e-6 rad) max |q_e| is below
    1 % of the initial error."""
    m = model
    traj = generator.load_trajectory(generator.default_trajectory(m.robot.name))
    d = design(m, traj, TS)
    chain = Sensing().at(TS)
    assert d.sensing == chain and 0.2 < d.scale < 0.3  # the default chain's share (generator.control.sensing: 0.256)
    law = make_law("exact", m, d.gains, traj)
    plant = Plant(m)
    at_ts = sampled.check(plant, law, traj, TS, sensing=chain)
    at_twice = sampled.check(plant, law, traj, 2 * TS, h=TS, sensing=Sensing(2 * TS, chain.velocity, chain.cutoff))
    assert at_ts.stable and at_twice.stable, (at_ts.summary(), at_twice.summary())
    tf = float(traj.tf)
    run = _chain_run(m, law, traj, tf + 3.0)
    assert not run.diverged and np.abs(run.q - run.qr)[run.t >= run.t[-1] - 1.0].max() <= 0.01 * 0.2


def test_the_chain_turns_the_ideal_loops_robust_design_unstable_and_the_check_sees_it():
    """bartoszewicz3's robust law on gains designed for the ideal loop: the ideal sampled-data check finds it stable, the
    chained one unstable (spectral radius > 1), and the simulation through the chain shows what that instability of
    the linearisation becomes where the layer's saturation bounds it: a limit cycle, its torque's total variation over
    100x that of the gains designed for the chain (measured 3.1e5 against 405 N m/s; with the realistic loop's noise
    and friction on top it diverged to 1 rad). On the gains designed for the chain the check is stable."""
    m = generator.exact_model("bartoszewicz3")
    traj = generator.load_trajectory("bartoszewicz3_default")
    chain = Sensing().at(TS)
    tf = float(traj.tf)
    found = {}
    for name, sensing in (("ideal", IDEAL), ("chain", None)):
        d = design(m, traj, TS, law="robust", zeta=2, sensing=sensing)
        law = make_law("robust", m, d.gains, traj, 2)
        ideal, sensed = sampled.check(Plant(m), law, traj, TS), sampled.check(Plant(m), law, traj, TS, sensing=chain)
        run = _chain_run(m, law, traj, tf)
        found[name] = ideal.spectral_radius, sensed.spectral_radius, run.diverged, _tv(run.tau, float(run.t[-1]))
    assert found["ideal"][0] < 1.0 < found["ideal"][1] and found["chain"][1] < 1.0 and not found["chain"][2], found
    assert found["ideal"][2] or found["ideal"][3] > 100 * found["chain"][3], found


def test_the_chained_check_gives_the_decay_a_simulation_shows():
    """A one-joint arm held at rest (constant D and G: the loop is linear about the reference), the exact law, the
    default chain: the spectral radius rho of the sensed map (central differences of the plant and law) against the
    decay per sample of |q_e| in a simulation through the chain (`realistic.simulate`) from 1e-4 rad, measured once
    the fast modes have died (their radius is below rho^3 here): the two agree to 1e-4 in rho (the simulation's own
    nonlinearity at 1e-4 rad is ~1e-8 relative; central differences 1e-6 steps, ~1e-9)."""
    m = one_joint_model()
    traj = parse_trajectory(b'kind = "quintic"\nwaypoints = [[0.5], [0.5]]\ndurations = [4.0]\n', "t.toml", "t", "toml")
    d = design(m, traj, TS, integral=False)  # with it: tests/test_integral.py
    law = make_law("exact", m, d.gains, traj)
    rho = sampled.check(Plant(m), law, traj, TS, points=3, sensing=Sensing()).spectral_radius
    run = _chain_run(m, law, traj, 3.0, qe0=1e-4)
    e = np.abs(run.q - run.qr)[:, 0]
    k0, k1 = int(1.0 / TS), int(2.0 / TS)  # after 1 s the fast modes (-36 1/s and faster) are down by e^-36
    measured = (e[k1] / e[k0]) ** (1.0 / (k1 - k0))
    assert measured == pytest.approx(rho, abs=1e-4), (measured, rho)


def test_a_delay_splits_into_whole_samples_and_a_rest():
    """sensing.split, shared by the loop simulation, the sampled check and the canonical loop, against hand values:
    a delay written in decimals that is k periods is k whole samples (0.3 / 0.1 is 2.9999999999999996 in
    floating point), a rest below 1e-9 T_s is none."""
    assert split(0.0, 0.002) == (0, 0.0)
    assert split(0.002, 0.002) == (1, 0.0)
    assert split(0.3, 0.1) == (3, 0.0) and 0.3 / 0.1 < 3
    whole, rest = split(0.003, 0.002)
    assert whole == 1 and rest == pytest.approx(0.001, abs=1e-15)
    assert split(0.002 + 1e-13, 0.002) == (1, 0.0)
