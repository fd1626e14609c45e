"""Degenerate but legitimate robots (issue 18, item 2), each through `inspect`, `simplify`, `generate` and `verify` on
the command line, and checked from outside: against Pinocchio, against the hand-computed coefficients, and by the
generated C's torques at rest.

- no gravity load: planar2 with g = 0, and planar2 moving in a horizontal plane, in a rotated base frame (gravity along
  the joint axes, which is not a coordinate axis: the potential is constant, but only up to rounding);
- massless links: a middle link without mass, and every link massless but the last (under accept_nonphysical), and
  an arm of rotors only (massless links, armatures: D constant, no G although g is not 0);
- a prismatic-only arm: a three-axis Cartesian gantry, gravity along its z (D and G constant, no h at all).

And two inputs that are not robots, a one-line error with status 2: a joint that moves no inertia (D_ii = 0, D(q)
singular everywhere) and a link 1e300 m long.
"""
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, dynamics_rounding, needs_verify, random_states, term_scale

import generator
from firmware_sim.cbuild import CController

# one worker runs this file: the controllers generated once (module fixture) are shared by its tests
pytestmark = pytest.mark.xdist_group("degenerate")

EPS = 2.0**-52

# planar2 (generator/robots/planar2.toml: uniform 1 m / 1 kg rods, lc = 0.5, I = 1/12), with a gravity and the first
# joint's placement rpy substituted. Its coefficients by hand (that file's comment), with no gravity load:
# d11 = 5/3 + cos q2, d12 = 1/3 + cos(q2)/2, d22 = 1/3, h112 = h122 = -sin(q2)/2, h211 = sin(q2)/2.
PLANAR = """
name = "NAME"
gravity = GRAVITY
viscous_friction = [0.1, 0.1]
[[joints]]
name = "shoulder"
type = "revolute"
origin = { xyz = [0.0, 0.0, 0.0], rpy = RPY }
axis = [0.0, 0.0, 1.0]
limits = { position = [-3.14159, 3.14159], velocity = 3.0, acceleration = 20.0 }
link = { mass = 1.0, com = [0.5, 0.0, 0.0], inertia = [0.0, 0.0833333333333333, 0.0833333333333333, 0.0, 0.0, 0.0] }
[[joints]]
name = "elbow"
type = "revolute"
origin = { xyz = [1.0, 0.0, 0.0], rpy = [0.0, 0.0, 0.0] }
axis = [0.0, 0.0, 1.0]
limits = { position = [-3.14159, 3.14159], velocity = 3.0, acceleration = 20.0 }
link = { mass = 1.0, com = [0.5, 0.0, 0.0], inertia = [0.0, 0.0833333333333333, 0.0833333333333333, 0.0, 0.0, 0.0] }
"""
PLANAR_K = {"d11": {"1": 5 / 3, "cos(q2)": 1.0}, "d12": {"1": 1 / 3, "cos(q2)": 0.5}, "d22": {"1": 1 / 3},
            "h112": {"sin(q2)": -0.5}, "h122": {"sin(q2)": -0.5}, "h211": {"sin(q2)": 0.5}}


def _rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF's fixed-axis roll, pitch, yaw: Rz(yaw) Ry(pitch) Rx(roll), written out here (not generator.geometry)."""
    cr, sr, cp, sp, cy, sy = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw), math.sin(yaw)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


TILT = (0.3, -0.7, 1.1)
# gravity along the rotated joint axes R z: the arm moves in the plane normal to g, a horizontal plane
G_TILT = _rpy(*TILT) @ np.array([0.0, 0.0, -9.81])


def planar(name: str, gravity, rpy=(0.0, 0.0, 0.0)) -> str:
    return (PLANAR.replace("NAME", name).replace("GRAVITY", repr([float(x) for x in gravity]))
            .replace("RPY", repr([float(x) for x in rpy])))


