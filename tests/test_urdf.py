"""URDF import (generator.urdf): against Pinocchio's own URDF parser, round trips, and clear errors.

Only the tests that compare with Pinocchio need it (the `pin` fixture skips them alone without it); the
round trips and the errors always run."""
import pathlib
import subprocess
import sys
import sysconfig

import casadi as ca
import numpy as np
import pytest
from conftest import ROOT, needs_verify, random_states

from generator.errors import InputError
from generator.recursive import inverse_dynamics
from generator.robot import load_robot, parse_robot
from generator.urdf import urdf_to_toml

DATA = pathlib.Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix/share/example-robot-data/robots"
ARMS = {"ur5": ("ur_description/urdf/ur5_robot.urdf", "tool0"), "panda": ("panda_description/urdf/panda.urdf", "panda_link8")}
needs_data = pytest.mark.skipif(not DATA.exists(), reason="example-robot-data is not installed")


@pytest.fixture
def pin():
    """Pinocchio, the independent URDF parser and rigid-body library (the test extra `pin`)."""
    return pytest.importorskip("pinocchio")


def _snapped(path: pathlib.Path, out: pathlib.Path) -> pathlib.Path:
    """A copy of the URDF with every rpy angle within geometry.SNAP of k pi/2 written as that double: the arm
    zetagen models (the UR5's 1.57079632679 is 4.9e-12 rad from pi/2, its 3.14159265359 2.1e-12 from pi), for
    Pinocchio to parse on its own."""
    import math
    import re

    from generator.geometry import SNAP

    def snap(x: str) -> str:
        k = round(float(x) / (math.pi / 2))
        return repr(k * math.pi / 2) if abs(float(x) - k * math.pi / 2) <= SNAP else x

    text = re.sub(r'rpy="([^"]*)"', lambda m: 'rpy="' + " ".join(snap(v) for v in m.group(1).split()) + '"', path.read_text())
    out.write_text(text)
    return out


def _pin_reduced(pin, path: pathlib.Path, names: list[str]):
    """Pinocchio's model of the URDF with every joint off our chain locked at zero (a gripper's fingers)."""
    full = pin.buildModelFromUrdf(str(path))
    lock = [full.getJointId(nm) for nm in full.names[1:] if nm not in names]
    return pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full


@needs_data
@pytest.mark.parametrize("arm", sorted(ARMS))
def test_imported_arm_agrees_with_pinocchio(arm, pin, tmp_path):
    """D, G and tau of the imported chain (zetagen's own recursion) equal Pinocchio's from the URDF, to rounding,
    with the URDF's right angles as zetagen snaps them (geometry.SNAP; unsnapped, the UR5 differs by 7e-11 N m, 5e-13
    of its torques: beyond rounding, the 4.9e-12 rad of its 1.57079632679)."""
    f, tip = ARMS[arm]
    robot = load_robot(str(DATA / f), tip=tip)
    n = robot.n
    assert n == (6 if arm == "ur5" else 7)
    ref = _pin_reduced(pin, _snapped(DATA / f, tmp_path / "arm.urdf"), [j.name for j in robot.joints])
    data = ref.createData()
    q, qd, qdd = (ca.SX.sym(k, n) for k in ("q", "qd", "qdd"))
    z = ca.SX.zeros(n)
    tau = ca.Function("tau", [q, qd, qdd], [inverse_dynamics(robot, q, qd, qdd)])
    D = ca.Function("D", [q], [ca.jacobian(inverse_dynamics(robot, q, z, qdd, gravity=False), qdd)])
    Q, QD, QDD = random_states(robot, 50, 3)
    # first order, every operation of either side rounds by u = 2^-53 of at most the magnitude its sums add up;
    # Pinocchio's RNEA and CRBA are taken to cost what our recursion and its Jacobian do (2x ours in all)
    u = 2.0**-53
    for k in range(50):
        t_pin = pin.rnea(ref, data, Q[k], QD[k], QDD[k])
        g_pin = pin.computeGeneralizedGravity(ref, data, Q[k])
        d_pin = pin.crba(ref, data, Q[k])
        d_pin = np.triu(d_pin) + np.triu(d_pin, 1).T
        c_pin = pin.computeCoriolisMatrix(ref, data, Q[k], QD[k])
        scale = np.max(np.abs(d_pin) @ np.abs(QDD[k]) + np.abs(c_pin) @ np.abs(QD[k]) + np.abs(g_pin))
        assert np.abs(np.array(tau(Q[k], QD[k], QDD[k])).ravel() - t_pin).max() <= 2 * tau.n_instructions() * u * scale
        zero = np.zeros(n)
        assert np.abs(np.array(tau(Q[k], zero, zero)).ravel() - g_pin).max() <= 2 * tau.n_instructions() * u * np.abs(g_pin).max()
        assert np.abs(np.array(D(Q[k])) - d_pin).max() <= 2 * D.n_instructions() * u * np.abs(d_pin).max()
    assert robot.velocity_limits.min() > 0


