"""What a law sees of the arm: the measurement chain a gain design is made for.

A drive reads an encoder, differentiates it for the velocity (through a first-order low-pass
filter), computes, and puts the torque out at the next interrupt. Against the ideal sampled loop
(exact q and qd, the torque at once) that chain adds lag: a computation delay d, half a sample
of the backward difference, and the filter's 1 / (2 pi f_c). A loop whose fastest mode is
placed for the ideal loop diverges on it (the robust law designed for bartoszewicz3 at 2 ms:
|q_e| 1 rad and 2e4 N m on `simulate --realistic`, the layer's gain being 0.8 / T_s).

`share` says how much of the ideal loop's reach survives the chain: the stability limit of
omega T_s for a canonical sampled loop with the chain, over that of the ideal loop (2). The
canonical loop is one joint, qdd = -omega (qd_m + r omega q_m), r = 0.2 (the design's
P_12 / omega, 2 lambda' / omega, is about that at its cap omega_lo / 3 and below), with a
zero-order hold; its sampled map is linear, so the limit is exact (bisection on the spectral
radius to 1e-6). With the defaults below (one sample of delay, the filter at 1 / (10 T_s)) the
share is 0.256: the design's reach constants are scaled by it (`design.design`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

CUTOFF_SAMPLES = 10.0  # the default filter cutoff f_c = 1 / (10 T_s) (see firmware_sim.realistic for the noise it passes)
VELOCITY = ("filtered", "difference", "exact")
RATIO = 0.2  # the canonical loop's position gain over its velocity gain, per omega (the module docstring)
IDEAL_LIMIT = 2.0  # omega T_s where the ideal loop (exact qd, no delay) with a zero-order hold turns unstable


@dataclass(frozen=True)
class Sensing:
    """The measurement chain: `delay` (s, None: one sample), `velocity` ("filtered": the encoder's backward difference
    through the first-order filter at `cutoff` Hz, None: 1 / (10 T_s); "difference": the raw difference; "exact": qd
    itself)."""

    delay: float | None = None
    velocity: str = "filtered"
    cutoff: float | None = None

    def __post_init__(self) -> None:
        if self.velocity not in VELOCITY:
            raise ValueError(f"Sensing: velocity = {self.velocity!r}: expected one of {', '.join(VELOCITY)}")
        if self.delay is not None and not (math.isfinite(self.delay) and self.delay >= 0):
            raise ValueError(f"Sensing: delay = {self.delay!r}: expected a delay >= 0 in s")
        if self.cutoff is not None and not (math.isfinite(self.cutoff) and self.cutoff > 0):
            raise ValueError(f"Sensing: cutoff = {self.cutoff!r}: expected a cutoff > 0 in Hz")

    def at(self, Ts: float) -> "Sensing":
        """This chain with its defaults resolved for the period T_s (s)."""
        return replace(self, delay=Ts if self.delay is None else self.delay,
                       cutoff=(1.0 / (CUTOFF_SAMPLES * Ts) if self.cutoff is None else self.cutoff)
                       if self.velocity == "filtered" else None)

    def pole(self, Ts: float) -> float:
        """a of the filter y_k = a y_k-1 + (1 - a) u_k at T_s (0 without a filter)."""
        s = self.at(Ts)
        return math.exp(-2.0 * math.pi * s.cutoff * Ts) if s.velocity == "filtered" else 0.0

    def describe(self, Ts: float) -> str:
        s = self.at(Ts)
        qd = (f"the encoder's difference through a first-order filter at {s.cutoff:g} Hz" if s.velocity == "filtered" else
              "the encoder's raw difference" if s.velocity == "difference" else "qd read exactly")
        return f"delay {s.delay * 1e3:g} ms, {qd}"


IDEAL = Sensing(0.0, "exact")  # the ideal sampled loop: what `firmware_sim.loop.simulate` runs


def split(delay: float, Ts: float) -> tuple[int, float]:
    """delay (s) = whole * T_s + rest with 0 <= rest < T_s; a rest within 1e-9 T_s of 0 or of T_s snaps to it, so
    that a delay of k periods written in decimals is k whole samples. The one split the loop simulation, the
    sampled-data check and the canonical loop share."""
    whole = int(math.floor(delay / Ts + 1e-9))
    rest = delay - whole * Ts
    return whole, (0.0 if rest < Ts * 1e-9 else rest)


def _radius(wT: float, sensing: Sensing, Ts: float) -> float:
    """Spectral radius of the canonical loop (module docstring) at omega T_s = wT, the chain `sensing` at T_s."""
    s = sensing.at(Ts)
    a = s.pole(Ts)
    whole, rest = split(s.delay, Ts)
    rest /= Ts
    w = wT  # time in samples: T = 1
    # state: q, v, the last count, the filter, the commands not yet applied (whole + 1 of them with a rest)
    held = whole + (1 if rest > 0 else 0)
    size = 4 + held

    def hold(q: float, v: float, u: float, span: float) -> tuple[float, float]:
        return q + v * span + 0.5 * u * span * span, v + u * span

    def f(z: np.ndarray) -> np.ndarray:
        q, v, prev, y = z[:4]
        if s.velocity == "exact":
            vm, prev2, y2 = v, 0.0, 0.0
        else:
            y2 = a * y + (1.0 - a) * (q - prev)
            vm, prev2 = y2, q
        u = -w * (vm + RATIO * w * q)
        cmds = list(z[4:]) + [u]
        if rest > 0:
            q, v = hold(q, v, cmds[0], rest)
            q, v = hold(q, v, cmds[1], 1.0 - rest)
        else:
            q, v = hold(q, v, cmds[0], 1.0)
        return np.array([q, v, prev2, y2, *cmds[1:]])

    J = np.stack([f(np.eye(size)[i]) for i in range(size)], axis=1)  # f is linear with f(0) = 0
    return float(np.abs(np.linalg.eigvals(J)).max())


def limit(sensing: Sensing, Ts: float) -> float:
    """The largest omega T_s at which the canonical loop with `sensing` at T_s is stable."""
    lo, hi = 0.0, 2.0 * IDEAL_LIMIT
    while hi - lo > 1e-6:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _radius(mid, sensing, Ts) < 1.0 else (lo, mid)
    return lo


def share(sensing: Sensing, Ts: float) -> float:
    """The canonical loop's stability limit with `sensing` over the ideal loop's (1 for `IDEAL`)."""
    return min(1.0, limit(sensing, Ts) / limit(IDEAL, Ts))
