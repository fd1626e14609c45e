"""Trajectories: the three formats, sampling, the shipped defaults, bad input and limit checks."""
from __future__ import annotations

import dataclasses
import math
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from conftest import ROBOTS

import generator
from generator.trajectory import default_trajectory, load_trajectory, shipped_trajectories

EPS = np.finfo(float).eps

QUINTIC = """\
kind = "quintic"
robot = "planar2"
description = "test"
waypoints = [[0.0, 1.0], [0.5, -0.5], [-0.25, 0.0]]
durations = [1.0, 0.5]
"""

FOURIER = """\
kind = "fourier"
omega = 2.0
q0 = [0.1, -0.2]
a = [[0.5, -0.2], [0.3, 0.1]]
b = [[0.1, 0.2], [-0.4, 0.0]]
tf = 3.0
"""


def csv_text(t, q, qd, qdd) -> str:
    """A trajectory CSV; repr() round-trips every float exactly."""
    n = q.shape[1]
    head = ",".join(["t"] + [f"{p}{j}" for p in ("q", "qd", "qdd") for j in range(1, n + 1)])
    rows = [",".join(repr(float(x)) for x in (ti, *a, *b, *c)) for ti, a, b, c in zip(t, q, qd, qdd)]
    return "\n".join([head, *rows]) + "\n"


# Irregular samples (0.4 s to 0.6 s apart) of arbitrary positions, velocities and accelerations.
_rng = np.random.default_rng(7)
CSV_T = np.array([0.0, 0.5, 1.1, 1.5, 2.0])
CSV_Q, CSV_QD, CSV_QDD = _rng.uniform(-1, 1, (5, 2)), _rng.uniform(-1, 1, (5, 2)), _rng.uniform(-2, 2, (5, 2))
CSV = csv_text(CSV_T, CSV_Q, CSV_QD, CSV_QDD)


