"""Exact constants of the joint transforms (issue 21 item 0): no emitted constant is a rounding residue of 0 or +-1.

A joint's constant transform is built in exact arithmetic with its multiples of 90 degrees exact
(generator.geometry), so cos 90 deg is 0, not 6.123e-17, and CasADi drops the multiplications by
0 and 1 instead of emitting them. Before this (main at 9dc3aa9), the PUMA 560's exact law carried
29 multiplications by 6.123233995736766e-17 and nine more residues of the regrouping's subtractions
(2.8e-17, 9.7e-17, 8.0e-18, ...); run there, this file failed on the exact laws of puma560, ur5 and
panda and on the transforms of every arm with a right angle (all but planar2); the robust laws and
the exact laws of bartoszewicz3, planar2 and puma560_3 held no residue already.

A residue is a constant within RESIDUE of 0 or +-1 that is not exactly it: 1e-12 is 10^4 times the
largest rounding residue seen (2.3e-15, a residue of a product of residues) and far below any
physical constant of a shipped arm (the smallest nonzero inertia entry is 1.3e-5 kg m^2, the
smallest length 0.0203 m), so what it catches is rounding and nothing else.
"""
from __future__ import annotations

import math
import re
from fractions import Fraction

import numpy as np
import pytest
from conftest import ROBOTS, ROOT

import generator
from generator import geometry
from generator.control import make_gains
from generator.control.exact import ExactLaw
from generator.control.factory import make_law
from generator.emit import render
from generator.lowering import build, cheapest_exact
from generator.recursive import base_bodies, origin_inertia
from generator.robot import load_robot, parse_robot

RESIDUE = 1e-12


def residues(values) -> list[float]:
    """The values within RESIDUE of 0, 1 or -1 that are not exactly that."""
    return [float(v) for v in values if v not in (0.0, 1.0, -1.0) and min(abs(v), abs(abs(v) - 1.0)) <= RESIDUE]


def program_constants(prog) -> list[float]:
    """Every constant the IR holds: the operands of the body and the writes, and the table stages' values."""
    out = [a.ref for ins in prog.body for a in ins.args if a.kind == "const"]
    out += [v.ref for _, _, v in prog.writes if v.kind == "const"]
    for stage in prog.stages:
        out += list(getattr(stage, "value", ()))
    return out


def c_constants(text: str, macro: str) -> list[float]:
    """The literals the printed C passes through its P_LIT macro (every constant of a double/float step)."""
    return [float(x) for x in re.findall(rf"{macro}_LIT\(([-+0-9.eE]+)\)", text)]


def test_angles_within_the_tolerance_of_a_right_angle_are_exact():
    """geometry.SNAP decides: 90 deg printed to 10 digits or more, or as a double, gives exact 0/+-1; 1.5708 (3.7e-6
    rad away) is a different angle and keeps its cosine, -3.67e-6 (what the file says)."""
    for a in (math.pi / 2, 1.570796327, 1.57079632679, -math.pi / 2, math.pi, 3 * math.pi / 2, math.radians(90.0),
              math.pi / 2 + 0.9e-9):
        r = geometry.rot_x(a)
        assert set(np.unique(r)) <= {0.0, 1.0, -1.0}, (a, r)
    assert geometry.rot_x(1.5708)[1, 1] == pytest.approx(math.cos(1.5708), rel=1e-15)
    assert geometry.rot_x(math.pi / 2 + 1.1e-9)[1, 1] == math.cos(math.pi / 2 + 1.1e-9)
    # a generic angle is the double's cosine and sine, as numpy's (the transform itself is rounded once)
    assert np.array_equal(geometry.rot_z(0.3)[:2, :2], [[math.cos(0.3), -math.sin(0.3)], [math.sin(0.3), math.cos(0.3)]])


