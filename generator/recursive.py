"""Recursive Newton-Euler dynamics in CasADi SX: the same arm as `dynamics`, computed link by link.

The Lagrange-Euler expressions of `dynamics` are what the basis decomposition
needs, but they are large (tens of thousands of operations for six joints).
The recursion below computes the same torques with a few hundred, so it is
what the plant simulation integrates (and a candidate for code generation).

Frames as in `robot`: B_i = B_{i-1} . placement_i . Motion(axis_i, q_i); the
axis is the same vector in the joint frame and in B_i. Each body's inertia is
its pseudo-inertia in B_i (`Robot.bodies`): mass m, first moment h = m c and
inertia about the origin I_o = tr(S) 1 - S with S = int r r^T dm.
"""
from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np

from . import geometry
from .robot import Body, Robot

# pseudo-inertia entries below this fraction of the largest are rounding noise of the
# robot file's conversions (cos(pi/2) = 6e-17, COM shifts): zero, so no operation is spent on them
_NOISE = 1e-14


def base_bodies(robot: Robot) -> list[Body]:
    """Each link's inertia with what cannot change the torques moved out: the regrouped (base) parameters.

    Matter on joint i's axis moves identically with link i and link i-1, so link i's
    mass, its first moment along the axis and a second moment lam a a^T along it are
    moved to link i-1 (Khalil and Kleinfinger's regrouping; last link first, so the
    moves accumulate). lam zeroes one diagonal inertia entry when the axis is a
    coordinate axis. Behind a prismatic joint the rotational part (m = 0, h = 0) moves
    instead. The first link keeps only what reaches tau_1: for a revolute joint the
    inertia about its axis and the first moment across it (none if gravity is along
    the axis), for a prismatic one its mass. The torques D a + C v + G are unchanged
    for every (q, qd, a, v), and so is the recursion's C~ of `slotine_li_terms`; only
    the number of nonzero constants drops.

    The moves are exact rational arithmetic on the bodies' and placements' doubles
    (`geometry.exact`), rounded once at the end: an inertia entry the regrouping zeroes
    is then exactly 0 (I_yy = S_xx + S_zz with S_zz = -S_xx exactly, as `origin_inertia`
    computes it), not the 2e-16 that floating-point subtraction leaves and the C would multiply by.
    """
    J = [geometry.exact(b.pseudo) for b in robot.bodies()]
    for i in reversed(range(robot.n)):
        joint = robot.joints[i]
        ax = geometry.exact(joint.axis)
        moved = J[i] * 0
        if joint.kind == "revolute":
            S = J[i][:3, :3]
            inertia = S.trace() * _eye3() - S
            k = np.flatnonzero(np.abs(np.asarray(joint.axis, float)) == 1.0)
            lam = 0
            if len(k) == 1:
                # lam a a^T lowers the two inertias across a coordinate axis k by lam: zero the one
                # that leaves more zeros; on a tie, none if one is zero already (the parent stays
                # as it is), else Khalil's (YY for z)
                across = [inertia[j, j] for j in (int(k[0] + 2) % 3, int(k[0] + 1) % 3)]
                lam = max(across, key=lambda x: (across.count(x), x == 0))
            moved[:3, :3] = lam * ax * ax.T
            along = (ax.T * J[i][:3, 3])[0, 0] * ax
            moved[:3, 3], moved[3, :3] = along, along.T
            moved[3, 3] = J[i][3, 3]
        else:
            moved[:3, :3] = J[i][:3, :3]
        J[i] = J[i] - moved
        if i > 0:
            T = geometry.exact(joint.placement)
            J[i - 1] = J[i - 1] + T * moved * T.T
    J[0] = _first_link(robot, J[0])
    out = [geometry.rounded(x) for x in J]
    scale = max(float(np.abs(x).max()) for x in out)
    return [Body(np.where(np.abs(x) <= _NOISE * scale, 0.0, x)) for x in out]


def origin_inertia(body: Body) -> np.ndarray:
    """(3, 3) the body's inertia about its frame origin (kg m^2), I_o = tr(S) 1 - S, with each diagonal entry the
    sum of the other two of S (I_xx = S_yy + S_zz) rounded once: through tr(S) - S_xx it is rounded twice, and an
    inertia the regrouping zeroes exactly (S_zz = -S_xx, `base_bodies`) comes out as 3e-17, a constant the
    recursion would multiply by. (`Body.inertia_origin` keeps tr(S) - S: the MJCF export's triangle checks
    are tuned to its rounding.)"""
    s = body.pseudo[:3, :3]
    d = np.array([s[1, 1] + s[2, 2], s[0, 0] + s[2, 2], s[0, 0] + s[1, 1]])
    return np.diag(d) - (s - np.diag(np.diag(s)))