# bartoszewicz3's geometry (its DH frames and Table 1 for link 1), with link 2 and/or link 1 massless; link 3 carries a
# tool wide enough (int y^2 dm = int z^2 dm = 0.3 kg m^2) that D's smallest eigenvalue, with the middle link's inertia
# gone, keeps the default gains' fast mode stable at T_s = 2 ms (with Table 1's thin link 3 it is 0.018 kg m^2, and
# the loop needs T_s = 0.5 ms)
MASSLESS = 'mass = 0.0, first_moment = [0.0, 0.0, 0.0], second_moment = [0.0, 0.0, 0.0], accept_nonphysical = "WHY"'
THREE = """
name = "NAME"
angle_unit = "deg"
gravity = [0.0, 0.0, -9.81]
viscous_friction = [0.0, 0.0, 0.0]
[[joints]]
name = "q1"
type = "revolute"
dh = { a = 0.0, alpha = 90.0, d = 0.5, theta = 0.0 }
limits = { position = [-170.0, 170.0], velocity = 180.0, acceleration = 720.0 }
link = { LINK1 }
[[joints]]
name = "q2"
type = "revolute"
dh = { a = 0.5, alpha = 0.0, d = 0.0, theta = 0.0 }
limits = { position = [-170.0, 170.0], velocity = 180.0, acceleration = 720.0 }
link = { LINK2 }
[[joints]]
name = "q3"
type = "revolute"
dh = { a = 0.6, alpha = 0.0, d = 0.0, theta = 0.0 }
limits = { position = [-170.0, 170.0], velocity = 180.0, acceleration = 720.0 }
link = { mass = 3.5, first_moment = [-0.3, 0.0, 0.0], second_moment = [0.12, 0.3, 0.3] }
"""
LINK1 = "mass = 5.5, first_moment = [0.0, -0.625, 0.0], second_moment = [0.000391, 0.208, 0.000391]"
LINK2 = "mass = 4.0, first_moment = [-0.375, 0.0, 0.0], second_moment = [0.125, 0.000115, 0.000115]"


def three(name: str, link1: str, link2: str) -> str:
    return THREE.replace("NAME", name).replace("LINK1", link1).replace("LINK2", link2)


# three prismatic joints along x, y, z, each carrying the next; gravity along z. By hand: D = diag(m1 + m2 + m3,
# m2 + m3, m3) = diag(21, 9, 3) kg, G = (0, 0, m3 g) = (0, 0, 29.43) N, and no h (D is constant).
GANTRY = """
name = "gantry"
description = "Cartesian gantry: prismatic x, y, z; gravity along z"
gravity = [0.0, 0.0, -9.81]
viscous_friction = [5.0, 5.0, 5.0]
[[joints]]
name = "x"
type = "prismatic"
origin = { xyz = [0.0, 0.0, 0.0], rpy = [0.0, 0.0, 0.0] }
axis = [1.0, 0.0, 0.0]
limits = { position = [-0.5, 0.5], velocity = 1.0, acceleration = 5.0 }
link = { mass = 12.0, com = [0.0, 0.2, 0.1], inertia = [0.5, 0.3, 0.4, 0.0, 0.0, 0.0] }
[[joints]]
name = "y"
type = "prismatic"
origin = { xyz = [0.0, 0.0, 0.2], rpy = [0.0, 0.0, 0.0] }
axis = [0.0, 1.0, 0.0]
limits = { position = [-0.4, 0.4], velocity = 1.0, acceleration = 5.0 }
link = { mass = 6.0, com = [0.05, 0.0, 0.0], inertia = [0.1, 0.1, 0.1, 0.0, 0.0, 0.0] }
[[joints]]
name = "z"
type = "prismatic"
origin = { xyz = [0.0, 0.0, -0.1], rpy = [0.0, 0.0, 0.0] }
axis = [0.0, 0.0, 1.0]
limits = { position = [-0.3, 0.3], velocity = 1.0, acceleration = 5.0 }
link = { mass = 3.0, com = [0.0, 0.0, -0.1], inertia = [0.02, 0.02, 0.01, 0.0, 0.0, 0.0] }
"""
GANTRY_K = {"d11": {"1": 21.0}, "d22": {"1": 9.0}, "d33": {"1": 3.0}, "g3": {"1": 3.0 * 9.81}}