def test_compositions_are_exact():
    """Translations composed through fixed joints cancel exactly when their decimals do: 0.3 - 0.1 - 0.2 m in
    floating point is -2.8e-17 (numpy; the doubles' exact values leave it too), here 0 (the decimals, exactly)."""
    a, b, c = geometry.transform(None, [0.3, 0, 0]), geometry.transform(None, [-0.1, 0, 0]), geometry.transform(None, [-0.2, 0, 0])
    assert (a @ b @ c)[0, 3] != 0.0 and float(sum(map(Fraction, (0.3, -0.1, -0.2)))) != 0.0
    assert geometry.compose(a, b, c)[0, 3] == 0.0
    # a sum that is not exact in decimals is the correctly rounded one
    assert geometry.compose(a, geometry.transform(None, [0.1 / 3, 0, 0]))[0, 3] == float(Fraction("0.3") + Fraction(repr(0.1 / 3)))
    turn = geometry.transform(geometry.rot_z(math.pi), [0.25, 0, 0])  # a half turn, then back along x
    assert np.array_equal(geometry.compose(turn, geometry.transform(None, [0.25, 0, 0])), geometry.transform(geometry.rot_z(math.pi)))
    t = geometry.compose(geometry.dh_standard(0.4318, math.pi / 2, 0.15, 0.0), geometry.placement([0.1, 0.2, 0.3], 0.0, math.pi / 2, 0.0))
    assert np.array_equal(geometry.compose(t, geometry.inverse(t)), np.eye(4))


@pytest.mark.parametrize("name", generator.shipped_robots())
def test_no_transform_entry_is_a_residue(name):
    """The proof that angle snapping leaves no residue to snap: every shipped arm's placements, link frames, axes
    and regrouped inertias (what the recursions' constants are made of) hold exact 0/+-1 or values far from them."""
    robot = load_robot(name)
    values = [robot.gravity.ravel()]
    for joint, frame in zip(robot.joints, robot.link_frames):
        values += [joint.placement.ravel(), joint.axis.ravel(), frame.ravel()]
    for body in base_bodies(robot):
        values += [body.pseudo.ravel(), origin_inertia(body).ravel()]
    assert residues(np.concatenate(values)) == []


def test_a_near_right_angle_urdf_import_is_exact(tmp_path):
    """A URDF whose rpy are 1.5707963 (7 digits, not snapped) and 1.570796327 (snapped), through a fixed joint:
    the snapped placement is exact, the other keeps its 2.7e-8 rad (what the file says)."""
    from generator.urdf import urdf_to_toml

    inertial = '<inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'
    (tmp_path / "a.urdf").write_text(f"""<robot name="a">
<link name="base"/><link name="mid"/><link name="l1">{inertial}</link><link name="l2">{inertial}</link>
<joint name="f" type="fixed"><parent link="base"/><child link="mid"/><origin xyz="0.3 0 0" rpy="1.570796327 0 0"/></joint>
<joint name="j1" type="revolute"><parent link="mid"/><child link="l1"/><origin xyz="-0.1 0 0" rpy="0 1.570796327 0"/>
<axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
<joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0.2 0" rpy="1.5707963 0 0"/>
<axis xyz="0 1e-13 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
</robot>""")
    robot = parse_robot(urdf_to_toml(tmp_path / "a.urdf").encode(), "a.urdf")
    p1, p2 = robot.joints[0].placement, robot.joints[1].placement
    assert set(np.unique(p1[:3, :3])) <= {0.0, 1.0, -1.0}
    assert p1[0, 3] == 0.2  # 0.3 - 0.1 in decimals, exactly
    assert p2[1, 1] == pytest.approx(math.cos(1.5707963), rel=1e-9) and p2[1, 1] != 0.0
    assert np.array_equal(robot.joints[1].axis, [0.0, 0.0, 1.0])  # a 1e-13 rad tilt is the z axis


@pytest.fixture(scope="module", params=ROBOTS)
def exact_and_robust(request):
    m = generator.exact_model(request.param)
    g = make_gains(m.n, dt=0.002)
    traj = generator.load_trajectory(generator.default_trajectory(request.param), m.robot)
    return m, cheapest_exact(m, g)[0], make_law("robust", m, g, traj, zeta=2)