def _eye3():
    return geometry.exact(np.eye(3))


def _first_link(robot: Robot, J):
    """The first link's pseudo-inertia (exact, `geometry.exact`) reduced to what its joint torque sees (the base
    does not move)."""
    joint = robot.joints[0]
    ax = geometry.exact(joint.axis)
    out = J * 0
    if joint.kind == "prismatic":
        out[3, 3] = J[3, 3]
        return out
    # tau_1 = a^T I_o a qdd_1 + a . (h x R^T (-g)): the inertia about the axis, and h across it
    c = (ax.T * (J[:3, :3].trace() * _eye3() - J[:3, :3]) * ax)[0, 0]
    out[:3, :3] = c / 2 * _eye3() - c * ax * ax.T  # I_o = c a a^T
    g_axis = np.cross(np.asarray(robot.gravity, float), joint.placement[:3, :3] @ np.asarray(joint.axis, float))
    if np.abs(g_axis).max() > 0.0:
        h = J[:3, 3]
        across = h - (ax.T * h)[0, 0] * ax
        out[:3, 3], out[3, :3] = across, across.T
    return out


def _rotation(axis: np.ndarray, q: ca.SX) -> ca.SX:
    k = ca.DM(np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]]))
    return ca.DM.eye(3) + ca.sin(q) * k + (1 - ca.cos(q)) * (k @ k)


def _joint(joint, qi: ca.SX) -> tuple[ca.SX, ca.SX, ca.DM]:
    """R (3, 3), p (3,): the child frame in the parent's (orientation, origin), and the axis, at q_i."""
    a = ca.DM(joint.axis)
    pl = joint.placement
    Rp, p = ca.DM(pl[:3, :3]), ca.DM(pl[:3, 3])
    if joint.kind == "revolute":
        return Rp @ _rotation(joint.axis, qi), p, a
    return Rp, p + Rp @ a * qi, a


class _Frame:
    """A joint's transform as `_Carry` presents it to the backward pass: R (3, 3) and origin p in the parent."""

    def __init__(self, R: ca.SX, p: ca.SX) -> None:
        self.R, self.p = R, p

    def to_parent(self, x: ca.SX) -> ca.SX:
        return self.R @ x


def _backward(robot: Robot, carries: list, forces: list, qdd: ca.SX,
              stage: Callable[[str, ca.SX], ca.SX] | None = None) -> ca.SX:
    """Joint torques (n, 1) from each body's force F and moment N about its origin (body frame):
    the children's, carried to the parent (`carries[i].to_parent`, origin `carries[i].p`), are added,
    then projected on the joint axis; plus armature * qdd. stage: as `slotine_li_terms`'s."""
    stage = stage or (lambda name, e: e)
    n = robot.n
    tau = [None] * n
    f_next = n_next = None
    for i in reversed(range(n)):
        f, nm = forces[i]
        if f_next is not None:
            X = carries[i + 1]
            Rf = X.to_parent(f_next)
            f = f + Rf
            nm = nm + X.to_parent(n_next) + ca.cross(X.p, Rf)
        f, nm = stage("backward pass", f), stage("backward pass", nm)
        joint = robot.joints[i]
        tau[i] = ca.dot(ca.DM(joint.axis), nm if joint.kind == "revolute" else f) + robot.armature[i] * qdd[i]
        f_next, n_next = f, nm
    return ca.vertcat(*tau)


