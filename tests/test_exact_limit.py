"""The exact law at the customized Newton-Euler limit (issue 21, item 1): the Slotine-Li recursion of
`recursive.slotine_li_terms` (no linear velocities, 2x2 joint carries, the law's arithmetic folded) against
Pinocchio's D a + C v + G at v != qd, and its operations per step, so that a regression shows."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest
from conftest import LARGE_ROBOTS, PRISMATIC_ROBOT, PRISMATIC_VARIANTS, ROBOTS, ROOT
from pinocchio_ref import pinocchio_model

from generator import ir
from generator.control import make_gains
from generator.control.exact import ExactLaw, folded_terms
from generator.control.factory import integrated
from generator.control.gains import load_gains
from generator.control.symbolic import feedback, symbols
from generator.lowering import build
from generator.recursive import slotine_li_terms
from generator.robot import load_robot, parse_robot

ALL = ROBOTS + sorted(LARGE_ROBOTS)  # the recursion is cheap to build for the Panda too (its basis is what is slow)
# the carries' other paths: a negative coordinate axis, a prismatic joint (revolute-prismatic arm, and prismatic first), and an axis that is not a
# coordinate axis behind a placement that is not a signed permutation (Rodrigues' matrix, a full 3x3 R_p)
VARIANTS = {
    **PRISMATIC_VARIANTS,
    # a joint turning about -y behind a placement of 90 deg (a signed permutation): the 2x2 carry turned the other way
    "flipped": PRISMATIC_ROBOT.replace("mdh = { a = 0.0, alpha = 0.0, d = 0.3, theta = 0.0 }",
                                       'origin = { xyz = [0.1, 0.0, 0.3], rpy = [1.5707963267948966, 0.0, 0.0] }\naxis = [0.0, -1.0, 0.0]'),
}


def _robot(name):
    return parse_robot(VARIANTS[name].encode(), f"{name}.toml") if name in VARIANTS else load_robot(name)


@pytest.mark.parametrize("name", ALL + sorted(VARIANTS))
def test_the_recursion_is_pinocchios_christoffel_law(name):
    """D(q) a + C(q, qd) v + G(q) + B qd with v != qd, a != qdd: Pinocchio's crba (with the armature),
    computeCoriolisMatrix (the Christoffel C of Eq. 1) and computeGeneralizedGravity, on the unregrouped links.
    The torque differs from the law's only through C v, so this is the check that the customized recursion,
    which never forms a linear velocity, is the same C and not merely the same inverse dynamics."""
    robot = _robot(name)
    n = robot.n
    pm = pinocchio_model(robot)
    data = pm.createData()
    q, qd, a, v = (ca.SX.sym(k, n) for k in ("q", "qd", "a", "v"))
    f = ca.Function("f", [q, qd, a, v], [slotine_li_terms(robot, robot.viscous_friction, q, qd, a, v)])
    rng = np.random.default_rng(21)
    for _ in range(20):
        Q, QD, A, V = (rng.uniform(-2.0, 2.0, n) for _ in range(4))
        M = pin.crba(pm, data, Q)
        M = np.triu(M) + np.triu(M, 1).T  # crba fills the upper triangle
        terms = [M @ A, pin.computeCoriolisMatrix(pm, data, Q, QD) @ V, pin.computeGeneralizedGravity(pm, data, Q),
                 robot.viscous_friction @ QD]
        got = np.array(f(Q, QD, A, V)).ravel()
        # two orders of the same sums in double: measured 6.4e-16 of the largest term at worst; 1e-13 leaves room
        # for the rounding of a few hundred operations, and a wrong C v term (a factor of 1/2, a swapped qd and v)
        # is of the order of the term itself
        assert np.abs(got - sum(terms)).max() <= 1e-13 * max(np.abs(t).max() for t in terms)


@pytest.mark.parametrize("name", ALL)
def test_the_folded_law_arithmetic_is_the_feedback_of_Eq_16(name):
    """folded_terms gives a, v and -K s + P_qq q_e as `feedback` and `symbols` do, also with dense gains (the
    Panda's, where K P_12 - P_qq = c K makes the feedback one product) and on the integral law's shifted symbols."""
    n = load_robot(name).n
    cases = [make_gains(n, dt=0.002), make_gains(n, dt=0.002, integral=2.0)]
    if name == "panda":
        cases.append(load_gains(ROOT / "docs/examples/panda_gains.toml", n))
    rng = np.random.default_rng(5)
    for g in cases:
        x = symbols(n, g.P12)
        a, v, fb = folded_terms(g, x)
        x_inputs = [s for _, s in x.inputs]
        f = ca.Function("f", x_inputs, [a - x.a, v - x.v, fb - feedback(g, x), x.a, x.v, feedback(g, x)])
        for _ in range(5):
            vals = f(*(rng.normal(size=n) for _ in x_inputs))
            for diff, ref in zip(vals[:3], vals[3:]):
                # P_12's off-diagonal noise (1e-16 of its diagonal, exact.P12_NOISE) and c K for K P_12 - P_qq move
                # the values by rounding only: 1e-13 of their size
                assert np.abs(np.array(diff)).max() <= 1e-13 * max(1.0, np.abs(np.array(ref)).max())


def _fake_model(robot):
    class Model:  # what ExactLaw's Slotine-Li form reads of an ExactModel (the Panda's basis takes minutes cold)
        n, B = robot.n, robot.viscous_friction

    Model.robot = robot
    return Model


# The exact law's operations per step (the IR's count, what `generate --law exact` emits before the 2 n comparisons
# of a robot's limits.effort clamp), as reached by the customized recursion (issue 21's targets in the comments;
# the spatial-vector recursion before took 802, 755 and 1851). CasADi's CSE is deterministic, so these are exact;
# a change of the recursion that costs operations fails here.
COUNTS = {
    ("puma560", "paper"): 514,  # target <= 550
    ("ur5", "paper"): 461,  # target <= 550 (473 emitted with the 12 comparisons of the torque clamp)
    ("panda", "panda_gains.toml"): 914,  # target <= 1100 (928 emitted with the clamp)
    ("puma560", "paper, integral"): 580,  # with the integral action's shifted reference and its clamped state
}


@pytest.mark.parametrize("robot_name, gains_name", sorted(COUNTS))
def test_the_exact_law_count_per_step(robot_name, gains_name):
    robot = load_robot(robot_name)
    n = robot.n
    if gains_name == "panda_gains.toml":
        g = load_gains(ROOT / "docs/examples/panda_gains.toml", n)
    else:
        g = make_gains(n, dt=0.002, integral=2.0 if "integral" in gains_name else 0.0)
    law = integrated(ExactLaw(_fake_model(robot), g, "slotine-li"), g)
    prog = build(law).program
    assert prog.ops()["total"] <= COUNTS[(robot_name, gains_name)]
    # the count is the lowered program's: the IR evaluated gives the law's torques (the C is checked against the
    # IR by tests/test_generate.py and `zetagen verify`'s instrumented count)
    rng = np.random.default_rng(1)
    q, qd, qr, qdr, qddr = (rng.normal(size=n) for _ in range(5))
    state = law.initial_state()
    theta = state.copy()
    ref = law.step(state, q, qd, qr, qdr, qddr)
    vals = {"q": q, "qd": qd, "qr": qr, "qdr": qdr, "qddr": qddr}
    if theta.size:
        vals["theta"] = theta
    got = np.array(ir.evaluate(prog, vals)["tau"])
    assert np.abs(got - ref).max() <= 1e-12 * np.abs(ref).max()  # rounding of two orders of the same sums
