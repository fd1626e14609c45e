"""Integral action on any law of Section 3, by shifting the reference the law tracks.

The laws of Section 3 (Eqs. 16, 21, 34, 46) have no integral of the error: a torque their model
misses that does not vanish along the motion (a payload's gravity, unmodelled Coulomb friction,
a drive's torque ripple) holds q_e at that torque over the loop's stiffness, K P_12 - P_qq. Here
the law is given the shifted reference

    q_r' = q_r - w,    qd_r' = qd_r - k_i q_e,    qdd_r' = qdd_r - k_i qd_e,
    w_{k+1} = clamp(w_k + k_i T_s q_e,k, -L, L)          (w(0) = 0, per joint, rad)

and tracks it as it tracks any C^2 reference: its own proof, with e~ = q - q_r' = q_e + w in place
of q_e, gives e~ -> 0 (or into the robust law's set), and then w' = k_i q_e = k_i (e~ - w) takes w
to e~ at the rate k_i: q_e = e~ - w -> 0. Under a constant disturbance the law's own steady error
e~ is taken up by w, and q_e goes to zero. In the linear loop this is a PID whose gains are the
law's (k_p, k_d) = (K P_12 - P_qq, K + P_12) (per unit of D) plus k_i: k_p + k_d k_i, k_i k_p, k_d.

The clamp L is the anti-windup: w stops at +-L, and its rate terms (k_i q_e, k_i qd_e) go on, so
the clamped law is a PD with gains k_p + k_d k_i, k_d, as stable as the law's own loop (no state
winds up). k_i T_s < 1 keeps the forward-Euler update a stable filter (`gains.make_gains`).

What the robust laws' bounds are taken over. Their E_q (Eqs. 41-43) bounds the law's own error
e~ from its V(0), with e~(0) = q_e(0) (w(0) = 0) and e~'(0) = qd_e(0) + k_i q_e(0); the arm's
position q = q_r - w + e~ then lies in the tube q_r(t) + E_q + [-L, L]^n. `error_set` returns an
ellipsoid of P_qq's shape that contains that sum: its radius in the P_qq norm is E_q's plus the
largest P_qq norm of a vertex of the box (the norm is convex, so a box's largest is at a vertex),
and the bounds of Eqs. 10 and 44 are taken over it. The braces of Eq. 34 are evaluated on the
shifted reference at each step (|qdd_r'|), so they hold as they stand; a constant bound on them
along the motion (rho "constant") is taken with the shift's terms (`bounds.rho_bound`'s integral).
"""
from __future__ import annotations

import itertools
from dataclasses import replace

import casadi as ca
import numpy as np

from .common import check_inputs
from .symbolic import Symbols, SymbolicStep

MAX_ENUMERATED = 12  # joints up to which the box's vertices (2^n) are enumerated; beyond, n lambda_max(P_qq) bounds them