def inverse_dynamics(robot: Robot, q: ca.SX, qd: ca.SX, qdd: ca.SX, payload_scale=1.0, gravity: bool = True,
                     bodies: list[Body] | None = None) -> ca.SX:
    """tau (n, 1) = D(q) qdd + C(q, qd) qd + G(q) (+ armature, without friction), by the recursion.

    payload_scale multiplies the inertia of the last link (with its payload): a
    number or an SX symbol. bodies replaces the links' inertias (`base_bodies`).
    """
    n = robot.n
    bodies = robot.bodies() if bodies is None else bodies
    g = ca.DM(robot.gravity) if gravity else ca.DM.zeros(3)
    omega, domega = ca.DM.zeros(3), ca.DM.zeros(3)
    acc = -g  # the base accelerates against gravity: the usual way to include it
    frames = []
    forces = []
    for i, joint in enumerate(robot.joints):
        R, p, a = _joint(joint, q[i])
        # quantities of the parent, carried to the child origin and frame
        acc_i = R.T @ (acc + ca.cross(domega, p) + ca.cross(omega, ca.cross(omega, p)))
        w_in = R.T @ omega
        dw_in = R.T @ domega
        if joint.kind == "revolute":
            omega_i = w_in + a * qd[i]
            domega_i = dw_in + a * qdd[i] + ca.cross(w_in, a * qd[i])
        else:
            omega_i, domega_i = w_in, dw_in
            acc_i = acc_i + 2 * ca.cross(omega_i, a * qd[i]) + a * qdd[i]
        body = bodies[i]
        scale = payload_scale if i == n - 1 else 1.0
        m = scale * body.mass
        h = scale * ca.DM(body.first_moment)
        Io = scale * ca.DM(origin_inertia(body))
        F = m * acc_i + ca.cross(domega_i, h) + ca.cross(omega_i, ca.cross(omega_i, h))
        N = Io @ domega_i + ca.cross(omega_i, Io @ omega_i) + ca.cross(h, acc_i)
        frames.append(_Frame(R, p))
        forces.append((F, N))
        omega, domega, acc = omega_i, domega_i, acc_i
    return _backward(robot, frames, forces, qdd)


def forward_dynamics(robot: Robot, B: np.ndarray) -> ca.Function:
    """F(x (2n), tau (n), payload_scale) -> xdot (2n): D qdd = tau - C qd - G - B qd.

    D from n recursions with unit accelerations and no gravity or velocity (its
    columns), the bias from one with qdd = 0, and qdd from a Cholesky
    factorisation written out in SX (D is symmetric positive definite).
    """
    n = robot.n
    x, tau, s = ca.SX.sym("x", 2 * n), ca.SX.sym("tau", n), ca.SX.sym("payload_scale")
    q, qd = x[:n], x[n:]
    zero = ca.SX.zeros(n)
    bias = inverse_dynamics(robot, q, qd, zero, s) + ca.DM(B) @ qd
    cols = [inverse_dynamics(robot, q, zero, ca.DM(np.eye(n)[:, j]), s, gravity=False) for j in range(n)]
    D = ca.horzcat(*cols)
    D = 0.5 * (D + D.T)
    qdd = _cholesky_solve(D, tau - bias)
    return ca.Function("forward_dynamics", [x, tau, s], [ca.vertcat(qd, qdd)], ["x", "tau", "payload_scale"], ["xdot"])


def _cholesky_solve(A: ca.SX, b: ca.SX) -> ca.SX:
    n = A.shape[0]
    L = [[None] * n for _ in range(n)]
    for j in range(n):
        d = A[j, j] - sum((L[j][k] * L[j][k] for k in range(j)), ca.SX(0))
        L[j][j] = ca.sqrt(d)
        for i in range(j + 1, n):
            L[i][j] = (A[i, j] - sum((L[i][k] * L[j][k] for k in range(j)), ca.SX(0))) / L[j][j]
    y = [None] * n
    for i in range(n):
        y[i] = (b[i] - sum((L[i][k] * y[k] for k in range(i)), ca.SX(0))) / L[i][i]
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = (y[i] - sum((L[k][i] * x[k] for k in range(i + 1, n)), ca.SX(0))) / L[i][i]
    return ca.vertcat(*x)


def christoffel_terms(robot: Robot, B: np.ndarray, q: ca.SX, qd: ca.SX, a: ca.SX, v: ca.SX) -> ca.SX:
    """D(q) a + C(q, qd) v + B qd + G(q), with C from the Christoffel symbols of Eq. 1, by recursions and AD.

    D x is one recursion with qd = 0 and no gravity. With Gamma_ijk the Christoffel
    symbols, (C v)_i = sum_jk Gamma_ijk qd_k v_j = 1/2 [Ddot v + d(D qd)/dq v - grad_q(qd^T D v)]_i:
    two forward directional derivatives and one gradient of recursion outputs.
    """
    z = ca.SX.zeros(robot.n)
    bodies = base_bodies(robot)

    def D(x):
        return inverse_dynamics(robot, q, z, x, gravity=False, bodies=bodies)

    Dv = D(v)
    Cv = 0.5 * (ca.jtimes(Dv, q, qd) + ca.jtimes(D(qd), q, v) - ca.gradient(ca.dot(qd, Dv), q))
    return D(a) + Cv + inverse_dynamics(robot, q, z, z, bodies=bodies) + ca.DM(B) @ qd