@needs_data
@pytest.mark.parametrize("arm", sorted(ARMS))
def test_written_toml_loads_back_to_the_same_robot(arm, tmp_path):
    f, tip = ARMS[arm]
    out = tmp_path / f"{arm}.toml"
    r = subprocess.run([sys.executable, "-m", "generator", "import-urdf", str(DATA / f), "--tip", tip, "--out", str(out)],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    a, b = load_robot(str(DATA / f), tip=tip), load_robot(out)
    for ja, jb, ba, bb in zip(a.joints, b.joints, a.bodies(), b.bodies()):
        assert np.allclose(ja.placement, jb.placement, rtol=0, atol=1e-12) and np.allclose(ja.axis, jb.axis)
        assert np.allclose(ba.pseudo, bb.pseudo, rtol=1e-12, atol=1e-15)
        assert ja.position_limits == jb.position_limits and ja.velocity_limit == jb.velocity_limit


_ARM = """<robot name="toy">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0.1 0 0" rpy="0 0 0.3"/><mass value="2"/>
    <inertia ixx="0.01" iyy="0.02" izz="0.03" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.05 0 0"/><mass value="1"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l3"><inertial><mass value="0.5"/><inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" velocity="2" effort="10"/></joint>
  <joint name="f12" type="fixed"><parent link="l1"/><child link="l2"/><origin xyz="0.3 0 0" rpy="0.2 0 0"/></joint>
  <joint name="j3" type="continuous"><parent link="l2"/><child link="l3"/><origin xyz="0.2 0 0"/><axis xyz="0 1 0"/>
    <limit velocity="3" effort="5"/><dynamics damping="0.1"/></joint>
  EXTRA
</robot>"""


def _toy(tmp_path, extra: str = "", text: str | None = None) -> pathlib.Path:
    p = tmp_path / "toy.urdf"
    p.write_text(text if text is not None else _ARM.replace("EXTRA", extra))
    return p


def test_fixed_joints_are_merged_exactly(tmp_path, pin):
    """The fixed link's inertia moves onto the moving link before it: the toy arm equals Pinocchio's parse."""
    p = _toy(tmp_path)
    robot = load_robot(str(p))
    assert [j.name for j in robot.joints] == ["j1", "j3"] and robot.joints[1].position_limits == (-2 * np.pi, 2 * np.pi)
    assert np.allclose(robot.viscous_friction, np.diag([0.0, 0.1]))
    ref = pin.buildModelFromUrdf(str(p))
    data = ref.createData()
    q, qd, qdd = (ca.SX.sym(k, 2) for k in ("q", "qd", "qdd"))
    tau = ca.Function("tau", [q, qd, qdd], [inverse_dynamics(robot, q, qd, qdd)])
    rng = np.random.default_rng(0)
    for _ in range(20):
        x = [rng.uniform(-2, 2, 2) for _ in range(3)]
        q_pin = np.array([x[0][0], np.cos(x[0][1]), np.sin(x[0][1])])  # a continuous joint is (cos, sin) in Pinocchio
        t_pin = pin.rnea(ref, data, q_pin, x[1], x[2])
        assert np.abs(np.array(tau(*x)).ravel() - t_pin).max() <= 1e-12 * np.abs(t_pin).max()


@pytest.mark.parametrize("extra, text, field", [
    ('<link name="b"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>'
     '<joint name="jb" type="revolute"><parent link="l1"/><child link="b"/><axis xyz="0 0 1"/>'
     '<limit lower="-1" upper="1" velocity="1" effort="1"/></joint>', None, "joint[jb]"),
    ("", _ARM.replace('<mass value="0.5"/>', '<mass value="0"/>').replace("EXTRA", ""), "link[l3]"),
    ("", _ARM.replace('type="continuous"', 'type="floating"').replace("EXTRA", ""), "joint[j3]@type"),
    ("", _ARM.replace('<dynamics damping="0.1"/>', '<mimic joint="j1"/>').replace("EXTRA", ""), "joint[j3]/mimic"),
    ("", _ARM.replace("</robot>", ""), "(XML)"),
    ("", _ARM.replace('velocity="2" effort="10"', 'effort="10"').replace("EXTRA", ""), "joint[j1]/limit@velocity"),
])
def test_what_is_not_a_serial_arm_is_a_clear_error(tmp_path, extra, text, field):
    p = _toy(tmp_path, extra, text)
    with pytest.raises(InputError) as e:
        load_robot(str(p), tip="l3")
    assert field in str(e.value) and "\n" not in str(e.value)
    r = subprocess.run([sys.executable, "-m", "generator", "import-urdf", str(p), "--tip", "l3", "--out", str(tmp_path / "o.toml")],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2 and field in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "o.toml").exists()


def test_base_must_be_an_ancestor_of_the_tip(tmp_path):
    p = _toy(tmp_path)
    with pytest.raises(InputError, match="--base"):
        urdf_to_toml(p, base="l3", tip="l1")
    assert parse_robot(urdf_to_toml(p).encode(), "x").n == 2  # the only leaf is the default tip


@needs_verify
def test_ur5_pipeline_generates_and_verifies(tmp_path):
    """The shipped UR5 (imported from its URDF): the robust law at the demo's rule for zeta (half the largest term
    count) with the inertia-scaled gains of docs/examples, generated at 2 ms and verified host-in-the-loop."""
    import generator
    from generator.app.verify import verify

    from generator.cli import main

    m = generator.exact_model("ur5")
    z = max(1, int(np.count_nonzero(m.K, axis=1).max()) // 2)
    # in-process, so that verify's rebuild from report.json meets the tube bounds generate proved
    # (generator.search memoises them by the content they depend on: a rebuild that lost an input
    # would ask for other bounds and differ)
    assert main(["generate", "ur5", "--law", "robust", "--zeta", str(z), "--dc1", "alternative", "--gains",
                 str(ROOT / "docs" / "examples" / "ur5_gains.toml"), "--dt", "0.002", "--out", str(tmp_path)]) == 0
    checks = {c.name: c for c in verify(tmp_path)}
    assert all(c.passed is True for c in checks.values()), {k: c.detail for k, c in checks.items()}