class IntegralLaw:
    """`inner` (a law of `generator.control`) with the integral action of the module docstring, at the gains'
    k_i (1/s), clamp L (rad) and T_s. The state is (w (n,), the inner law's state); every other attribute is the
    inner law's (its model, bounds, boundary layer), so code that reads a law reads this one the same way."""

    def __init__(self, inner) -> None:
        g = inner.gains
        if not g.integral > 0:
            raise ValueError(f"{inner.name}: integral action needs gains with integral > 0 (got {g.integral!r})")
        self.inner, self.n, self.gains = inner, inner.n, g
        self.ki, self.limit, self.dt = float(g.integral), float(g.integral_limit), float(g.dt)
        self.dynamic_state = self.n  # the leading entries of the state the sampled-data check linearises (w)

    def __getattr__(self, name: str):
        if name == "inner":  # not yet set (copy, pickle): no recursion through __getattr__
            raise AttributeError(name)
        return getattr(self.inner, name)

    def initial_state(self) -> np.ndarray:
        return np.concatenate([np.zeros(self.n), self.inner.initial_state()])

    def shifted(self, w: np.ndarray, q, qd, qr, qdr, qddr) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_r', qd_r', qdd_r') (n,) each: the reference the inner law is given (module docstring)."""
        return qr - w, qdr - self.ki * (q - qr), qddr - self.ki * (qd - qdr)

    def step(self, state: np.ndarray, q, qd, qr, qdr, qddr, smooth: bool = False) -> np.ndarray:
        """Torques (n,); updates w (state[:n]) and the inner law's state (state[n:], in place)."""
        q, qd, qr, qdr, qddr = check_inputs(self.name, self.n, q=q, qd=qd, qr=qr, qdr=qdr, qddr=qddr)
        w = state[: self.n].copy()
        inner = state[self.n:]  # a view: the inner law updates its state in place
        tau = self.inner.step(inner, q, qd, *self.shifted(w, q, qd, qr, qdr, qddr), smooth=smooth)
        state[: self.n] = np.clip(w + self.ki * self.dt * (q - qr), -self.limit, self.limit)
        return tau

    def symbolic(self, x: Symbols) -> SymbolicStep:
        """The inner law's step on the shifted reference, w the first n entries of the C's state ("theta")."""
        n = self.n
        w = ca.SX.sym("w", n)
        shifted = _shifted_symbols(x, self.gains.P12, w, self.ki)
        inner = self.inner.symbolic(shifted)
        th = ca.SX.sym("theta", n + inner.state_size)
        frm = [w] + [sym for _, sym in inner.inputs]  # the inner law's state, if any, is the rest of theta
        to = [th[:n]] + ([th[n:]] if inner.inputs else [])

        def sub(e: ca.SX) -> ca.SX:
            return ca.substitute([e], frm, to)[0]

        w_next = ca.fmin(ca.fmax(th[:n] + self.ki * self.dt * x.qe, -self.limit), self.limit)

        def rewrite(outs: list[tuple[str, ca.SX]]) -> list[tuple[str, ca.SX]]:
            done = dict(outs)
            nxt = [w_next] + ([sub(done["theta_next"])] if "theta_next" in done else [])
            return [("tau", sub(done["tau"])), ("theta_next", ca.vertcat(*nxt))]

        return SymbolicStep({form: rewrite(outs) for form, outs in inner.candidates.items()}, inner.expansion,
                            None if inner.rest is None else sub(inner.rest), inputs=[("theta", th)],
                            state_size=th.numel(), state_init=np.concatenate([np.zeros(n), inner.state_init]),
                            symbols=Symbols(*(sub(getattr(shifted, f)) for f in SYMBOL_FIELDS)),
                            extra=[("theta_next", w_next)])


SYMBOL_FIELDS = ("q", "qd", "qr", "qdr", "qddr", "qe", "qde", "s", "a", "v")


def _shifted_symbols(x: Symbols, P12: np.ndarray, w: ca.SX, ki: float) -> Symbols:
    """The Symbols of the shifted reference (module docstring) over x's inputs and w; q and qd stay x's symbols."""
    P = ca.DM(P12)
    qr, qdr, qddr = x.qr - w, x.qdr - ki * x.qe, x.qddr - ki * x.qde
    qe, qde = x.q - qr, x.qd - qdr
    return Symbols(x.q, x.qd, qr, qdr, qddr, qe, qde, qde + P @ qe, qddr - P @ qde, qdr - P @ qe)


def widened(errors, limit: float):
    """E_q (a `bounds.ErrorSet`) grown to contain E_q + [-limit, limit]^n, in P_qq's shape (module docstring)."""
    P = np.asarray(errors.Pqq, dtype=float)
    n = P.shape[0]
    if n <= MAX_ENUMERATED:
        box = max(float(v @ P @ v) for v in itertools.product((-1.0, 1.0), repeat=n))
    else:  # b^T P b <= |b|^2 lambda_max(P) <= n lambda_max(P) on the unit box
        box = n * float(np.linalg.eigvalsh(P).max())
    radius = np.sqrt(2.0 * errors.V_max) + limit * np.sqrt(box)
    V = 0.5 * radius * radius
    V0 = errors.V_max / (1.0 + errors.margin) if errors.margin > -1.0 else errors.V_max
    return replace(errors, V_max=V, margin=(V - V0) / V0 if V0 > 0 else errors.margin)
