"""The drive side of the generated C (generator/drive.py): P_step_encoder's velocity filter against the
first-order recursion's closed form, the torque clamp against hand values, bad --velocity-filter values, and
the C with its own filter and clamp in the realistic loop against the Python loop's filter and drive.

The arm is planar2 (two uniform 1 m / 1 kg rods), and for the clamp a copy of it whose shoulder has
limits.effort = 40 N m and whose elbow has none (the clamp must leave the elbow alone)."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, needs

from generator.cli import main

TS = 0.002
EFFORT = 40.0  # N m on the shoulder: the designed loop's transient from 0.2 rad asks for up to 223 N m there
BASE = ["--law", "exact", "--gains", "designed", "--no-integral", "--dt", str(TS)]  # the hand counts below: no shift


def _generate(out: Path, robot: str, *extra: str) -> Path:
    assert main(["generate", robot, *BASE, *extra, "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def limited(tmp_path_factory):
    """(robot file, trajectory file) of planar2 with the shoulder limited to EFFORT."""
    d = tmp_path_factory.mktemp("limited")
    text = (ROOT / "generator" / "robots" / "planar2.toml").read_text().replace('name = "planar2"', 'name = "planar2lim"')
    first = "acceleration = 20.0 }"
    assert text.count(first) == 2
    text = text.replace(first, f"acceleration = 20.0, effort = {EFFORT} }}", 1)
    traj = (ROOT / "generator" / "trajectories" / "planar2_default.toml").read_text().replace('robot = "planar2"', 'robot = "planar2lim"')
    (d / "planar2lim.toml").write_text(text)
    (d / "traj.toml").write_text(traj)
    return str(d / "planar2lim.toml"), str(d / "traj.toml")


def _c(d: Path, prefix: str, scalar: str = "double"):
    from firmware_sim.cbuild import CController

    return CController(d, prefix, scalar)


@pytest.fixture(scope="module")
def filtered(tmp_path_factory):
    return _generate(tmp_path_factory.mktemp("f50"), "planar2", "--velocity-filter", "50")


@pytest.fixture(scope="module")
def clamped_c(tmp_path_factory, limited):
    robot, traj = limited
    return _generate(tmp_path_factory.mktemp("lim"), robot, "--trajectory", traj, "--velocity-filter", "50")


@needs("gcc")
@pytest.mark.parametrize("cutoff", [50.0, 10.0])
def test_the_c_filter_follows_a_ramp_as_the_first_order_recursion_says(filtered, tmp_path, cutoff):
    """q_k = v k T_s from rest: u_k = v for k >= 1, so y_k = a y_k-1 + (1 - a) v from y_0 = 0 gives
    y_k = v (1 - a^k), with a = exp(-2 pi f_c T_s) computed by hand here."""
    d = filtered if cutoff == 50.0 else _generate(tmp_path / "f10", "planar2", "--velocity-filter", "10")
    c = _c(d, "planar2")
    a = math.exp(-2.0 * math.pi * cutoff * TS)
    assert c.encoder_a == a  # the printed constant is the double's round-trip digits: the same float
    from firmware_sim.realistic import Encoder

    assert Encoder(np.zeros(2), np.zeros(2), "filtered", cutoff, TS, 0).a == a  # the Python loop's filter's
    v = np.array([0.7, -1.3])
    s, z = c.initial_state(), np.zeros(2)
    for k in range(40):
        c.step_encoder(s, v * k * TS, z, z, z)
        expect = v * (1.0 - a**k)  # k = 0: the first call takes the arm to be at rest (u = 0)
        # q_k - q_k-1 rounds to a few ulps of q (|q| <= 0.1 rad here): u within 1e-13 relative of v, and the
        # recursion adds an ulp a step; 1e-12 of |v| bounds both over 40 steps
        assert np.abs(c.velocity(s) - expect).max() <= 1e-12 * np.abs(v).max(), k


@needs("gcc")
def test_the_encoder_entry_point_runs_the_step_with_its_estimate_and_starts_where_told(filtered):
    c = _c(filtered, "planar2")
    a = c.encoder_a
    rng = np.random.default_rng(1)
    s = c.initial_state()
    q_prev, qd0 = np.array([0.1, -0.2]), np.array([0.5, 0.25])
    c.encoder_start(s, q_prev, qd0)
    q, qr, qdr, qddr = q_prev + 0.003, *rng.uniform(-0.5, 0.5, (3, 2))
    tau = c.step_encoder(s, q, qr, qdr, qddr)
    qd = a * qd0 + (1.0 - a) * ((q - q_prev) / TS)  # Encoder.read's order: u first
    assert np.array_equal(c.velocity(s), qd)  # the same operations in the same order: the same doubles
    assert np.array_equal(tau, c.step(c.initial_state(), q, qd, qr, qdr, qddr))  # P_step given that estimate


@needs("gcc")
def test_none_is_the_raw_backward_difference_also_in_float(tmp_path):
    d = _generate(tmp_path / "none", "planar2", "--velocity-filter", "none", "--scalar", "float")
    c = _c(d, "planar2", "float")
    assert c.encoder_a == 0.0
    s, z = c.initial_state(), np.zeros(2)
    c.encoder_start(s, np.array([0.25, 0.5]), z)
    c.step_encoder(s, np.array([0.26, 0.48]), z, z, z)
    # float: q to 6e-8 relative (0.5 rad: 3e-8 rad), over T_s = 2 ms: 1.5e-5 rad/s per operand
    assert c.velocity(s) == pytest.approx([5.0, -10.0], abs=1e-4)


@needs("gcc")
def test_the_clamp_clamps_beyond_the_limit_sets_the_bit_and_clears_it_next_step(clamped_c, limited):
    from generator.app.verify import load, rebuild

    report, d = load(clamped_c)
    law, m, _ = rebuild(report)
    c = _c(d, "planar2lim")
    assert m.robot.effort_limits.tolist() == [EFFORT, math.inf]
    z = np.zeros(2)
    q = np.array([0.3, -0.4])
    for sign in (1.0, -1.0):
        big = np.array([sign * 60.0, sign * 60.0])  # rad/s^2: D qddr alone is ~100 N m on the shoulder, ~20 on the elbow
        raw = law.step(law.initial_state(), q, z, q, z, big)
        assert abs(raw[0]) > EFFORT and abs(raw[1]) > 1.0
        s = c.initial_state()
        tau = c.step(s, q, z, q, z, big)
        assert tau[0] == sign * EFFORT  # clamped to the limit exactly
        assert tau[1] == pytest.approx(raw[1], rel=1e-10)  # the elbow has no limit: untouched
        assert int(s.torque_saturated) == 1 and c.torque_saturated(s).tolist() == [True, False]
        small = law.step(law.initial_state(), q, z, q, z, z)
        assert abs(small[0]) < EFFORT
        assert c.step(s, q, z, q, z, z) == pytest.approx(small, rel=1e-10)
        assert int(s.torque_saturated) == 0  # cleared on the step within the limit
    # the report's count has the clamp's two comparisons, which the instrumented build executes
    assert report["ops"]["cmp"] == 2 and report["drive"]["torque_limits"] == [EFFORT, None]


@needs("g++")
def test_the_clamps_comparisons_and_the_filters_operations_are_counted(clamped_c):
    from generator.app.verify import check_op_count, load

    report, d = load(clamped_c)
    assert report["drive"]["velocity_filter"]["ops"] == {"add": 4, "mul": 4, "div": 2}  # 2 joints: u's sub and div, a y + b u
    r = check_op_count(d, report)
    # the step (the exact law's Slotine-Li recursion with the clamp, 59) and the filter's 10
    assert r.passed and "planar2lim_step_encoder 69, the step's and the filter's 69" in r.detail, r.detail


@needs("gcc")
def test_fixed_point_clamps_at_the_limit_in_taus_q_format(tmp_path, limited):
    from generator.fixed import quantise

    robot, traj = limited
    d = _generate(tmp_path / "q", robot, "--trajectory", traj, "--scalar", "q")
    c = _c(d, "planar2lim", "q")
    f = c.frac["tau"]
    # inside the envelope the step was analysed for (it clamps its inputs to it, fixed.FixedPrinter.clamps), with the
    # largest negative position error it holds: the feedback asks for far more than EFFORT on joint 1
    env = json.loads((d / "report.json").read_text())["fixed"]["envelope"]
    q, qr = np.array(env["q"][0]), np.array(env["qr"][1])
    z = np.zeros(2)
    s = c.initial_state()
    tau = c.step(s, q, z, qr, z, z)
    assert tau[0] == quantise(EFFORT, f) * 2.0**-f and int(s.torque_saturated) & 1
    assert int(s.saturation) == 0  # the drive's clamp, not an input outside the envelope
    assert "torque_saturated" in (d / "planar2lim.h").read_text() and "saturation;" in (d / "planar2lim.h").read_text()


@pytest.mark.parametrize("value", ["-1", "0", "abc", "nan", "inf"])
def test_generate_refuses_a_bad_velocity_filter_with_one_line(value, tmp_path, capsys):
    assert main(["generate", "planar2", *BASE, "--velocity-filter", value, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"--velocity-filter = '{value}'" in err[0] and "Hz" in err[0], err
    assert not (tmp_path / "o").exists()


def test_fixed_point_refuses_the_filter_with_one_line(tmp_path, capsys):
    assert main(["generate", "planar2", *BASE, "--scalar", "q", "--velocity-filter", "50", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--velocity-filter" in err[0] and "--scalar q" in err[0], err


def test_without_the_flag_the_spec_and_report_do_not_mention_it(tmp_path):
    d = _generate(tmp_path / "plain", "planar2")
    report = json.loads((d / "report.json").read_text())
    assert "velocity_filter" not in report["spec"] and "drive" not in report
    assert "step_encoder" not in (d / "planar2.h").read_text() and "torque_saturated" not in (d / "planar2.h").read_text()


@needs("gcc")
def test_a_filtered_controller_regenerates_byte_identically(filtered):
    from generator.app.verify import load, regenerated

    report, d = load(filtered)
    assert report["spec"]["velocity_filter"] == 50.0
    gen = regenerated(report)[3]
    assert all((d / name).read_text() == text for name, text in gen.files.items())


@needs("gcc")
def test_the_c_with_its_own_filter_and_clamp_runs_the_realistic_loop_as_the_python_loop(clamped_c):
    """verify's "realistic C": the same P_step, fed by the C's filter or by the Python loop's; in double the same
    operations in the same order, so the runs agree to the bit (the check allows 1e-9 rad: verify.py says why);
    then against the Python law in the Python loop, where the C's 1e-14 relative torques can move an encoder
    reading by a count now and then: the figures agree to 1 % (as tests/test_realistic.py finds for P_step)."""
    from firmware_sim import realistic_report as RR
    from firmware_sim.realistic import Imperfections
    from generator.app.verify import check_realistic_c, filter_of, load, rebuild

    report, d = load(clamped_c)
    law, m, traj = rebuild(report)
    c = _c(d, "planar2lim")
    r = check_realistic_c(c, m, traj, report)
    assert r.passed and "max |q_C - q_Python| 0.00e+00" in r.detail and "saturated samples the same" in r.detail, r.detail
    imp = filter_of(report, Imperfections()).at(TS)
    assert imp.velocity == "filtered" and imp.cutoff == 50.0
    a = RR.report(m, c, "exact", law.gains, traj, imp)
    b = RR.report(m, law, "exact", law.gains, traj, imp)  # the Python drive clamps the law's command
    assert a.saturation_time > 0  # the C's own clamp is counted (the drive then sees commands within the limit)
    assert a.summary.rms_error == pytest.approx(b.summary.rms_error, rel=1e-2)
    assert a.saturation_time == pytest.approx(b.saturation_time, rel=1e-2, abs=2 * TS)


@needs("gcc")
def test_the_loop_refuses_a_controller_whose_filter_is_not_its_own(filtered):
    from firmware_sim import realistic
    from firmware_sim.plant import Plant
    from generator.model import exact_model
    from generator.trajectory import load_trajectory

    c = _c(filtered, "planar2")
    m = exact_model("planar2")
    traj = load_trajectory("planar2_default", m.robot)
    imp = realistic.Imperfections(cutoff=20.0)
    with pytest.raises(ValueError, match="filters with a"):
        realistic.simulate(Plant(m), c.step, traj, imp, 0.01, TS, 0.001, state=c.initial_state(), drive=c)


@needs("gcc")
def test_verify_realistic_runs_a_filtering_controller_on_its_own_filter(filtered, monkeypatch):
    from firmware_sim import realistic_report as RR
    from firmware_sim.realistic import Imperfections
    from generator.app.verify import check_realistic, load

    monkeypatch.setattr(RR, "DELAY_STEPS", 1)  # the margins' searches cut short: the wiring, not the margins
    monkeypatch.setattr(RR, "NOISE_CAP", 1.0)
    monkeypatch.setattr(RR, "PAYLOAD_CAP", 1.25)
    report, d = load(filtered)
    # the loop's cutoff gives way to the C's; 0.1 rad: above planar2's Coulomb band (0.069 rad, docs/realistic-loop.md)
    r = check_realistic(report, d, Imperfections(cutoff=20.0), tolerance=0.1)
    assert r.passed and r.detail.startswith("planar2_step_encoder given the encoder's q alone"), r.detail


def test_no_byte_identity_case_has_a_torque_limit():
    """Why tests/data/reference_c was not regenerated for the clamp: none of its robots gives limits.effort, so the
    clamp leaves their C as it was (test_byte_identity compares it)."""
    from generator.robot import load_robot

    cases = (ROOT / "tests" / "data" / "reference_c" / "cases.txt").read_text().splitlines()
    robots = {line.split()[1] for line in cases if line.strip()}
    assert robots == {"bartoszewicz3", "planar2", "puma560_3"}
    assert all(np.isinf(load_robot(r).effort_limits).all() for r in robots)
