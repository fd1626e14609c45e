import shutil
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

import generator  # noqa: E402

# What a host `zetagen verify` runs (generator.app.verify.TOOLS without QEMU and the input "trajectory"); libasan
# comes with gcc. A test that needs a tool says so with `needs(...)`, which skips that test alone, and CI
# (.ci/run, which installs every one) fails on any skip.
VERIFY_TOOLS = ("gcc", "g++", "clang", "arm-none-eabi-gcc", "make", "cmake", "cppcheck")
FIRMWARE_TOOLS = VERIFY_TOOLS + ("qemu-system-arm",)


def needs(*tools: str):
    """A skipif marker for one test: the tools (executables on the PATH) it cannot run without."""
    missing = [t for t in tools if shutil.which(t) is None]
    return pytest.mark.skipif(bool(missing), reason="needs " + ", ".join(missing) + " (.ci/run installs them)")


needs_verify = needs(*VERIFY_TOOLS)

# The Panda (p = 13257 basis functions, against 141 for the PUMA 560) is left out of the
# every-robot tests: each would take minutes on it, and the suite has ten. tests/test_panda.py
# runs the whole pipeline on it at the sizes that are its point.
LARGE_ROBOTS = ["panda"]
ROBOTS = [r for r in generator.shipped_robots() if r not in LARGE_ROBOTS]

# A one-joint arm with constant D (and G constant at rest): its loop is linear about a fixed reference, so its
# modes and offsets can be computed by hand (tests/test_design.py, tests/test_integral.py)
ONE_JOINT = """
name = "one"
gravity = [0.0, -9.81, 0.0]
viscous_friction = [0.1]
[[joints]]
name = "a"
type = "revolute"
mdh = { a = 0.0, alpha = 0.0, d = 0.0, theta = 0.0 }
limits = { position = [-3.0, 3.0], velocity = 2.0, acceleration = 5.0 }
link = { mass = 2.0, com = [0.3, 0.0, 0.0], inertia = [0.03, 0.03, 0.05, 0.0, 0.0, 0.0] }
"""


def one_joint_model():
    """The exact model of ONE_JOINT, read from a file as a user's robot is."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "one.toml"
        path.write_text(ONE_JOINT)
        return generator.exact_model(str(path))


# a revolute-prismatic-revolute arm in all three joint forms (mdh, origin + axis)
PRISMATIC_ROBOT = """
name = "rp"
gravity = [0.0, 0.0, -9.81]
viscous_friction = [0.0, 0.0, 0.0]
[[joints]]
name = "a"
type = "revolute"
mdh = { a = 0.0, alpha = 0.0, d = 0.3, theta = 0.0 }
limits = { position = [-3.0, 3.0], velocity = 2.0, acceleration = 5.0 }
link = { mass = 2.0, com = [0.1, 0.0, 0.05], inertia = [0.02, 0.02, 0.01, 0.0, 0.0, 0.0] }
[[joints]]
name = "b"
type = "prismatic"
mdh = { a = 0.2, alpha = -1.5707963267948966, d = 0.1, theta = 0.0 }
limits = { position = [0.0, 0.5], velocity = 0.5, acceleration = 2.0 }
link = { mass = 1.5, com = [0.0, 0.02, -0.1], inertia = [0.01, 0.012, 0.004, 0.001, 0.0, 0.0] }
[[joints]]
name = "c"
type = "revolute"
origin = { xyz = [0.0, 0.05, 0.0], rpy = [0.3, 0.0, 0.2] }
axis = [0.0, 1.0, 1.0]
limits = { position = [-3.0, 3.0], velocity = 2.0, acceleration = 5.0 }
link = { mass = 0.8, com = [0.05, 0.0, 0.02], inertia = [0.003, 0.002, 0.002, 0.0, 0.0005, 0.0] }
"""

# the prismatic arm's variants that reach every path of the recursions (tests/test_control.py, tests/test_exact_limit.py):
# the first joint prismatic too, and a placement that is not a signed permutation with an axis that is not a coordinate
# axis (Rodrigues' matrix, a full 3x3 R_p)
PRISMATIC_VARIANTS = {
    "rp": PRISMATIC_ROBOT,
    "pp": PRISMATIC_ROBOT.replace('name = "a"\ntype = "revolute"', 'name = "a"\ntype = "prismatic"')
    .replace("position = [-3.0, 3.0], velocity = 2.0, acceleration = 5.0 }\nlink = { mass = 2.0",
             "position = [0.0, 0.5], velocity = 2.0, acceleration = 5.0 }\nlink = { mass = 2.0"),
    "tilted": PRISMATIC_ROBOT.replace("mdh = { a = 0.0, alpha = 0.0, d = 0.3, theta = 0.0 }",
                                      'origin = { xyz = [0.1, 0.05, 0.0], rpy = [0.3, 0.4, 0.2] }\naxis = [0.0, 1.0, 1.0]'),
}


@pytest.fixture(scope="session", params=ROBOTS)
def model(request):
    return generator.exact_model(request.param)


def random_states(robot, count, seed):
    """Positions inside the joint limits, velocities and accelerations up to twice their limits."""
    import numpy as np

    rng = np.random.default_rng(seed)
    lim = robot.position_limits
    q = rng.uniform(lim[:, 0], lim[:, 1], (count, robot.n))
    qd = rng.uniform(-2, 2, (count, robot.n)) * robot.velocity_limits
    qdd = rng.uniform(-2, 2, (count, robot.n)) * robot.acceleration_limits
    return q, qd, qdd


def executed_ops(law, law_name: str, ops: dict, out, built=None, tables: str = "auto"):
    """The instrumented build's check (generator.app.verify.check_op_count) of `law` printed to C in `out`,
    against the counts `ops` by kind: the C, compiled over a counting scalar, executes one step and every
    addition, multiplication, ..., comparison it performs is counted, independently of the IR's counter."""
    from generator.app.verify import check_op_count
    from generator.emit import render, write

    gen = render(law, law_name, "double", None, None, built=built, tables=tables)
    write(gen, out)
    # a robot with limits.effort: the step's C also runs the clamp's comparisons (generator.drive), not the IR's
    extra = (gen.report.get("drive") or {}).get("clamp_ops", {})
    ops = dict(ops, **{k: ops[k] + v for k, v in extra.items()}, total=ops["total"] + sum(extra.values()))
    return check_op_count(out, dict(gen.report, ops=ops))


