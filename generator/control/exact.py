"""The exact-model law of Ham and Lee (Eq. 16)."""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..model import ExactModel
from .common import check_inputs, tracking
from .gains import Gains
from .symbolic import Expansion, Symbols, SymbolicStep, feedback


# P_12 = Omega^-1 P_qq is computed by a solve: with a full Omega (docs/examples/panda_gains.toml) its off-diagonal
# entries come out at 1e-16 of its diagonal where the gains mean 0, and each would cost a multiplication and an
# addition per step. Entries below this fraction of the largest are taken as 0 in the recursion's arithmetic (a, v,
# the feedback): the torque moves by that fraction of |P_12 q_e| times D, far below the rounding the C check allows.
P12_NOISE = 1e-13
# (K P_12 - P_qq) within this fraction of c K (gains scaled by one matrix, docs/examples/*_gains.toml) is taken as
# c K: then -K qd_e - (K P_12 - P_qq) q_e = -K (qd_e + c q_e) is one matrix product, not two.
PROPORTIONAL = 1e-13


def _snapped(M: np.ndarray, tol: float) -> np.ndarray:
    M = np.asarray(M, dtype=float)
    return np.where(np.abs(M) <= tol * np.abs(M).max(), 0.0, M)


def folded_terms(gains: Gains, x: Symbols) -> tuple[ca.SX, ca.SX, ca.SX]:
    """(a, v, feedback) (n,) each, of Eq. 12 and Eq. 16, in the fewest operations: a = qdd_r - P_12 qd_e,
    v = qd_r - P_12 q_e with P_12's rounding noise dropped (P12_NOISE), and -K s + P_qq q_e as
    -K qd_e - (K P_12 - P_qq) q_e (s = qd_e + P_12 q_e is not formed), or -K (qd_e + c q_e) when
    K P_12 - P_qq = c K (PROPORTIONAL). The same torques as `feedback` to rounding."""
    P = _snapped(gains.P12, P12_NOISE)
    K = np.asarray(gains.feedback, dtype=float)
    L = K @ P - np.asarray(gains.Pqq, dtype=float)
    a, v = x.qddr - ca.DM(P) @ x.qde, x.qdr - ca.DM(P) @ x.qe
    c = float(np.sum(L * K) / np.sum(K * K))
    if np.abs(L - c * K).max() <= PROPORTIONAL * np.abs(L).max():
        return a, v, -(ca.DM(_snapped(K, P12_NOISE)) @ (x.qde + c * x.qe))
    return a, v, -(ca.DM(_snapped(K, P12_NOISE)) @ x.qde) - ca.DM(_snapped(L, P12_NOISE)) @ x.qe


def model_terms(m: ExactModel, theta=None) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX, ca.SX, ca.SX]:
    """SX of D(q) a + C(q, qd) v + B qd + G(q) in symbols (q, qd, a, v, theta); theta numeric if given."""
    s = m.symbolic
    n = m.n
    a, v = ca.SX.sym("a", n), ca.SX.sym("v", n)
    C = ca.horzcat(*[s.h[:, j * n : (j + 1) * n] @ s.qd for j in range(n)])
    expr = s.D @ a + C @ v + s.B @ s.qd + s.G
    if theta is not None:
        expr = ca.substitute(expr, s.theta, ca.DM(theta))
    return expr, s.q, s.qd, a, v, s.theta


class ExactLaw:
    """tau = D(q)(qdd_r - P12 qd_e) + C(q, qd)(qd_r - P12 q_e) + B qd + G(q) - (W + Pqq Omega^-1 Pqq) s + Pqq q_e (Eq. 16).

    coriolis: "christoffel" for the C of Eq. 1 from its Christoffel symbols, or "slotine-li"
    for the same C v computed by the modified Newton-Euler recursion
    (`recursive.slotine_li_terms`, measured equal to Pinocchio's C column by column), whose step forms a, v
    and the feedback in the fewest operations (`folded_terms`).
    """

    name = "exact"

    def __init__(self, m: ExactModel, gains: Gains, coriolis: str = "christoffel") -> None:
        if gains.n != m.n:
            raise ValueError(f"exact: gains are for {gains.n} joints; the model has {m.n}")
        if coriolis not in ("christoffel", "slotine-li"):
            raise ValueError(f"exact: coriolis = {coriolis!r}: expected 'christoffel' or 'slotine-li'")
        self.model, self.gains, self.n, self.coriolis = m, gains, m.n, coriolis
        if coriolis == "christoffel":
            expr, q, qd, a, v, _ = model_terms(m, m.theta)
        else:
            from ..recursive import slotine_li_terms

            q, qd, a, v = (ca.SX.sym(k, m.n) for k in ("q", "qd", "a", "v"))
            expr = slotine_li_terms(m.robot, m.B, q, qd, a, v)
        self._f = ca.Function("exact_terms", [q, qd, a, v], [expr])
        self._feedback = gains.feedback

    def initial_state(self) -> np.ndarray:
        return np.zeros(0)

    def step(self, state: np.ndarray, q, qd, qr, qdr, qddr, smooth: bool = False) -> np.ndarray:
        """Torques (n,) in N m (N for prismatic joints) for the measured q (rad), qd (rad/s) and the reference."""
        q, qd, qr, qdr, qddr = check_inputs(self.name, self.n, q=q, qd=qd, qr=qr, qdr=qdr, qddr=qddr)
        e = tracking(self.gains, q, qd, qr, qdr, qddr)
        model = np.asarray(self._f(q, qd, e.a, e.v)).ravel()
        return model - self._feedback @ e.s + self.gains.Pqq @ e.qe  # Eq. 16

    def symbolic(self, x: Symbols) -> SymbolicStep:
        """Eq. 16 as SX: with the Christoffel C, the model terms from the Lagrange-Euler expressions, from
        Newton-Euler recursions (D x by recursion, C v from the Christoffel symbols differentiated: the same C)
        and from the basis expansion; with Slotine-Li's C, its recursion alone, on a, v and the feedback of
        `folded_terms`."""
        from ..recursive import christoffel_terms, slotine_li_terms

        m, fb = self.model, feedback(self.gains, x)
        if self.coriolis == "slotine-li":
            a, v, fb = folded_terms(self.gains, x)
            return SymbolicStep({"slotine-li": [("tau", slotine_li_terms(m.robot, m.B, x.q, x.qd, a, v) + fb)]})
        expr, sq, sqd, sa, sv, _ = model_terms(m, m.theta)
        lag = ca.substitute([expr], [sq, sqd, sa, sv], [x.q, x.qd, x.a, x.v])[0]
        rnea = christoffel_terms(m.robot, m.B, x.q, x.qd, x.a, x.v)
        return SymbolicStep({"lagrange": [("tau", lag + fb)], "recursive": [("tau", rnea + fb)]},
                            Expansion(m, m.K, tuple(range(m.p))), fb)
