"""The sampled-data closed loop: a controller run once per sample T_s, the plant integrated at h in between.

The controller is any callable `tau = step(state, q, qd, qr, qdr, qddr)` (the
Python laws of `generator.control`, or later the generated C), held by a
zero-order hold over each sample. After t_f the reference holds its final
position (zero velocity and acceleration), so runs may continue past t_f.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .plant import Plant


@dataclass
class ClosedLoop:
    """Samples at the controller instants t_k = k T_s (N,): arrays (N, n), torques held over [t_k, t_k + T_s)."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qr: np.ndarray
    qdr: np.ndarray
    qddr: np.ndarray
    tau: np.ndarray
    states: list = field(default_factory=list)  # the controller state after each step (adaptive estimates)
    diverged: bool = False  # the run stopped early: the state left any sensible range

    @property
    def qe(self) -> np.ndarray:
        return self.q - self.qr

    @property
    def qde(self) -> np.ndarray:
        return self.qd - self.qdr


def reference(trajectory, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q_r, qd_r, qdd_r at t (s); after t_f the final position at rest."""
    if t <= trajectory.tf:
        return trajectory.sample(float(t))
    q, _, _ = trajectory.sample(float(trajectory.tf))
    return q, np.zeros_like(q), np.zeros_like(q)


class References:
    """`reference` at the instants of one sampling period, computed once for any number of closed loops on the
    same trajectory (`ops --zeta-sweep` runs 55 of them): the same values, copied out so that no run sees
    another's arrays. Has the trajectory's `tf` and `sample`, so `simulate` takes it in the trajectory's place."""

    def __init__(self, trajectory) -> None:
        self.trajectory = trajectory
        self.tf = trajectory.tf
        self._at: dict[float, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q_r, qd_r, qdd_r (n,) at the scalar t (s), as `trajectory.sample(t)`."""
        got = self._at.get(t)
        if got is None:
            got = self._at[t] = tuple(np.array(v, copy=True) for v in self.trajectory.sample(t))
        return tuple(v.copy() for v in got)


def simulate(plant: Plant, step, trajectory, t_final: float | None = None, Ts: float = 0.01, h: float = 0.001,
             qe0=0.2, qde0=0.0, state=None, limit: float = 1e3) -> ClosedLoop:
    """Run the loop from q(0) = q_r(0) + qe0, qd(0) = qd_r(0) + qde0 (rad, rad/s; numbers or (n,)) to t_final (s).

    Ts must be a whole number of plant steps h. The run stops early (diverged)
    when |q_e| exceeds `limit` rad or anything becomes non-finite.
    """
    t_final = float(trajectory.tf if t_final is None else t_final)
    substeps = int(round(Ts / h))
    if substeps < 1 or abs(substeps * h - Ts) > 1e-9 * Ts:
        raise ValueError(f"simulate: Ts = {Ts} s must be a whole multiple of h = {h} s")
    n = plant.n
    count = int(round(t_final / Ts)) + 1
    t = np.arange(count) * Ts
    out = {k: np.full((count, n), np.nan) for k in ("q", "qd", "qr", "qdr", "qddr", "tau")}
    qr, qdr, _ = reference(trajectory, 0.0)
    x = np.concatenate([qr + qe0, qdr + qde0])
    states, diverged, last = [], False, count
    for k in range(count):
        qr, qdr, qddr = reference(trajectory, t[k])
        q, qd = x[:n], x[n:]
        if not np.isfinite(x).all() or np.abs(q - qr).max() > limit:
            diverged, last = True, k
            break
        tau = np.asarray(step(state, q, qd, qr, qdr, qddr), dtype=float)
        for key, val in (("q", q), ("qd", qd), ("qr", qr), ("qdr", qdr), ("qddr", qddr), ("tau", tau)):
            out[key][k] = val
        states.append(None if state is None else np.array(state, copy=True))
        if not np.isfinite(tau).all():
            diverged, last = True, k + 1
            break
        if k + 1 < count:
            x = plant.advance(x, tau, h, substeps)
    sl = slice(0, last)
    return ClosedLoop(t[sl], *(out[k][sl] for k in ("q", "qd", "qr", "qdr", "qddr", "tau")), states, diverged)