# planar2's joints with massless links and armatures (a test bench of two geared motors): D = diag(0.5, 0.2) kg m^2,
# no h, and no G although g = -9.81 y (nothing has mass)
ROTORS = (planar("rotors", [0.0, -9.81, 0.0])
          .replace("link = { mass = 1.0, com = [0.5, 0.0, 0.0], inertia = [0.0, 0.0833333333333333, 0.0833333333333333, "
                   "0.0, 0.0, 0.0] }", 'link = { mass = 0.0, com = [0.0, 0.0, 0.0], inertia = [0.0, 0.0, 0.0, 0.0, 0.0, '
                   '0.0], accept_nonphysical = "rotors only: the links are negligible" }'))
ROTORS = ROTORS.replace('name = "shoulder"', 'name = "shoulder"\narmature = 0.5', 1).replace(
    'name = "elbow"', 'name = "elbow"\narmature = 0.2', 1)
ROTORS_K = {"d11": {"1": 0.5}, "d22": {"1": 0.2}}

# rest to rest quintics of 1.5 s: peaks 1.875 D/T and 5.774 D/T^2 (docs/trajectory-format.md) within every limit
TRAJ2 = 'kind = "quintic"\nwaypoints = [[0.0, 0.0], [1.0, -0.8], [0.0, 0.0]]\ndurations = [0.75, 0.75]\n'
TRAJ3 = 'kind = "quintic"\nwaypoints = [[0.0, 0.0, 0.0], [0.8, 0.6, -0.7], [0.0, 0.0, 0.0]]\ndurations = [0.9, 0.9]\n'
TRAJ_GANTRY = 'kind = "quintic"\nwaypoints = [[0.0, 0.0, 0.0], [0.3, -0.2, 0.15], [0.0, 0.0, 0.0]]\ndurations = [0.75, 0.75]\n'

# case: (robot file, trajectory, zeta, hand-computed K by coefficient and basis function or None, no gravity load)
CASES = {
    "zero_gravity": (planar("zerog", [0.0, 0.0, 0.0]), TRAJ2, 2, PLANAR_K, True),
    "horizontal": (planar("horizontal", [0.0, 0.0, -9.81]), TRAJ2, 2, PLANAR_K, True),
    "horizontal_tilted": (planar("tilted", G_TILT, TILT), TRAJ2, 2, PLANAR_K, True),
    "massless_middle": (three("midless", LINK1, MASSLESS.replace("WHY", "a bare joint housing")), TRAJ3, 3, None, False),
    "massless_but_last": (three("tiponly", MASSLESS.replace("WHY", "only the tool has mass"),
                                MASSLESS.replace("WHY", "only the tool has mass")), TRAJ3, 3, None, False),
    "rotors_only": (ROTORS, TRAJ2, 1, ROTORS_K, True),
    "gantry": (GANTRY, TRAJ_GANTRY, 1, GANTRY_K, False),
}

# what each law is on the command line; "fixed" is int32 fixed point
LAWS = {"exact": lambda z: ["--law", "exact"], "robust": lambda z: ["--law", "robust", "--zeta", str(z)],
        "adaptive": lambda z: ["--law", "adaptive", "--zeta", str(z)],
        "fixed": lambda z: ["--law", "exact", "--scalar", "q"]}
# What `verify` runs on (each 3-5 s of one core): every law, fixed point included, on the zero-gravity arm; one law on
# each other case, the three double laws spread across them. Every case's exact law is also generated, for the checks against Pinocchio below; the
# plain horizontal arm's controllers are the zero-gravity arm's, byte for byte (test_horizontal_is_zero_gravity).
VERIFIED = [("zero_gravity", "exact"), ("zero_gravity", "robust"), ("zero_gravity", "adaptive"), ("zero_gravity", "fixed"),
            ("horizontal_tilted", "robust"), ("massless_middle", "robust"), ("massless_but_last", "adaptive"),
            ("rotors_only", "exact"), ("gantry", "adaptive")]