def _constant_times(M: np.ndarray, x: ca.SX) -> ca.SX:
    """M (3, 3) constant times x (3,): a term per nonzero entry, a +-1 entry an addition or a subtraction (the
    placements' signed permutations of `geometry.exact` cost nothing)."""
    out = []
    for row in np.asarray(M, dtype=float):
        acc = ca.SX(0)
        for j, mij in enumerate(row):
            if mij == 1.0:
                acc = acc + x[j]
            elif mij == -1.0:
                acc = acc - x[j]
            elif mij != 0.0:
                acc = acc + mij * x[j]
        out.append(acc)
    return ca.vertcat(*out)


class _Carry:
    """Joint i's transform R = R_p Rot(axis, q_i) from the parent's frame to its own, applied to vectors.

    R_p is the placement's constant rotation (`geometry.exact`: entries 0 and +-1 at the multiples of 90 deg);
    about a coordinate axis k, Rot is cos/sin in the 2x2 block across k, so R^T x = Rot^T (R_p^T x) costs
    4 multiplications and 2 additions, not the 15 of a 3x3 product. Another axis takes Rodrigues' matrix."""

    def __init__(self, joint, qi: ca.SX, stage) -> None:
        pl = np.asarray(joint.placement, dtype=float)
        ax = np.asarray(joint.axis, dtype=float)
        self.Rp = pl[:3, :3]
        self.p = ca.DM(pl[:3, 3]) if joint.kind == "revolute" else ca.DM(pl[:3, 3]) + ca.DM(self.Rp @ ax) * qi
        self.axis = ca.DM(ax)
        self.rot = None  # (j1, j2, c, s, sign) about a coordinate axis, or Rodrigues' (3, 3) SX
        if joint.kind == "revolute":
            k = np.flatnonzero(np.abs(ax) == 1.0)
            if len(k) == 1:
                k = int(k[0])
                c, s = stage("joint cos, sin", ca.vertcat(ca.cos(qi), ca.sin(qi))).nz
                self.rot = ((k + 1) % 3, (k + 2) % 3, c, s, float(ax[k]))
            else:
                self.rot = _rotation(ax, qi)

    def _turn(self, x: ca.SX, inverse: bool) -> ca.SX:
        if self.rot is None:
            return x
        if not isinstance(self.rot, tuple):
            return (self.rot.T if inverse else self.rot) @ x
        j1, j2, c, s, sign = self.rot
        y = [x[0], x[1], x[2]]
        # about +e_k by q: Rot x = (c x1 - s x2, s x1 + c x2) in (j1, j2); R^T turns by -q, as does a -e_k axis
        if (sign > 0) == inverse:
            y[j1], y[j2] = c * x[j1] + s * x[j2], c * x[j2] - s * x[j1]
        else:
            y[j1], y[j2] = c * x[j1] - s * x[j2], s * x[j1] + c * x[j2]
        return ca.vertcat(*y)

    def to_child(self, x: ca.SX) -> ca.SX:
        """R^T x: a vector of the parent's frame in the joint's."""
        return self._turn(_constant_times(self.Rp.T, x), inverse=True)

    def to_parent(self, x: ca.SX) -> ca.SX:
        """R x: a vector of the joint's frame in the parent's."""
        return _constant_times(self.Rp, self._turn(x, inverse=False))