def rounding_tolerance(program, values: dict, scalar: str) -> float:
    """The largest |tau_C - tau_law| rounding explains at one state (first order), for the C of `program`.

    Each of the step's operations, and each input's conversion to the scalar, rounds its result by at most
    u = eps/2 of it in the C and again in the Python law (double): 2u = eps per operation (in float the
    law's own u is 2^-29 of the C's, so eps = 2^-23 covers both). An error passes an addition unchanged and
    a multiplication scaled into the product's magnitude, so it reaches the torque no larger than eps times
    the largest intermediate: tol = (operations + inputs) * eps * max(1, |inputs|, |temporaries|)."""
    from generator import ir

    eps = {"double": 2.0**-52, "float": 2.0**-23}[scalar]
    _, t = ir.evaluate(program, values, temps=True)
    scale = max([1.0] + [abs(x) for x in t] + [abs(float(x)) for v in values.values() for x in v])
    inputs = sum(size for _, size in program.inputs)
    return (program.ops()["total"] + inputs) * eps * scale


def dynamics_rounding(m) -> float:
    """What rounding allows between m.tau and another inverse dynamics, relative to `term_scale`.

    First order, each operation rounds by u = 2^-53 of at most the terms' magnitude: m.tau's CasADi function
    (the expanded Lagrange-Euler model) has N_LE operations, a Newton-Euler recursion (Pinocchio's RNEA,
    the toolbox's rne) about as many as zetagen's own (generator.recursive), N_NE; tol = (N_LE + N_NE) u.
    Measured on the shipped robots (200 random states): at most 4.7 u of term_scale, where this is 941 u
    (planar2) to 40800 u (puma560); the former limit, 1e-9 of the largest torque, is 9e6 u."""
    import casadi as ca

    from generator.recursive import inverse_dynamics

    q, qd, qdd = (ca.SX.sym(k, m.n) for k in ("q", "qd", "qdd"))
    ne = ca.Function("ne", [q, qd, qdd], [inverse_dynamics(m.robot, q, qd, qdd)]).n_instructions()
    le = ca.Function("le", [m.symbolic.q, m.symbolic.qd, m.symbolic.qdd, m.symbolic.theta], [m.symbolic.tau]).n_instructions()
    return (le + ne) * 2.0**-53


def term_scale(m, q, qd, qdd) -> float:
    """The largest magnitude the torque's sums add up: max_i (|D| |qdd| + |C| |qd| + |B| |qd| + |G|)_i."""
    import numpy as np

    return float(np.max(np.abs(m.D(q)) @ np.abs(qdd) + np.abs(m.C(q, qd)) @ np.abs(qd) + np.abs(m.B) @ np.abs(qd)
                        + np.abs(m.G(q))))