@pytest.mark.parametrize("which", ["exact", "robust"])
def test_no_emitted_constant_is_a_residue(exact_and_robust, which):
    """The exact law (its cheapest form, what `generate --law exact` emits) and a robust law on the basis form, for
    every shipped arm but the Panda (below): neither the IR nor the printed C holds a residue of 0 or +-1."""
    m, exact, robust = exact_and_robust
    law = exact if which == "exact" else robust
    gen = render(law, which, "double", None, None)
    assert residues(program_constants(gen.built.program)) == []
    macro = gen.prefix.upper()
    text = gen.files[f"{gen.prefix}.c"]
    literals = c_constants(text, macro)
    assert literals and residues(literals) == []


def test_the_panda_exact_law_has_no_residue():
    """The Panda's exact law in its Slotine-Li recursion (the form `generate panda --law exact` emits: the
    Christoffel forms need the 13257-function basis, minutes to build cold; tests/test_panda.py has its robust
    law): the IR holds no residue of 0 or +-1. Its rpy of +-pi/2 gave 6.1e-17 constants before."""
    robot = load_robot("panda")

    class Model:  # what ExactLaw's Slotine-Li form reads of an ExactModel
        n, B = robot.n, robot.viscous_friction

    Model.robot = robot
    law = ExactLaw(Model, make_gains(robot.n, dt=0.002), "slotine-li")
    prog = build(law).program
    constants = program_constants(prog)
    assert constants and residues(constants) == []


def _float_rpy(r, p, y):
    """URDF rpy in plain floating point (numpy's cos and sin, three rounded products): the transforms before."""
    def rx(a):
        return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])

    def ry(a):
        return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])

    def rz(a):
        return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])

    return rz(y) @ ry(p) @ rx(r)


@pytest.mark.parametrize("name,tol", [("ur5", 1e-10), ("panda", 1e-14)])
def test_the_snapped_model_is_the_same_physics(name, tol):
    """The torques of the recursion with the exact placements against those with the placements in plain
    floating point, as the file's rpy give them (the model before): the UR5's rpy of 1.57079632679 is snapped by
    4.9e-12 rad, which moves its torques by 8.7e-12 of each joint's peak (measured); 1e-10 is 20 times the snap.
    The Panda's rpy are pi/2 as doubles: only the 6.1e-17 residues go, which moves nothing beyond rounding
    (measured 7.3e-16; 1e-14 is the rounding of a seven-link recursion with margin)."""
    import dataclasses
    import tomllib

    import casadi as ca

    from generator.recursive import inverse_dynamics

    robot = load_robot(name)
    doc = tomllib.loads((ROOT / "generator" / "robots" / f"{name}.toml").read_text())
    joints = []
    for j, jd in zip(robot.joints, doc["joints"]):
        t = np.eye(4)
        t[:3, :3], t[:3, 3] = _float_rpy(*jd["origin"]["rpy"]), jd["origin"]["xyz"]
        joints.append(dataclasses.replace(j, placement=t))
    before = dataclasses.replace(robot, joints=tuple(joints))
    assert not np.array_equal(before.joints[1].placement, robot.joints[1].placement)
    q, qd, qdd = (ca.SX.sym(k, robot.n) for k in ("q", "qd", "qdd"))
    rng = np.random.default_rng(21)
    Q, QD, QDD = (rng.uniform(-2, 2, (100, robot.n)) for _ in range(3))
    tau = [np.array(ca.Function("f", [q, qd, qdd], [inverse_dynamics(r, q, qd, qdd)]).map(100)(Q.T, QD.T, QDD.T)).T
           for r in (robot, before)]
    assert np.all(np.abs(tau[0] - tau[1]).max(axis=0) / np.abs(tau[1]).max(axis=0) <= tol)
