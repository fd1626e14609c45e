"""`ExactModel`: numerical access to the exact model and its basis decomposition.

numpy in, numpy out. Every method takes one state (q of shape (n,)) or a batch
(q of shape (N, n)); sizes are checked here, at the boundary.
Units are SI: rad (m for prismatic joints), rad/s, rad/s^2, N m (N).
"""
from __future__ import annotations

from functools import cached_property

import casadi as ca
import numpy as np

from . import basis, cache, limits
from .dynamics import Symbolic, build_symbolic, parameter_layout
from .errors import InputError
from .robot import Robot, load_robot


class ExactModel:
    """The exact dynamics of Eq. 11 and the basis expansion of its coefficients (Eq. 1).

    Attributes
    ----------
    robot : Robot
    n : int                       number of joints
    basis : list[str]             the p canonical functions phi_l, e.g. "cos(2*q2 + q3)"
    coefficients : list[str]      the ordered set a of distinct nonzero coefficients, "d11", "h123", "g2"
    indices : list[tuple]         for each coefficient, ("d", (i, j)), ("h", (i, j, k)) or ("g", (i,)), 0-based
    K : (r, p) array              alpha(q) = K @ phi(q)
    K_last : (r, p) array         the last link's part of K: scaling its ten inertial parameters
                                  (and the payload) by s gives K + (s - 1) K_last
    theta : (n_theta,) array      nominal parameter vector; theta_names gives its entries
    B : (n, n) array              viscous friction, N m s/rad
    """

    def __init__(self, robot: Robot, use_cache: bool = True) -> None:
        limits.check_model(robot)  # before anything is built: the decomposition grows as 5^(n-1)
        self.robot = robot
        self.n = robot.n
        self.symbolic: Symbolic = build_symbolic(robot)
        names, theta, _ = parameter_layout(robot)
        self.theta_names: list[str] = names
        self.theta = theta
        self.theta.flags.writeable = False
        dec = cache.load(robot) if use_cache else None
        if dec is None:
            dec = basis.decompose(self.symbolic, robot.revolute, theta)
            if use_cache:
                cache.store(robot, dec)
        _check_inertia(robot, dec)
        self.decomposition = dec
        self.basis: list[str] = [t.name() for t in dec.terms]
        self.coefficients: list[str] = list(dec.coefficients)
        self.indices = list(dec.indices)
        self.K = dec.K
        self.K_last = dec.K_last

        s = self.symbolic
        th = ca.DM(theta)
        sub = ca.Function("nominal", [s.q, s.qd, s.qdd, s.theta], [s.D, s.h, s.G, s.tau, s.kinetic, s.potential])
        D, h, G, tau, ke, pe = sub(s.q, s.qd, s.qdd, th)
        C = ca.horzcat(*[h[:, j * self.n : (j + 1) * self.n] @ s.qd for j in range(self.n)])
        self._f = {
            "D": ca.Function("D", [s.q], [D]),
            "C": ca.Function("C", [s.q, s.qd], [C]),
            "G": ca.Function("G", [s.q], [G]),
            "h": ca.Function("h", [s.q], [h]),
            "tau": ca.Function("tau", [s.q, s.qd, s.qdd], [tau]),
            "kinetic": ca.Function("kinetic", [s.q, s.qd], [ke]),
            "potential": ca.Function("potential", [s.q], [pe]),
        }
        self.B = np.array(ca.DM(ca.Function("B", [s.theta], [s.B])(th)))
        self.B.flags.writeable = False

    # ------------------------------------------------------------------ sizes
    @property
    def p(self) -> int:
        return len(self.basis)

    @cached_property
    def term_counts(self) -> dict[str, int]:
        """Number of basis functions in each coefficient of a."""
        return {c: int(np.count_nonzero(row)) for c, row in zip(self.coefficients, self.K)}

    # ------------------------------------------------------------------ evaluation
    def _call(self, name: str, *args: np.ndarray) -> tuple[np.ndarray, int | None]:
        """Evaluate a CasADi function on one state or a batch; returns (out (rows, N*cols), N or None)."""
        arrays = [np.asarray(a, dtype=float) for a in args]
        batch = arrays[0].ndim == 2
        for k, a in enumerate(arrays):
            if a.ndim not in (1, 2) or a.shape[-1] != self.n or (a.ndim == 2) != batch or (batch and a.shape[0] != arrays[0].shape[0]):
                raise ValueError(f"{name}: argument {k + 1} has shape {a.shape}; expected ({self.n},) or (N, {self.n}) like the others")
        if name == "Y" and "Y" not in self._f:
            # the regressor is built on first use: its Jacobian is half the cost of building the model (0.8 s of
            # the PUMA 560's 1.7 s) and few callers ask for it
            s = self.symbolic
            self._f[name] = ca.Function(name, [s.q, s.qd, s.qdd], [ca.jacobian(s.tau, s.theta)])
        f = self._f[name]
        if not batch:
            return np.array(f(*arrays)), None
        count = arrays[0].shape[0]
        return np.array(f.map(count)(*[a.T for a in arrays])), count

    def _matrix(self, name: str, *args: np.ndarray) -> np.ndarray:
        out, count = self._call(name, *args)
        if count is None:
            return out
        rows, cols = out.shape[0], out.shape[1] // count
        return out.reshape(rows, count, cols).transpose(1, 0, 2)

    def _vector(self, name: str, *args: np.ndarray) -> np.ndarray:
        out, count = self._call(name, *args)
        return out[:, 0] if count is None else out.T

    def D(self, q: np.ndarray) -> np.ndarray:
        """Inertia matrix, (n, n) or (N, n, n), kg m^2."""
        return self._matrix("D", q)

    def C(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """C(q, qd) with C_ij = sum_k h_ijk qd_k, (n, n) or (N, n, n)."""
        return self._matrix("C", q, qd)

    def G(self, q: np.ndarray) -> np.ndarray:
        """Gravity torques, (n,) or (N, n), N m."""
        return self._vector("G", q)

    def h(self, q: np.ndarray) -> np.ndarray:
        """Christoffel coefficients h_ijk of Eq. 1, (n, n, n) or (N, n, n, n)."""
        out = self._matrix("h", q)
        return out.reshape(*out.shape[:-1], self.n, self.n)

    def tau(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Inverse dynamics, Eq. 11: D qdd + C qd + B qd + G, (n,) or (N, n), N m."""
        return self._vector("tau", q, qd, qdd)

    def Y(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Regressor with tau = Y @ theta, (n, n_theta) or (N, n, n_theta)."""
        return self._matrix("Y", q, qd, qdd)

    def kinetic_energy(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """1/2 qd^T D qd (rotor inertia included), scalar or (N,), J."""
        return _scalar(self._vector("kinetic", q, qd))

    def potential_energy(self, q: np.ndarray) -> np.ndarray:
        """Gravitational potential energy (zero at the base origin), scalar or (N,), J."""
        return _scalar(self._vector("potential", q))

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """qdd = D^-1 (tau - C qd - B qd - G), (n,) or (N, n)."""
        bias = self.tau(q, qd, np.zeros_like(np.asarray(q, dtype=float)))
        rhs = np.asarray(tau, dtype=float) - bias
        return np.linalg.solve(self.D(q), rhs[..., None])[..., 0]

    def phi(self, q: np.ndarray) -> np.ndarray:
        """Basis functions, (p,) or (N, p)."""
        q = np.asarray(q, dtype=float)
        if q.ndim not in (1, 2) or q.shape[-1] != self.n:
            raise ValueError(f"phi: q has shape {q.shape}; expected ({self.n},) or (N, {self.n})")
        return basis.evaluate(self.decomposition.terms, q)

    def alpha(self, q: np.ndarray) -> np.ndarray:
        """Coefficients of a from the basis expansion, K @ phi(q): (r,) or (N, r)."""
        return self.phi(q) @ self.K.T


def _check_inertia(robot: Robot, dec: basis.Decomposition) -> None:
    """InputError unless every joint moves some inertia: D_ii(q) = 0 for all q (no d_ii among the coefficients) when
    the links from joint i to the tip are massless (accept_nonphysical) and its armature is 0; D(q) is then singular
    everywhere, and no law of Eq. 11 nor the plant's D^-1 exists. Massless links short of that are fine."""
    moving = {idx[0] for kind, idx in dec.indices if kind == "d" and idx[0] == idx[1]}
    for i, joint in enumerate(robot.joints):
        if i not in moving:
            raise InputError(robot.source, f"joints[{i + 1}]", f"{joint.name}: D_{i + 1}{i + 1}(q) = 0",
                             "a joint that moves some inertia: mass or inertia on a link from it to the tip, or an armature "
                             "(else D(q) is singular)")


def _scalar(v: np.ndarray) -> np.ndarray:
    """A scalar function's (1,) or (N, 1) output as a float or (N,)."""
    return v[0] if v.ndim == 1 else v[:, 0]


def exact_model(robot: Robot | str, use_cache: bool = True) -> ExactModel:
    """The exact model of a robot (a `Robot`, a shipped name or a path to a .toml file)."""
    if not isinstance(robot, Robot):
        robot = load_robot(robot)
    return ExactModel(robot, use_cache=use_cache)


def assemble(m: ExactModel, alpha: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """D (.., n, n), h (.., n, n, n), G (.., n) from coefficient values alpha (.., r)."""
    n = m.n
    lead = alpha.shape[:-1]
    D = np.zeros(lead + (n, n))
    h = np.zeros(lead + (n, n, n))
    G = np.zeros(lead + (n,))
    for col, (kind, idx) in enumerate(m.indices):
        v = alpha[..., col]
        if kind == "d":
            i, j = idx
            D[..., i, j] = D[..., j, i] = v
        elif kind == "h":
            i, j, k = idx
            h[..., i, j, k] = h[..., i, k, j] = v
        else:
            G[..., idx[0]] = v
    return D, h, G