def zetagen(*args):
    return subprocess.run([sys.executable, "-m", "generator", *map(str, args)], capture_output=True, text=True, cwd=ROOT)


class Arms:
    """The cases' files in one directory, and their controllers, each generated once on first use."""

    def __init__(self, root):
        self.root, self._dirs, self._built = root, {}, {}

    def robot(self, case: str):
        path = self.root / f"{case}.toml"
        if not path.exists():
            path.write_text(CASES[case][0])
        return path

    def trajectory(self, case: str):
        path = self.root / f"{case}_trajectory.toml"
        if not path.exists():
            path.write_text(CASES[case][1])
        return path

    def generated(self, case: str, law: str):
        if (case, law) not in self._dirs:
            out = self.root / f"{case}-{law}"
            r = zetagen("generate", self.robot(case), *LAWS[law](CASES[case][2]), "--trajectory", self.trajectory(case),
                        "--dt", "0.002", "--out", out)
            assert r.returncode == 0, r.stderr
            self._dirs[(case, law)] = out
        return self._dirs[(case, law)]

    def controller(self, case: str, law: str) -> tuple[CController, dict]:
        """The generated C of (case, law) built with cffi, and its report.json."""
        if (case, law) not in self._built:
            d = self.generated(case, law)
            rep = json.loads((d / "report.json").read_text())
            self._built[(case, law)] = CController(d, rep["prefix"]), rep
        return self._built[(case, law)]


@pytest.fixture(scope="module")
def arms(tmp_path_factory):
    return Arms(tmp_path_factory.mktemp("degenerate"))


@pytest.mark.parametrize("case", CASES)
def test_inspect_and_simplify(arms, case):
    """`inspect` lists the coefficients the hand computation has (none g without a gravity load, none h for the
    gantry) and `simplify` bounds a gravity error of exactly 0 where there is no gravity."""
    _, _, zeta, hand, no_load = CASES[case]
    r = zetagen("inspect", arms.robot(case), "--json")
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    names = [c["name"] for c in data["coefficients"]]
    if hand is not None:
        assert names == list(hand) and data["p"] == len({t for row in hand.values() for t in row})
    if no_load:
        assert not [c for c in names if c.startswith("g")]
    # Eq. 10 over the tracking-error set and the payload set's Eq. 44 where a bound of 0 must stay 0 through them
    extra = ["--initial-error", "0.2", "--payload", "0.8,1.2"] if case in ("zero_gravity", "gantry") else []
    r = zetagen("simplify", arms.robot(case), "--zeta", zeta, "--trajectory", arms.trajectory(case), "--json", *extra)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    if no_load:
        assert s["matrices"]["G"] == [0.0] * data["n"]  # a coefficient that is exactly zero has a bound of exactly 0
    assert all(np.isfinite(v) for row in s["matrices"]["D"] for v in row)


@pytest.mark.parametrize("case", [c for c in CASES if CASES[c][3] is not None])
def test_coefficients_equal_the_hand_computation(case, tmp_path):
    """K, entry by entry, against the closed forms in the comments above (and every other entry exactly 0). Each
    coefficient is a discrete Fourier transform of 5 samples per angle (3 per prismatic coordinate) of the
    Lagrange-Euler D (or potential): its error is at most a sample's, which rounding bounds by dynamics_rounding(m)
    (the expression's operation count times u) of the terms' magnitude, at most sum |K_row| here."""
    (tmp_path / "arm.toml").write_text(CASES[case][0])
    m = generator.exact_model(str(tmp_path / "arm.toml"), use_cache=False)
    hand = CASES[case][3]
    assert m.coefficients == list(hand)
    tol = dynamics_rounding(m) * max(sum(abs(v) for v in row.values()) for row in hand.values())
    for r, name in enumerate(m.coefficients):
        want = np.array([hand[name].get(b, 0.0) for b in m.basis])
        assert np.abs(m.K[r] - want).max() <= tol, (name, m.K[r], want)
        assert np.count_nonzero(m.K[r]) == len(hand[name])


