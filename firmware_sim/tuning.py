"""A gain design (`generator.control.design`) checked on the sampled loop: what `zetagen gains` reports.

The design places the modes from the model alone; here the law built on the gains is
linearised on the real plant along the trajectory (`sampled.check`), through the measurement
chain the design was made for (`Design.sensing`: by default one sample of delay and the
filtered encoder difference), at T_s and at twice T_s (the period margin: the loop must stay
stable if the step takes twice as long, its delay with it), and run in closed loop through
that chain (`realistic.simulate` with the chain's delay and velocity only: no quantization,
noise, unmodelled friction, ripple or clamp, which `simulate --realistic` adds) from the
demo's 0.2 rad initial error, nominal and with the 1.2x payload, to one second past the end
of the motion. Two windows are measured: the last second of the motion (what `zetagen demo`
prints) and the second after it, at rest.

Chattering is the total variation of tau per second summed over the joints
(`runs.summarize`, the measure of docs/paper-reproduction.md). Its limit for the robust
laws is CHATTER_LIMIT = 1.5 times the exact law's on the same gains, payload and motion:
the exact law has no switching term, so its variation is what the motion and the initial
error need; 1.5x is the share issue 20 allows a pruned controller over the exact law.

The assessment fails when a stated margin is missed: unstable at T_s or 2 T_s, the slow
mode short of SLOW_SHARE of the designed one, a run diverged; for the robust and adaptive
laws also the tracking (max |q_e| above design.TRACK_TARGET in either window, at either
payload) or the chattering limit. The exact law has no term for the payload: its 1.2x
figures are reported, and only its nominal runs must meet TRACK_TARGET.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from generator.control.design import INITIAL_ERROR, ROBUST, TRACK_TARGET, Design
from generator.control.factory import default_zeta, make_law
from generator.model import ExactModel

from . import realistic, sampled
from .loop import ClosedLoop
from .plant import Plant, plant_step
from .runs import summarize

SLOW_SHARE = 0.8  # the achieved slow mode must reach this share of the designed -lambda
CHATTER_LIMIT = 1.5  # the robust laws' chattering, at most this times the exact law's (see the module docstring)
PAYLOADS = (1.0, 1.2)  # the demo's nominal and heavy last link
RADIUS_TARGET = 0.98  # issue 20's literal figure at T_s, reported (design.py's docstring: why the margin is 2 T_s)


@dataclass(frozen=True)
class Tracking:
    """One closed-loop run from 0.2 rad (rad; N m / s)."""

    motion: float  # max |q_e| over the last second of the motion
    rest: float  # max |q_e| over the second after it
    chattering: float
    chattering_exact: float  # the exact law's on the same gains, payload and motion
    diverged: bool


@dataclass(frozen=True)
class Assessment:
    """What the sampled loop of a designed law does (see the module docstring)."""

    design: Design
    law: str
    at_ts: sampled.SampledCheck
    at_twice: sampled.SampledCheck
    tracking: dict  # payload scale -> Tracking

    def failures(self) -> list[str]:
        """The margins missed, one phrase each (empty: passed)."""
        out = []
        if not self.at_ts.stable:
            out.append(f"unstable at T_s (spectral radius {self.at_ts.spectral_radius:.4g})")
        if not self.at_twice.stable:
            out.append(f"unstable at 2 T_s (spectral radius {self.at_twice.spectral_radius:.4g})")
        if not self.at_ts.slow <= -SLOW_SHARE * self.design.slow:
            out.append(f"slow mode {self.at_ts.slow:.4g} 1/s short of {SLOW_SHARE:g} x -{self.design.slow:.4g} 1/s")
        for scale, r in self.tracking.items():
            if r.diverged:
                out.append(f"diverged with payload x{scale:g}")
                continue
            if (self.law in ROBUST or scale == 1.0) and not max(r.motion, r.rest) <= TRACK_TARGET:
                out.append(f"max |q_e| {max(r.motion, r.rest):.3g} rad > {TRACK_TARGET:g} rad with payload x{scale:g}")
            if self.law in ROBUST and not r.chattering <= CHATTER_LIMIT * r.chattering_exact:
                out.append(f"chattering {r.chattering:.4g} N m/s > {CHATTER_LIMIT:g} x the exact law's "
                           f"{r.chattering_exact:.4g} with payload x{scale:g}")
        return out

    @property
    def passed(self) -> bool:
        return not self.failures()

    def summary(self) -> str:
        r0 = self.at_ts.spectral_radius
        lines = [f"{self.law} law, measurement chain: {self.design.sensing.describe(self.at_ts.Ts)}",
                 f"{self.law} law, {self.at_ts.summary()}",
                 f"spectral radius at T_s {r0:.4f}: {'meets' if r0 <= RADIUS_TARGET else 'above'} {RADIUS_TARGET:g} "
                 f"(at least exp(slow mode x T_s) = {np.exp(self.at_ts.slow * self.at_ts.Ts):.4f}; the margin is 2 T_s)",
                 f"period margin: at 2 T_s = {2e3 * self.at_ts.Ts:g} ms the spectral radius is {self.at_twice.spectral_radius:.4f} "
                 f"({'stable' if self.at_twice.stable else 'UNSTABLE'})",
                 f"slow mode {self.at_ts.slow:.4g} 1/s against the designed -{self.design.slow:.4g} 1/s "
                 f"({'met' if self.at_ts.slow <= -SLOW_SHARE * self.design.slow else 'NOT met'}: at least {SLOW_SHARE:g} of it)"]
        for scale, r in self.tracking.items():
            lines.append(f"closed loop from 0.2 rad, payload x{scale:g}: " + ("DIVERGED" if r.diverged else
                         f"max |q_e| over the motion's last second {r.motion:.3g} rad, over the second at rest after it "
                         f"{r.rest:.3g} rad; chattering {r.chattering:.4g} N m/s (exact law {r.chattering_exact:.4g}, "
                         f"ratio {r.chattering / r.chattering_exact:.3g})"))
        fails = self.failures()
        lines.append("gains: " + ("pass" if not fails else "FAIL: " + "; ".join(fails)))
        return "\n".join(lines)

    def as_dict(self) -> dict:
        g, d = self.design.gains, self.design
        return {"law": self.law, "dt": g.dt, "settle": d.settle, "sensing": d.sensing.__dict__.copy(), "reach_scale": d.scale, "slow_designed": -d.slow,
                "fast_modes": [-x for x in d.fast_modes], "placed": d.placed, "tracking_placed": d.tracking_placed,
                "spectral_radius": self.at_ts.spectral_radius, "spectral_radius_at_2Ts": self.at_twice.spectral_radius,
                "slow_mode": self.at_ts.slow, "fast_mode": self.at_ts.fast,
                "tracking": {str(k): v.__dict__.copy() for k, v in self.tracking.items()},
                "limits": {"tracking": TRACK_TARGET, "chattering_ratio": CHATTER_LIMIT, "slow_share": SLOW_SHARE},
                "gains": {"W": g.W.tolist(), "Pqq": g.Pqq.tolist(), "Omega": g.Omega.tolist(),
                          "boundary_layer": g.boundary_layer, "dc1": g.dc1, "layer_bound": d.layer_bound,
                          "integral": g.integral, "integral_limit": g.integral_limit},
                "failures": self.failures(), "passed": self.passed}

    def toml(self) -> str:
        """The gains as a gains file (`control.load_gains`), the boundary layer, dC1 form and integral action with them."""
        g = self.design.gains

        def rows(a: np.ndarray) -> str:
            return "[" + ", ".join("[" + ", ".join(repr(float(x)) for x in row) + "]" for row in a) + "]"

        extra = "" if g.boundary_layer is None else f"boundary_layer = {g.boundary_layer!r}\n"
        if g.integral > 0:  # the integral action the design gave (control.integral)
            extra += f"integral = {g.integral!r}\nintegral_limit = {g.integral_limit!r}\n"
        return (f"# zetagen gains: designed for T_s = {g.dt!r} s, slow modes settling in {self.design.settle!r} s, "
                f"{self.design.law} law\n"
                f"dt = {g.dt!r}\nW = {rows(g.W)}\nPqq = {rows(g.Pqq)}\nOmega = {rows(g.Omega)}\n{extra}dc1 = \"{g.dc1}\"\n")


def assess(m: ExactModel, trajectory, design: Design, law: str = "exact", zeta: int | None = None) -> Assessment:
    """Check `design` on the sampled loop of `law` (exact, robust or adaptive; zeta default `default_zeta`)."""
    if law not in ("exact", *ROBUST):
        raise ValueError(f"assess: law = {law!r}: expected exact, robust or adaptive")
    g = design.gains
    built = make_law(law, m, g, trajectory, zeta=None if law == "exact" else (default_zeta(m) if zeta is None else zeta))
    plant = Plant(m)
    chain = design.sensing.at(g.dt)
    twice = replace(chain, delay=2.0 * chain.delay)  # the step that takes twice as long puts its torque out later too
    at_ts = sampled.check(plant, built, trajectory, g.dt, sensing=chain)
    at_twice = sampled.check(plant, built, trajectory, 2.0 * g.dt, h=plant_step(2.0 * g.dt), sensing=twice)
    tf = float(trajectory.tf)
    tracking = {}
    exact = built if law == "exact" else make_law("exact", m, g, trajectory)
    imp = replace(realistic.Imperfections.ideal(), velocity=chain.velocity, cutoff=chain.cutoff, delay=chain.delay)
    for scale in PAYLOADS:
        cl, s = _run(law, m, g, trajectory, tf + 1.0, scale, built, imp)
        _, se = (cl, s) if law == "exact" else _run("exact", m, g, trajectory, tf + 1.0, scale, exact, imp)
        e = np.abs(cl.qe).max(axis=1) if len(cl.t) else np.array([np.inf])
        t = cl.t if len(cl.t) else np.array([0.0])
        motion = float(e[(t >= tf - 1.0) & (t <= tf)].max(initial=np.inf if cl.diverged else 0.0))
        rest = float(e[t > tf].max(initial=np.inf if cl.diverged else 0.0))
        tracking[scale] = Tracking(motion, rest, s.chattering, se.chattering, bool(cl.diverged))
    return Assessment(design, law, at_ts, at_twice, tracking)


def _run(name: str, m: ExactModel, g, trajectory, t_final: float, payload: float, law, imp) -> tuple[ClosedLoop, object]:
    """One run from INITIAL_ERROR through the chain `imp` (a resolved `realistic.Imperfections`)."""
    p = Plant(m, payload)
    cl = realistic.simulate(p, law.step, trajectory, imp, t_final, g.dt, plant_step(g.dt), INITIAL_ERROR,
                            state=law.initial_state())
    return cl, summarize(name, cl, m, g, g.dt, payload)
