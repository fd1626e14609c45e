"""Build a Pinocchio model from a zetagen Robot: the independent rigid-body library of the tests."""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from generator.robot import Robot


def pinocchio_model(robot: Robot) -> pin.Model:
    model = pin.Model()
    parent = 0
    for joint, body in zip(robot.joints, robot.bodies()):
        if joint.kind == "revolute":
            jm = pin.JointModelRevoluteUnaligned(*joint.axis)
        else:
            jm = pin.JointModelPrismaticUnaligned(*joint.axis)
        placement = pin.SE3(joint.placement[:3, :3].copy(), joint.placement[:3, 3].copy())
        jid = model.addJoint(parent, jm, placement, joint.name)
        m, h, i_origin = body.mass, body.first_moment, body.inertia_origin
        c = h / m if m > 0 else np.zeros(3)
        i_com = i_origin - m * (np.dot(c, c) * np.eye(3) - np.outer(c, c))
        model.appendBodyToJoint(jid, pin.Inertia(m, c, i_com), pin.SE3.Identity())
        parent = jid
    model.armature = np.array(robot.armature)
    model.gravity.linear = np.array(robot.gravity)
    return model


def pinocchio_tau(model: pin.Model, robot: Robot, q, qd, qdd) -> np.ndarray:
    """tau = D qdd + C qd + G + B qd with Pinocchio's RNEA (which includes model.armature)."""
    return pin.rnea(model, model.createData(), q, qd, qdd) + robot.viscous_friction @ qd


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
    return float(np.max(np.abs(m.D(q)) @ np.abs(qdd) + np.abs(m.C(q, qd)) @ np.abs(qd) + np.abs(m.B) @ np.abs(qd)
                        + np.abs(m.G(q))))


def assert_matches_pinocchio(m, states, rel: float | None = None) -> None:
    """m.tau equals Pinocchio's at every (q, qd, qdd) in states, to `rel` (default: dynamics_rounding) of term_scale."""
    pm = pinocchio_model(m.robot)
    rel = dynamics_rounding(m) if rel is None else rel
    for q, qd, qdd in states:
        ref = pinocchio_tau(pm, m.robot, q, qd, qdd)
        assert np.abs(m.tau(q, qd, qdd) - ref).max() <= rel * term_scale(m, q, qd, qdd)