@pytest.mark.parametrize("case", CASES)
def test_model_matches_pinocchio(case, tmp_path):
    """The exact model's torques equal Pinocchio's RNEA (its own gravity handling, its own mass-zero bodies) at random
    states, to the rounding of the two computations (conftest.dynamics_rounding)."""
    from pinocchio_ref import assert_matches_pinocchio

    (tmp_path / "arm.toml").write_text(CASES[case][0])
    m = generator.exact_model(str(tmp_path / "arm.toml"))
    q, qd, qdd = random_states(m.robot, 50, 18)
    assert_matches_pinocchio(m, zip(q, qd, qdd))


@needs_verify
@pytest.mark.parametrize("case,law", VERIFIED)
def test_generate_and_verify(arms, case, law):
    """`generate` writes the controller and `verify` passes every check, none of them not run (all tools installed)."""
    d = arms.generated(case, law)
    r = zetagen("verify", d, "--json")
    data = json.loads(r.stdout)
    assert r.returncode == 0 and data["status"] == 0, data
    assert data["failed"] == 0 and data["not_run"] == 0 and data["passed"] == len(data["checks"]) >= 10, data
    rep = json.loads((d / "report.json").read_text())
    if rep["bounds"] is not None and CASES[case][4]:
        assert rep["bounds"]["G"] == [0.0] * rep["n"]  # no gravity: its robust term is exactly 0
    if rep["bounds"] is not None and case in ("gantry", "rotors_only"):
        assert np.all(np.array(rep["bounds"]["C"]) == 0.0)  # no h at all: Delta C is exactly 0


@pytest.mark.parametrize("case,law", [("zero_gravity", "exact"), ("zero_gravity", "robust"), ("zero_gravity", "adaptive"),
                                      ("horizontal_tilted", "exact"), ("horizontal_tilted", "robust"),
                                      ("rotors_only", "exact"), ("gantry", "exact"), ("gantry", "adaptive")])
def test_no_gravity_code(arms, case, law):
    """With no gravity load the generated C holds no gravity term: at rest on the reference (q = q_r, qd = qd_r = 0,
    qdd_r = 0) every other term of Eq. 16 / 34 / 47 has a factor that is exactly 0, so the C's torque is exactly 0.0
    at every q, where a gravity term would give G(q) (the gantry, the control: there it is G = (0, 0, m3 g))."""
    c, rep = arms.controller(case, law)
    m = generator.exact_model(str(arms.robot(case)))
    q, _, _ = random_states(m.robot, 30, 5)
    zero = np.zeros(m.n)
    for qi in q:
        tau = c.step(c.initial_state(), qi, zero, qi, zero, zero)
        if case == "gantry":
            # the C's G against the hand value: each of its few operations rounds by eps of at most |G|
            assert np.abs(tau - [0.0, 0.0, 3.0 * 9.81]).max() <= rep["ops"]["total"] * EPS * 29.43
        else:
            assert np.all(tau == 0.0), (qi, tau)


@pytest.mark.parametrize("case", [c for c in CASES if c != "horizontal"])
def test_exact_controller_against_pinocchio(arms, case):
    """The generated exact law's C on the reference (q = q_r, qd = qd_r: the tracking terms vanish) is the inverse
    dynamics, D qdd_r + C qd + B qd + G: against Pinocchio's RNEA at random states. Both round: the C by eps per
    operation of at most the terms' magnitude, Pinocchio and the model's own reference by dynamics_rounding."""
    from pinocchio_ref import pinocchio_model, pinocchio_tau

    c, rep = arms.controller(case, "exact")
    m = generator.exact_model(str(arms.robot(case)))
    pm = pinocchio_model(m.robot)
    q, qd, qdd = random_states(m.robot, 50, 7)
    for x, v, a in zip(q, qd, qdd):
        tau = c.step(c.initial_state(), x, v, x, v, a)
        tol = (dynamics_rounding(m) + rep["ops"]["total"] * EPS) * term_scale(m, x, v, a)
        assert np.abs(tau - pinocchio_tau(pm, m.robot, x, v, a)).max() <= tol


