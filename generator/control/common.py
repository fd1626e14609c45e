"""What the laws share: input checks, the tracking errors and the Lyapunov function of Eq. 12."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .gains import Gains


def check_inputs(law: str, n: int, **arrays: np.ndarray) -> list[np.ndarray]:
    """Each argument as a float (n,) array; a clear ValueError for a wrong size or a non-finite entry."""
    out = []
    for name, value in arrays.items():
        a = np.asarray(value, dtype=float)
        if a.shape != (n,):
            raise ValueError(f"{law}: {name} has shape {a.shape}; expected ({n},)")
        if not np.isfinite(a).all():  # the method: np.all's dispatch costs as much again, per step
            raise ValueError(f"{law}: {name} = {a.tolist()} has a non-finite entry")
        out.append(a)
    return out


@dataclass(frozen=True)
class Tracking:
    """q_e = q - q_r, the sliding vector s = qd_e + P_12 q_e, and the law's a = qdd_r - P_12 qd_e, v = qd_r - P_12 q_e."""

    qe: np.ndarray
    qde: np.ndarray
    s: np.ndarray
    a: np.ndarray
    v: np.ndarray


def tracking(g: Gains, q, qd, qr, qdr, qddr) -> Tracking:
    qe, qde = q - qr, qd - qdr
    P12 = g.P12
    return Tracking(qe, qde, qde + P12 @ qe, qddr - P12 @ qde, qdr - P12 @ qe)


def lyapunov(D: np.ndarray, g: Gains, qe: np.ndarray, qde: np.ndarray) -> float:
    """V of Eq. 12 (= Eq. 14): 1/2 s^T D(q) s + 1/2 q_e^T P_qq q_e, with s = qd_e + P_12 q_e."""
    s = qde + g.P12 @ qe
    return 0.5 * float(s @ D @ s + qe @ g.Pqq @ qe)


def switch(s: np.ndarray, boundary_layer: float | None) -> np.ndarray:
    """The diagonal of SG(s) (Eq. 35), or its saturation s/eps clipped to [-1, 1] with a boundary layer."""
    if boundary_layer is None:
        return np.sign(s)
    return np.clip(s / boundary_layer, -1.0, 1.0)
