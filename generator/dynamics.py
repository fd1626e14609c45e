"""The exact rigid-body model of a serial arm, built symbolically with CasADi SX.

Eq. 11 of the paper:  D(q) qdd + C(q, qd) qd + G(q) = tau - B qd,
with the Christoffel coefficients h_ijk of Eq. 1 so that C_ij = sum_k h_ijk qd_k
and Ddot - 2C is skew-symmetric.

Everything is written as a function of the parameter vector theta so that the
regressor Y (tau = Y theta) is exact.  theta holds, in this order,
  - for each link i, its 10 inertial parameters in the link's own frame F_i
    [m, mx, my, mz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz] (first moments m c, inertia
    about the frame origin; the payload is lumped into the last link),
  - the armature (reflected rotor inertia) of each joint,
  - the viscous friction b_ii of each joint, then each nonzero b_ij (i < j).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from . import geometry
from .robot import Robot

LINK_PARAMS = ("m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")


def link_slice(i: int) -> slice:
    """Where theta holds link i's (0-based) ten inertial parameters (LINK_PARAMS order)."""
    k = len(LINK_PARAMS)
    return slice(k * i, k * (i + 1))


def last_link(n: int) -> slice:
    """Where theta holds the last link's ten inertial parameters (payload lumped in) of an n-joint arm: what a
    payload scales (the armatures and frictions after them do not)."""
    return link_slice(n - 1)


def armature_slice(n: int) -> slice:
    """Where theta holds the n joints' armatures (after the links' parameters, before the frictions)."""
    k = len(LINK_PARAMS)
    return slice(k * n, (k + 1) * n)


@dataclass(frozen=True)
class Symbolic:
    """SX expressions of the exact model, in symbols q, qd, qdd (n,) and theta (n_theta,)."""

    q: ca.SX
    qd: ca.SX
    qdd: ca.SX
    theta: ca.SX
    D: ca.SX  # (n, n)
    h: ca.SX  # (n, n*n): h[i, j*n + k] = h_ijk
    G: ca.SX  # (n, 1)
    B: ca.SX  # (n, n)
    kinetic: ca.SX  # scalar, 1/2 qd^T D qd
    potential: ca.SX  # scalar, the G of Eq. 11 is its gradient
    tau: ca.SX  # (n, 1)
    # (3, 1) -g_a (R h + m o)_a summed over the links, per base axis a: the potential is their sum. Their size, not
    # the potential's, is what its rounding is relative to: an arm moving in a plane normal to g (a horizontal planar
    # arm, in any base frame) has a constant potential that rounding leaves as tiny functions of q.
    potential_parts: ca.SX


def parameter_layout(robot: Robot) -> tuple[list[str], np.ndarray, list[tuple[int, int]]]:
    """Names and nominal values of theta, and the (i, j) friction entries it holds (0-based)."""
    n = robot.n
    names: list[str] = []
    values: list[float] = []
    for i, (body, frame) in enumerate(zip(robot.bodies(), robot.link_frames), start=1):
        # theta is expressed in the frame the file used for the link (F_i), B_i = frame . F_i
        in_file_frame = body.transformed(geometry.inverse(frame))
        names += [f"{p}{i}" for p in LINK_PARAMS]
        values += list(in_file_frame.parameters())
    names += [f"Ia{i}" for i in range(1, n + 1)]
    values += list(robot.armature)
    b = robot.viscous_friction
    pairs = [(i, i) for i in range(n)] + [(i, j) for i in range(n) for j in range(i + 1, n) if b[i, j] != 0.0]
    names += [f"b{i + 1}{j + 1}" for i, j in pairs]
    values += [b[i, j] for i, j in pairs]
    return names, np.array(values), pairs


def _pseudo_inertia(p: ca.SX, frame: np.ndarray) -> ca.SX:
    """4x4 pseudo-inertia in the body frame from the 10 parameters in the link frame."""
    m, mx, my, mz, ixx, ixy, iyy, ixz, iyz, izz = (p[k] for k in range(10))
    inertia = ca.blockcat([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    sigma = 0.5 * ca.trace(inertia) * ca.SX.eye(3) - inertia
    h = ca.vertcat(mx, my, mz)
    j = ca.blockcat([[sigma, h], [h.T, m]])
    e = ca.DM(frame)
    return e @ j @ e.T


def _motion(kind: str, axis: np.ndarray, q: ca.SX) -> ca.SX:
    """4x4 transform of a joint's motion by q about/along a unit axis (Rodrigues)."""
    t = ca.SX.eye(4)
    a = ca.DM(axis)
    if kind == "revolute":
        k = ca.skew(a)
        t[:3, :3] = ca.DM.eye(3) + ca.sin(q) * k + (1 - ca.cos(q)) * (k @ k)
    else:
        t[:3, 3] = a * q
    return t


def build_symbolic(robot: Robot) -> Symbolic:
    """The exact model as SX expressions (Lagrange-Euler with pseudo-inertias)."""
    n = robot.n
    names, _, pairs = parameter_layout(robot)
    q, qd, qdd = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("qdd", n)
    theta = ca.SX.sym("theta", len(names))
    g = ca.DM(robot.gravity)

    t = ca.SX.eye(4)
    kinetic = ca.SX(0)
    potential = ca.SX(0)
    parts = ca.SX.zeros(3, 1)
    for i, (joint, frame) in enumerate(zip(robot.joints, robot.link_frames)):
        t = t @ ca.DM(joint.placement) @ _motion(joint.kind, joint.axis, q[i])
        j = _pseudo_inertia(theta[link_slice(i)], frame)
        # The velocity of a body point r is Tdot r, so KE = 1/2 tr(Tdot J Tdot^T) (Lagrange-Euler).
        tdot = ca.reshape(ca.jtimes(ca.vec(t), q, qd), 4, 4)
        kinetic += 0.5 * ca.trace(tdot @ j @ tdot.T)
        # PE = -g^T (R h + m o): the last column of T J gives [R h + m o; m].
        potential -= ca.dot(g, (t @ j[:, 3])[:3])
        parts -= g * (t @ j[:, 3])[:3]
    armature = theta[armature_slice(n)]
    kinetic += 0.5 * ca.dot(armature, qd * qd)

    D = ca.hessian(kinetic, qd)[0]
    dD = ca.jacobian(ca.vec(D), q)  # row (j*n + i) of vec is D[i, j]; column k is d/dq_k
    h = ca.SX(n, n * n)
    for i in range(n):
        for j in range(n):
            for k in range(n):
                # Eq. 1: Christoffel symbols of the first kind
                h[i, j * n + k] = 0.5 * (dD[j * n + i, k] + dD[k * n + i, j] - dD[k * n + j, i])
    G = ca.gradient(potential, q)
    B = ca.SX(n, n)
    for idx, (a, b) in enumerate(pairs):
        B[a, b] = theta[armature_slice(n).stop + idx]
        B[b, a] = theta[armature_slice(n).stop + idx]
    C = ca.SX(n, n)
    for i in range(n):
        for j in range(n):
            C[i, j] = ca.dot(h[i, j * n : (j + 1) * n].T, qd)
    tau = D @ qdd + C @ qd + B @ qd + G
    return Symbolic(q, qd, qdd, theta, D, h, G, B, kinetic, potential, tau, parts)