@pytest.mark.parametrize("law", ["exact", "robust"])
def test_horizontal_is_zero_gravity(arms, law):
    """planar2 in a horizontal plane (g along its joint axes, z) has exactly the zero-gravity arm's model: its C and
    header are the zero-gravity arm's, byte for byte once the prefix is renamed and but for the header's hash of the
    inputs (so the latter's verify covers them)."""
    a, b = arms.generated("horizontal", law), arms.generated("zero_gravity", law)
    for ext in ("c", "h"):
        ours = (a / f"horizontal.{ext}").read_text().replace("HORIZONTAL", "ZEROG").replace("horizontal", "zerog")
        theirs = (b / f"zerog.{ext}").read_text()
        assert [x for x in ours.splitlines() if "inputs (sha256)" not in x] == \
            [x for x in theirs.splitlines() if "inputs (sha256)" not in x]


def _one_line_error(r, *parts):
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    for p in parts:
        assert p in lines[0], (p, lines[0])


def test_a_joint_that_moves_nothing_is_an_error(tmp_path):
    """Every link massless and no armature: D(q) = 0, singular everywhere (no law of Eq. 11, no plant). One line and
    status 2 from every command that builds the model, naming the file, the first such joint and why."""
    text = CASES["rotors_only"][0].replace("armature = 0.5\n", "")
    path = tmp_path / "still.toml"
    path.write_text(text)
    for cmd in (["inspect", path], ["simplify", path, "--zeta", 1, "--trajectory", tmp_path / "t.toml"]):
        _one_line_error(zetagen(*cmd), str(path), "joints[1]", "D_11(q) = 0", "moves some inertia")


def test_a_link_of_1e300_m_is_an_error(tmp_path):
    """dh.a = 1e300 is no arm (its D overflows: m a^2 = inf): one line naming the file, the field, the value and the
    limit, status 2; 1 km, the limit itself, still loads."""
    text = three("huge", LINK1, LINK2)
    path = tmp_path / "huge.toml"
    path.write_text(text.replace("a = 0.6,", "a = 1e300,"))
    _one_line_error(zetagen("inspect", path), str(path), "joints[3].dh.a", "1e+300", "within +-1000")
    path.write_text(text.replace("a = 0.6,", "a = 1000.0,"))
    assert zetagen("inspect", path).returncode == 0
    for field, old, new in (("origin.xyz[0]", "xyz = [1.0, 0.0, 0.0]", "xyz = [-2e3, 0.0, 0.0]"),
                            ("link.com[2]", "com = [0.5, 0.0, 0.0]", "com = [0.5, 0.0, 1e300]")):
        path.write_text(planar("far", [0.0, 0.0, 0.0]).replace(old, new, 1))
        _one_line_error(zetagen("inspect", path), str(path), field, "within +-1000")


def test_no_basis_function_at_all():
    """A pruned law can keep no function (every term below its threshold, e.g. along a trajectory that holds a joint
    still): phi is then empty, (0,) or (N, 0), with its rates and derivatives, not a reshape error (main raised one in
    `generate --max-ops` on planar2 along such a trajectory). Checked against the shapes of one real function."""
    from generator import basis

    q = np.zeros((4, 2))
    none = basis.Functions(())
    assert none(q[0]).shape == (0,) and none(q).shape == (4, 0)
    assert [a.shape for a in basis.evaluate_rates((), q, q)] == [(4, 0), (4, 0)]
    assert [a.shape for a in basis.evaluate_derivatives((), q)] == [(4, 0), (4, 0, 2), (4, 0, 2, 2)]
    one = (basis.Term((0, 0), (0, 1), "cos"),)
    assert np.array_equal(basis.Functions(one)(q), np.ones((4, 1)))