def slotine_li_terms(robot: Robot, B: np.ndarray, q: ca.SX, qd: ca.SX, a: ca.SX, v: ca.SX,
                     bodies: list[Body] | None = None,
                     stage: Callable[[str, ca.SX], ca.SX] | None = None) -> ca.SX:
    """D(q) a + C~(q, qd) v + B qd + G(q) in one modified recursion (the form of Slotine and Li's adaptive controller).

    C~ v is the Christoffel C of Eq. 1 times v (Pinocchio's computeCoriolisMatrix times v, to 6.4e-16 of the
    largest term at v != qd on every shipped arm: tests/test_exact_limit.py). Ddot - 2 C~ is skew-symmetric, so
    the Lyapunov argument of Eqs. 15-19 holds unchanged. Per body, in spatial (body-frame) terms with velocity
    V = (w, u), the reference velocity V_r = (w_r, u_r) and acceleration A_r = (dw_r, du_r):
        V_r,i = X_i V_r,i-1 + S_i v_i,   A_r,i = X_i A_r,i-1 + S_i a_i + V_r,i x S_i qd_i,
        F_i = M_i A_r,i + B_i(V_i) V_r,i,   B(V) = 1/2 [V x* M + M (V x) - bar(M V)],
    with bar(n, f) = [[n x, f x], [f x, 0]], which makes B(V) skew and B(V) V = V x* M V.

    It is computed without the linear velocities, in each joint's own frame (the customized Newton-Euler of Khalil
    and Kleinfinger). With M = [[I_o, h x], [-h x, m]] (mass m, first moment h, second moment S, I_o = tr S - S),
    Jacobi's identity cancels every term of M A_r + B(V) V_r in u, and u_r is left only in
    a_r = du_r + w x u_r, the classical linear acceleration of the reference, which is carried as such:
        a_r,i = R^T (a_r,i-1 + dw_r,i-1 x p + w_i-1 x (w_r,i-1 x p))   (+ a_i ax + w_r,i x ax qd_i + w_i x ax v_i
                                                                          behind a prismatic joint);
    with (S w) x w_r + w x (S w_r) = I_o (w x w_r) (S symmetric) the force and moment about the origin are
        f = m a_r + dw_r x h + w_r (w . h) - h (w . w_r),   n = h x a_r + I_o dw_r + (S w) x w_r,
    the spatial products' values to rounding, in about two thirds of their operations. The joint rotations
    are carried as 2x2 cos/sin blocks (`_Carry`), and CasADi's lowering keeps only what reaches a torque (the
    axis component of the first link's moment, no force of a link without mass or first moment, ...).
    The inertias are by default the regrouped ones (`base_bodies`): C~ is linear in them and blind to matter
    on a joint axis, so it is the same C~, with fewer operations.
    stage(name, SX) -> SX, if given, sees each pass's quantities by name ("joint cos, sin", "forward velocity w",
    "reference velocity w_r", "reference acceleration (dw_r, a_r)", "body forces (f, n)", "backward pass") and
    returns what the recursion goes on with: a per-pass count replaces them by symbols there.
    """
    stage = stage or (lambda name, e: e)
    bodies = base_bodies(robot) if bodies is None else bodies
    z3 = ca.SX.zeros(3)
    w, wr, dwr = z3, z3, z3  # the parent's angular velocity, reference velocity and acceleration (its frame)
    ar = -ca.DM(robot.gravity)  # the reference's classical linear acceleration of the origin; gravity as the base's
    carries, forces = [], []
    for i, joint in enumerate(robot.joints):
        X = _Carry(joint, q[i], stage)
        p, ax = X.p, X.axis
        # w x (w_r x p) = w_r (w . p) - p (w . w_r): the cross products cost less for p along one axis, the dots
        # for p in a plane (counted on the shipped arms: 4 operations less on the PUMA 560, the UR5 and the Panda)
        if joint.kind == "revolute" and int(np.count_nonzero(np.asarray(joint.placement, float)[:3, 3])) >= 2:
            mixed = wr * ca.dot(w, p) - p * ca.dot(w, wr)
        else:
            mixed = ca.cross(w, ca.cross(wr, p))
        ar = X.to_child(ar + ca.cross(dwr, p) + mixed)
        w_in, wr_in = stage("forward velocity w", X.to_child(w)), stage("reference velocity w_r", X.to_child(wr))
        dwr = X.to_child(dwr)
        if joint.kind == "revolute":
            w = stage("forward velocity w", w_in + ax * qd[i])
            wr = stage("reference velocity w_r", wr_in + ax * v[i])
            dwr = dwr + ax * a[i] + ca.cross(wr_in, ax * qd[i])
        else:
            w = stage("forward velocity w", w_in)
            wr = stage("reference velocity w_r", wr_in)
            ar = ar + ax * a[i] + ca.cross(wr, ax * qd[i]) + ca.cross(w, ax * v[i])
        dwr, ar = stage("reference acceleration (dw_r, a_r)", dwr), stage("reference acceleration (dw_r, a_r)", ar)
        body = bodies[i]
        m, h, S = body.mass, ca.DM(body.first_moment), ca.DM(body.pseudo[:3, :3])
        Io = ca.DM(origin_inertia(body))
        F = m * ar + ca.cross(dwr, h) + wr * ca.dot(w, h) - h * ca.dot(w, wr)
        N = ca.cross(h, ar) + Io @ dwr + ca.cross(S @ w, wr)
        carries.append(X)
        forces.append((stage("body forces (f, n)", F), stage("body forces (f, n)", N)))
    return _backward(robot, carries, forces, a, stage) + ca.DM(B) @ qd
