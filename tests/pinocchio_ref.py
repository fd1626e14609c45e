"""Build a Pinocchio model from a zetagen Robot: the independent rigid-body library of the tests."""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from conftest import dynamics_rounding, term_scale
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


def assert_matches_pinocchio(m, states, rel: float | None = None) -> None:
    """m.tau equals Pinocchio's at every (q, qd, qdd) in states, to `rel` (default: dynamics_rounding) of term_scale."""
    pm = pinocchio_model(m.robot)
    rel = dynamics_rounding(m) if rel is None else rel
    for q, qd, qdd in states:
        ref = pinocchio_tau(pm, m.robot, q, qd, qdd)
        assert np.abs(m.tau(q, qd, qdd) - ref).max() <= rel * term_scale(m, q, qd, qdd)