def write(tmp_path: Path, text: str, name: str = "traj.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def edit(old: str, new: str, base: str) -> str:
    assert base.count(old) == 1, f"not exactly one {old!r} in the base document"
    return base.replace(old, new)


def example(tmp_path: Path, kind: str) -> generator.trajectory.Trajectory:
    text, name = {"quintic": (QUINTIC, "q.toml"), "fourier": (FOURIER, "f.toml"), "csv": (CSV, "c.csv")}[kind]
    return load_trajectory(write(tmp_path, text, name))


KINDS = ["quintic", "fourier", "csv"]


def away_from_breakpoints(traj, count: int, margin: float, seed: int = 0) -> np.ndarray:
    t = np.random.default_rng(seed).uniform(margin, traj.tf - margin, count)
    return t[np.abs(t[:, None] - traj.breakpoints).min(axis=1) > margin]


# --------------------------------------------------------------------------- the formats


@pytest.mark.parametrize("kind", KINDS)
def test_derivatives_agree_with_finite_differences(tmp_path, kind):
    traj = example(tmp_path, kind)
    # Central differences with step d: truncation <= d^2/6 max|x'''|, rounding <= 2 eps max|x| / d.
    # The CSV example is the roughest: max|q'''| = 7.7e2 and max|q''''| = 1.1e4 inside a piece
    # (from its coefficients), so with d = 1e-5 s the error is < 2e-7 + 1e-10 |x|, and
    # tol = 1e-6 (1 + max|x'|) >= 1e-6 leaves 5x (measured: 1.2e-8 for qd, 1.8e-7 for qdd).
    # Points within 2d of a breakpoint are skipped: q'''' of a piecewise quintic jumps there.
    d = 1e-5
    t = away_from_breakpoints(traj, 400, 2 * d)
    q, qd, qdd = traj.sample(t)
    qp, qdp, _ = traj.sample(t + d)
    qm, qdm, _ = traj.sample(t - d)
    assert np.abs((qp - qm) / (2 * d) - qd).max() <= 1e-6 * (1 + np.abs(qd).max())
    assert np.abs((qdp - qdm) / (2 * d) - qdd).max() <= 1e-6 * (1 + np.abs(qdd).max())


@pytest.mark.parametrize("kind", ["quintic", "csv"])  # fourier is one analytic piece
def test_twice_continuously_differentiable_at_every_breakpoint(tmp_path, kind):
    traj = example(tmp_path, kind)
    inner = traj.breakpoints[1:-1]
    # One ulp before a knot is the left piece at s = 1 - 1e-16; the knot itself is the right
    # piece at s = 0. A jump in q, qd or qdd would be O(1). Horner rounding: the terms of qdd
    # reach k (k-1) |c_k| / h^2 ~ 20 * 20 / 0.16 = 2.5e3 (CSV example), so a few eps * 2.5e3
    # ~ 1e-12; tol 1e-11 (1 + |x|) (measured: at most 2.6e-13).
    left = traj.sample(np.nextafter(inner, -np.inf))
    right = traj.sample(inner)
    for a, b in zip(left, right):
        assert np.abs(a - b).max() <= 1e-11 * (1 + np.abs(b).max())


def test_quintic_rests_at_its_waypoints(tmp_path):
    traj = example(tmp_path, "quintic")
    assert traj.kind == "quintic" and traj.n == 2 and traj.tf == 1.5 and traj.robot_name == "planar2"
    assert traj.breakpoints.tolist() == [0.0, 1.0, 1.5]
    q, qd, qdd = traj.sample(traj.breakpoints)
    # At a waypoint the segment starting there is evaluated at s = 0 (exact); at tf the last one
    # at s = 1, a sum of six terms of size <= 15 * |waypoint| (rounding ~1e-14 at most).
    assert np.abs(q - [[0.0, 1.0], [0.5, -0.5], [-0.25, 0.0]]).max() <= 1e-13
    assert np.abs(qd).max() <= 1e-13 and np.abs(qdd).max() <= 1e-12


def test_fourier_is_the_swevers_series(tmp_path):
    traj = example(tmp_path, "fourier")
    t = np.linspace(0, 3, 7)
    w = 2.0 * np.array([1, 2])
    a, b, q0 = np.array([[0.5, -0.2], [0.3, 0.1]]), np.array([[0.1, 0.2], [-0.4, 0.0]]), np.array([0.1, -0.2])
    want = q0 + np.stack([(a[j] / w * np.sin(np.outer(t, w)) - b[j] / w * np.cos(np.outer(t, w))).sum(1) for j in range(2)], 1)
    assert np.abs(traj.sample(t)[0] - want).max() <= 1e-14
    period = load_trajectory(write(tmp_path, edit("omega = 2.0", f"period = {math.pi!r}", FOURIER)))
    assert np.abs(period.sample(t)[0] - want).max() <= 1e-14  # period pi s <=> omega 2 rad/s


def test_csv_reproduces_its_samples(tmp_path):
    traj = example(tmp_path, "csv")
    assert traj.kind == "csv" and traj.n == 2 and traj.tf == 2.0 and traj.name == "c"
    q, qd, qdd = traj.sample(CSV_T)
    assert np.abs(q - CSV_Q).max() <= 1e-12
    assert np.abs(qd - CSV_QD).max() <= 1e-12
    assert np.abs(qdd - CSV_QDD).max() <= 1e-12


def test_csv_of_a_smooth_trajectory_reproduces_it_between_samples(tmp_path):
    # q_j = A_j sin(w_j t + p_j), sampled every H = 0.1 s. The quintic Hermite interpolant on a
    # segment [a, a + H] has e(t) = f^(6)(xi) / 6! (t - a)^3 (t - a - H)^3, so |e| <= M6 H^6 / 46080
    # (M6 = max|f^(6)| = A w^6). e' vanishes twice at each end and once inside (Rolle), so
    # e' = f^(6)/5! (t-a)^2 (t-c) (t-a-H)^2 and |e'| <= M6 H^5 / 1920; e'' vanishes at both ends
    # and twice inside, so |e''| <= M6 H^4 / 96. 1e-12 allows for rounding.
    A, w, p = np.array([1.0, 0.5]), np.array([3.0, 5.0]), np.array([0.3, -1.0])
    H = 0.1
    ts = np.arange(21) * H
    f = lambda t: (A * np.sin(np.outer(t, w) + p), A * w * np.cos(np.outer(t, w) + p), -A * w**2 * np.sin(np.outer(t, w) + p))
    traj = load_trajectory(write(tmp_path, csv_text(ts, *f(ts)), "sin.csv"))
    t = np.linspace(0, 2.0, 4001)
    m6 = A * w**6
    bounds = (m6 * H**6 / 46080, m6 * H**5 / 1920, m6 * H**4 / 96)
    for got, want, bound in zip(traj.sample(t), f(t), bounds):
        assert (np.abs(got - want).max(axis=0) <= bound + 1e-12).all()
    # and the bound is tight for q (within a factor 2 at the segment midpoints): an exact
    # quintic Hermite, not something coarser or something reading the analytic function
    err_q = np.abs(traj.sample(t)[0] - f(t)[0]).max(axis=0)
    assert (err_q >= bounds[0] / 2).all()


@pytest.mark.parametrize("kind", KINDS)
def test_vectorised_and_scalar_sampling_agree(tmp_path, kind):
    traj = example(tmp_path, kind)
    t = np.concatenate([[0.0, traj.tf], traj.breakpoints, np.linspace(0, traj.tf, 37)])
    q, qd, qdd = traj.sample(t)
    assert q.shape == qd.shape == qdd.shape == (len(t), traj.n)
    for i, ti in enumerate(t):
        one = traj.sample(float(ti))
        assert all(x.shape == (traj.n,) for x in one)
        # the same arithmetic; only BLAS may sum the Fourier harmonics in another order
        for a, b in zip(one, (q[i], qd[i], qdd[i])):
            assert np.abs(a - b).max() <= 1e-13 * (1 + np.abs(b).max())
    assert traj.sample(np.empty(0))[0].shape == (0, traj.n)


@pytest.mark.parametrize("t", [-1e-9, 3.0 + 1e-9, float("nan"), [0.0, 1.0, 3.5]])
def test_times_outside_the_trajectory_are_an_error(tmp_path, t):
    traj = example(tmp_path, "fourier")
    with pytest.raises(ValueError) as info:
        traj.sample(t)
    shown = repr(float(t[-1] if isinstance(t, list) else t))
    assert f"t = {shown} s is outside [0, tf] = [0, 3.0] s" in str(info.value)


def test_trajectories_are_immutable(tmp_path):
    traj = example(tmp_path, "quintic")
    with pytest.raises(dataclasses.FrozenInstanceError):
        traj.tf = 2.0
    with pytest.raises(ValueError):
        traj.breakpoints[0] = 1.0
    with pytest.raises(ValueError):
        traj.sample(np.zeros((2, 2)))


# --------------------------------------------------------------------------- shipped defaults


def test_every_shipped_robot_has_a_default():
    assert [default_trajectory(r) for r in ROBOTS] == [f"{r}_default" for r in ROBOTS]
    assert set(shipped_trajectories()) >= {f"{r}_default" for r in ROBOTS}
    kinds = {load_trajectory(default_trajectory(r)).kind for r in ROBOTS}
    assert kinds == {"quintic", "fourier"}
    with pytest.raises(generator.InputError, match="nope: robot = 'nope': expected a robot with a shipped default"):
        default_trajectory("nope")
    text = (resources.files("generator.trajectories") / "bartoszewicz3_default.toml").read_text()
    assert "Fig. 2" in text


@pytest.mark.parametrize("name", ROBOTS)
def test_shipped_default_stays_inside_limits_and_exercises_every_joint(name):
    robot = generator.load_robot(name)
    traj = load_trajectory(default_trajectory(name), robot)  # passes the limit check
    assert traj.robot_name == name and traj.n == robot.n and 3.0 <= traj.tf <= 6.0
    t = np.union1d(np.linspace(0, traj.tf, 50_001), traj.breakpoints)
    q, qd, qdd = traj.sample(t)
    lim = robot.position_limits
    span = lim[:, 1] - lim[:, 0]
    # <= 90 % of each limit: 5 % of the span clear of each position limit
    assert (q.min(axis=0) >= lim[:, 0] + 0.05 * span).all() and (q.max(axis=0) <= lim[:, 1] - 0.05 * span).all()
    assert (np.abs(qd).max(axis=0) <= 0.9 * robot.velocity_limits).all()
    assert (np.abs(qdd).max(axis=0) <= 0.9 * robot.acceleration_limits).all()
    need = np.where(span > 3.3, 1.0, 0.3 * span)
    assert (np.ptp(q, axis=0) >= need).all(), (np.ptp(q, axis=0), need)
    # starts and ends at rest, where it started (so it can be repeated)
    for x in traj.sample([0.0, traj.tf])[1:]:
        assert np.abs(x).max() <= 1e-12
    q0, qf = traj.sample(0.0)[0], traj.sample(traj.tf)[0]
    assert np.abs(q0 - qf).max() <= 1e-12


# --------------------------------------------------------------------------- bad input


def expect_error(path: Path, field: str, value: str | None, expected: str, robot=None) -> generator.InputError:
    """load_trajectory raises InputError "<path>: <field> = <value>: expected ...<expected>..."."""
    with pytest.raises(generator.InputError) as info:
        load_trajectory(path, robot)
    msg = str(info.value)
    head = f"{path}: {field} = " + (f"{value}: expected " if value is not None else "")
    assert msg.startswith(head), msg
    assert expected in msg.split(": expected ", 1)[1], msg
    assert "\n" not in msg, msg
    assert info.value.source == str(path) and info.value.field == field
    return info.value


WP = "waypoints = [[0.0, 1.0], [0.5, -0.5], [-0.25, 0.0]]"
DUR = "durations = [1.0, 0.5]"
TOML_CASES = [
    # (base, old, new, field, value, expected)
    (QUINTIC, WP, "waypoints = [[nan, 1.0], [0.5, -0.5], [-0.25, 0.0]]", "waypoints[0][0]", "nan", "a finite number"),
    (QUINTIC, WP, "waypoints = [[0.0, 1.0], [0.5], [-0.25, 0.0]]", "waypoints[1]", "[0.5]", "a list of 2 numbers"),
    (QUINTIC, WP, 'waypoints = [[0.0, 1.0], [0.5, "x"], [-0.25, 0.0]]', "waypoints[1][1]", "'x'", "a number"),
    (QUINTIC, WP, "waypoints = [[0.0, 1.0]]", "waypoints", "[[0.0, 1.0]]", "at least 2 waypoints"),
    (QUINTIC, WP, "waypoints = [0.0, 1.0]", "waypoints[0]", "0.0", "a non-empty list of numbers"),
    (QUINTIC, DUR, "durations = [inf, 0.5]", "durations[0]", "inf", "a finite number"),
    (QUINTIC, DUR, "durations = [1.0]", "durations", "[1.0]", "a list of 2 durations (s)"),
    (QUINTIC, DUR, "durations = [1.0, 0.0]", "durations[1]", "0.0", "a duration of at least 1e-09 s"),
    (QUINTIC, DUR, "durations = [-1.0, 0.5]", "durations[0]", "-1.0", "a duration of at least 1e-09 s"),
    (QUINTIC, DUR + "\n", "", "durations", "'(missing)'", "this required field"),
    (QUINTIC, 'kind = "quintic"\n', "", "kind", "'(missing)'", "this required field"),
    (QUINTIC, 'kind = "quintic"', 'kind = "spline"', "kind", "'spline'", '"quintic" or "fourier"'),
    (QUINTIC, DUR, DUR + "\nspeed = 2.0", "speed", "2.0", "no such field for kind = 'quintic'"),
    (QUINTIC, DUR, DUR + "\ntf = 2.0", "tf", "2.0", "no such field for kind = 'quintic'"),
    (QUINTIC, 'robot = "planar2"', "robot = 2", "robot", "2", "the name of the robot"),
    (QUINTIC, 'description = "test"', "description = 1.5", "description", "1.5", "a string"),
    (QUINTIC, WP, "waypoints = [[0.0, 1.0", "(syntax)", None, "valid TOML"),
    (FOURIER, "omega = 2.0", "omega = nan", "omega", "nan", "a finite number"),
    (FOURIER, "omega = 2.0", "omega = 0", "omega", "0", "a positive number"),
    (FOURIER, "omega = 2.0", "period = -1.0", "period", "-1.0", "a period of at least 1e-09 s"),
    (FOURIER, "omega = 2.0", "omega = 2.0\nperiod = 3.0", "omega/period", "[2.0, 3.0]", "exactly one of omega"),
    (FOURIER, "omega = 2.0\n", "", "omega/period", "'(missing)'", "exactly one of omega"),
    (FOURIER, "tf = 3.0", "tf = 0.0", "tf", "0.0", "a duration of at least 1e-09 s"),
    (FOURIER, "tf = 3.0\n", "", "tf", "'(missing)'", "this required field of kind = 'fourier'"),
    (FOURIER, "q0 = [0.1, -0.2]", "q0 = [0.1, -0.2, 0.0]", "a", "[[0.5, -0.2], [0.3, 0.1]]", "a list of 3 rows"),
    (FOURIER, "q0 = [0.1, -0.2]", "q0 = [0.1, -inf]", "q0[1]", "-inf", "a finite number"),
    (FOURIER, "b = [[0.1, 0.2], [-0.4, 0.0]]", "b = [[0.1, 0.2], [-0.4]]", "b[1]", "[-0.4]", "a list of 2 numbers"),
    (FOURIER, "a = [[0.5, -0.2], [0.3, 0.1]]", "a = [[0.5, -0.2], [0.3, nan]]", "a[1][1]", "nan", "a finite number"),
    (FOURIER, "tf = 3.0", "tf = 3.0\nwaypoints = []", "waypoints", "[]", "no such field for kind = 'fourier'"),
]


@pytest.mark.parametrize("base, old, new, field, value, expected", TOML_CASES)
def test_bad_toml(tmp_path, base, old, new, field, value, expected):
    expect_error(write(tmp_path, edit(old, new, base)), field, value, expected)


HEAD = "t,q1,q2,qd1,qd2,qdd1,qdd2"
ROW1 = CSV.splitlines()[1]
ROW2 = CSV.splitlines()[2]
CSV_CASES = [
    (HEAD, "t,q1,q2,qd1,qd2,qdd1,qdd3", "header (line 1)", "'t,q1,q2,qd1,qd2,qdd1,qdd3'", f"exactly {HEAD}"),
    (HEAD, "t,q1,q2,qd1,qd2,qdd1", "header (line 1)", "'t,q1,q2,qd1,qd2,qdd1'", "exactly t,q1,..,qn,qd1,..,qdn,qdd1,..,qddn"),
    (HEAD, "time,q1,q2,qd1,qd2,qdd1,qdd2", "header (line 1)", "'time,q1,q2,qd1,qd2,qdd1,qdd2'", f"exactly {HEAD}"),
    (ROW2, "0.5,nan" + ROW2[ROW2.index(",", 4) :], "line 3, q1", "nan", "a finite number"),
    (ROW2, ROW2.rsplit(",", 1)[0] + ",inf", "line 3, qdd2", "inf", "a finite number"),
    (ROW2, ROW2.rsplit(",", 1)[0] + ",abc", "line 3, qdd2", "'abc'", "a number"),
    (ROW2, ROW2.rsplit(",", 1)[0], "line 3", None, "7 comma-separated numbers"),
    (ROW1, "0.25" + ROW1[3:], "line 2, t", "0.25", "0 (the first sample is at t = 0 s)"),
    (ROW2, "0.0" + ROW2[3:], "line 3, t", "0.0", "a time at least 1e-09 s after 0.0 s (strictly increasing)"),
    ("\n1.5,", "\n1.1,", "line 5, t", "1.1", "a time at least 1e-09 s after 1.1 s (strictly increasing)"),
]


@pytest.mark.parametrize("old, new, field, value, expected", CSV_CASES)
def test_bad_csv(tmp_path, old, new, field, value, expected):
    expect_error(write(tmp_path, edit(old, new, CSV), "traj.csv"), field, value, expected)


def test_bad_files(tmp_path):
    expect_error(write(tmp_path, "\n".join(CSV.splitlines()[:2]), "one.csv"), "samples", "1", "at least 2 sample rows")
    expect_error(write(tmp_path, "", "empty.csv"), "header (line 1)", "''", "exactly t,q1,")
    bad = tmp_path / "bin.toml"
    bad.write_bytes(b'kind = "\xff"')
    expect_error(bad, "(file)", "'byte 8'", "UTF-8 text")
    expect_error(tmp_path / "missing.toml", "trajectory", repr(str(tmp_path / "missing.toml")), "a path to a .toml or .csv")
    expect_error(write(tmp_path, QUINTIC, "traj.txt"), "trajectory", None, "a path to a .toml or .csv")


# --------------------------------------------------------------------------- limits

PLANAR2 = "kind = \"quintic\"\nwaypoints = [[0.0, 0.0], {end}]\ndurations = [{T}]\n"


def first_crossing(f, level: float, lo: float = 0.0, hi: float = 0.5) -> float:
    """Bisection for the s in [lo, hi] where the increasing f(s) reaches level."""
    for _ in range(60):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if f(mid) < level else (lo, mid)
    return hi


def limit_error(tmp_path, end: str, T: float, robot) -> tuple[generator.InputError, float]:
    path = write(tmp_path, PLANAR2.format(end=end, T=T))
    with pytest.raises(generator.InputError) as info:
        load_trajectory(path, robot)
    err = info.value
    with pytest.raises(generator.InputError) as again:  # Trajectory.check does the same
        load_trajectory(path).check(robot)
    assert str(again.value) == str(err)
    assert err.source == str(path) and "\n" not in str(err)
    return err, float(err.field.split(" at t = ")[1].removesuffix(" s"))


def test_velocity_violation_names_the_joint_and_the_time(tmp_path):
    robot = generator.load_robot("planar2")  # 3 rad/s, 20 rad/s^2, +-3.14159 rad
    err, t = limit_error(tmp_path, "[0.0, 2.0]", 1.0, robot)
    # elbow 0 -> 2 rad in 1 s: qd = 2 * 30 s^2 (1 - s)^2 reaches 3 rad/s at s* (qdd peaks at 11.5)
    s_star = first_crossing(lambda s: 60 * s**2 * (1 - s) ** 2, 3.0)
    assert err.field.startswith("elbow (joints[2]) velocity at t = ")
    # the first sample past the crossing (samples <= 1 ms apart), shown to 0.1 ms
    assert s_star - 1e-4 <= t <= s_star + 1e-3
    assert 3.0 < err.value < 3.0 + 1e-3 * 20
    assert err.expected == "within +-3 rad/s (joints[2].limits.velocity)"
    assert str(err) == f"{err.source}: {err.field} = {err.value!r}: expected {err.expected}"


def test_position_violation(tmp_path):
    robot = generator.load_robot("planar2")
    # 40 s long, so that 1 ms sampling (40 001 points), not the 10^4 minimum, sets the resolution
    err, t = limit_error(tmp_path, "[3.2, 0.0]", 40.0, robot)
    s_star = first_crossing(lambda s: 3.2 * (10 * s**3 - 15 * s**4 + 6 * s**5), 3.14159, 0.5, 1.0)
    assert err.field.startswith("shoulder (joints[1]) position at t = ")
    assert 40 * s_star - 1e-4 <= t <= 40 * s_star + 1e-3
    assert 3.14159 < err.value <= 3.2
    assert err.expected == "within [-3.142, 3.142] rad (joints[1].limits.position)"


def test_acceleration_violation_comes_first_in_time(tmp_path):
    robot = generator.load_robot("planar2")
    # elbow 0 -> 1 rad in 0.3 s: qdd = (60 s - 180 s^2 + 120 s^3) / 0.09 passes 20 rad/s^2 at
    # t ~ 9 ms, long before qd passes 3 rad/s
    err, t = limit_error(tmp_path, "[0.0, 1.0]", 0.3, robot)
    s_star = first_crossing(lambda s: (60 * s - 180 * s**2 + 120 * s**3) / 0.09, 20.0, 0.0, 0.2)
    assert err.field.startswith("elbow (joints[2]) acceleration at t = ")
    assert 0.3 * s_star - 1e-4 <= t <= 0.3 * s_star + 1e-3
    assert err.expected == "within +-20 rad/s^2 (joints[2].limits.acceleration)"


def test_joint_count_must_match_the_robot(tmp_path):
    path = write(tmp_path, QUINTIC)
    expect_error(path, "joint count", "2", "3, the joints of robot bartoszewicz3", generator.load_robot("bartoszewicz3"))
    with pytest.raises(generator.InputError, match="planar2_default.toml \\(shipped\\): joint count = 2: expected 6"):
        load_trajectory("planar2_default", generator.load_robot("puma560"))
