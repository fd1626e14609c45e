"""The realistic loop's figures (`zetagen simulate --realistic`, `zetagen verify --realistic`): tracking,
chattering, saturation time, and the margins of delay, noise and payload.

A run goes from the demo's 0.2 rad initial error to t_f + 1 s, the reference at rest for its last
second, so that "max |q_e| over the last second" reads the settled loop (as `tuning.assess` does).
Chattering is the total variation of the drive's command per second, summed over the joints
(`runs.summarize`, the measure of docs/paper-reproduction.md). A margin is the largest value of one
imperfection, the others at theirs, at which the loop stays stable (no divergence) and within the
tolerance (max |q_e| over the last second), found by bracketing (doubling from the first step) and
bisection to the stated resolution: the loop passed at the value given and failed at the next one
tried; it is not proved to pass at every value below.
"""
from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field, replace

import numpy as np

from generator.control.factory import INITIAL_ERROR
from generator.errors import InputError

from . import realistic
from .realistic import Imperfections
from .plant import plant_step
from .runs import Summary, summarize

TOLERANCE = 1e-3  # rad: the "converged" (max |q_e| over the last second from 0.2 rad)
SETTLE = 1.0  # s the reference rests at the end of a run
DELAY_STEPS = 8  # the delay margin is searched up to 8 T_s, to T_s / 8
NOISE_CAP = 4096.0  # counts (0.1 rad at 2^18 counts per revolution); to 10 % of the value
PAYLOAD_CAP = 9.0  # x nominal; to 0.05


@dataclass(frozen=True)
class Margin:
    """The largest passing value of one imperfection found (None: the loop fails at the search's start) and
    the smallest failing one tried (None: it passes up to the search's cap)."""

    name: str
    unit: str
    passed: float | None
    failed: float | None
    resolution: str

    def text(self) -> str:
        if self.passed is None:
            return f"{self.name}: none (fails at {self.failed:.4g} {self.unit})"
        if self.failed is None:
            return f"{self.name} >= {self.passed:.4g} {self.unit} (passes up to the search's end)"
        return f"{self.name} {self.passed:.4g} {self.unit} (fails at {self.failed:.4g}; {self.resolution})"

    def as_dict(self) -> dict:
        return {"name": self.name, "unit": self.unit, "passed": self.passed, "failed": self.failed, "resolution": self.resolution}


@dataclass(frozen=True)
class Report:
    """One realistic run (and its margins when searched) of a controller."""

    robot: str
    Ts: float
    payload: float
    imperfections: Imperfections  # T_s-dependent defaults filled in
    summary: Summary
    saturation_time: float  # s, some joint clamped
    saturation_per_joint: list  # s per joint
    limits: list  # N m per joint (inf: none)
    tolerance: float  # rad
    margins: list
    qe0: float = INITIAL_ERROR  # rad, the initial error on every joint
    t_final: float = 0.0  # s, the run's length
    run: realistic.RealisticLoop | None = field(default=None, repr=False, compare=False)  # the run itself

    @property
    def passed(self) -> bool:
        return not self.summary.diverged and self.summary.max_error_final_second <= self.tolerance

    def lines(self, robot) -> list[str]:
        s = self.summary
        out = [f"{self.robot}: realistic loop, law {s.law}, T_s = {self.Ts * 1e3:g} ms, payload {self.payload:g}x, "
               f"from {self.qe0:g} rad initial error, {self.t_final:g} s"]
        out += ["  " + line for line in self.imperfections.describe(robot)]
        if s.diverged:
            out.append("DIVERGED")
        else:
            out.append(f"RMS q_e {s.rms_error:.4g} rad, max |q_e| over the last second {s.max_error_final_second:.4g} rad "
                       f"({'within' if self.passed else 'NOT within'} the tolerance {self.tolerance:g} rad)")
        out.append(f"chattering (total variation of tau per second) {s.chattering:.4g} N m/s, max |tau| {s.max_torque:.4g} N m")
        if np.isfinite(self.limits).any() and self.imperfections.saturation:
            out.append(f"saturation: {self.saturation_time:.4g} s with some joint clamped (per joint: "
                       + ", ".join(f"{v:.3g}" for v in self.saturation_per_joint) + " s)")
        for mg in self.margins:
            out.append("margin: " + mg.text())
        return out

    def as_dict(self) -> dict:
        imp = self.imperfections
        return {"robot": self.robot, "Ts": self.Ts, "payload": self.payload, "qe0": self.qe0, "t_final": self.t_final,
                "passed": self.passed, "tolerance": self.tolerance,
                "imperfections": {k: getattr(imp, k) for k in imp.__dataclass_fields__},
                "summary": self.summary.row(), "saturation_time": self.saturation_time,
                "saturation_per_joint": self.saturation_per_joint,
                "limits": [None if not np.isfinite(v) else float(v) for v in self.limits],
                "margins": [mg.as_dict() for mg in self.margins]}


def loop(m, controller, trajectory, imp: Imperfections, Ts: float, payload: float = 1.0, qe0: float = INITIAL_ERROR,
         t_final: float | None = None) -> realistic.RealisticLoop:
    """One realistic run of `controller` (a law or a `CController`: `.step`, `.initial_state()`); imp resolved.
    A compiled controller with its own velocity filter gets the encoder's q alone (`realistic.simulate`'s drive),
    unless imp reads qd exactly; its own clamp's report counts as saturation."""
    h = plant_step(Ts)
    t_final = float(trajectory.tf) + SETTLE if t_final is None else t_final
    p = realistic.plant(m, trajectory, imp, payload)
    own = getattr(controller, "encoder_a", None) is not None and imp.velocity != "exact"
    clamped = controller.torque_saturated if getattr(controller, "clamps", False) else None
    return realistic.simulate(p, controller.step, trajectory, imp, t_final, Ts, h, qe0, state=controller.initial_state(),
                              drive=controller if own else None, clamped=clamped)


def _passes(run: realistic.RealisticLoop, tolerance: float) -> bool:
    if run.diverged or not len(run.t):
        return False
    last = run.t >= run.t[-1] - 1.0
    return float(np.abs(run.qe)[last].max()) <= tolerance


def _search(passes, start: float, first: float, grow, cap: float, close) -> tuple[float | None, float | None]:
    """(largest passing, smallest failing) value: `start` must pass, then first, grow(first), ... up to cap
    bracket the change, and bisection (mid = close's midpoint) narrows it until close(lo, hi) is None."""
    if not passes(start):
        return None, start
    lo, hi = start, first
    while passes(hi):
        lo = hi
        if hi >= cap:
            return lo, None
        hi = min(grow(hi), cap)
    while True:
        mid = close(lo, hi)
        if mid is None:
            return lo, hi
        lo, hi = (mid, hi) if passes(mid) else (lo, mid)


def margins(m, controller, trajectory, imp: Imperfections, Ts: float, tolerance: float = TOLERANCE,
            payload: float = 1.0) -> list[Margin]:
    """The delay, noise and payload margins (module docstring) of `controller` on the loop `imp` (resolved)."""
    def ok(i: Imperfections, scale: float = payload) -> bool:
        return _passes(loop(m, controller, trajectory, i, Ts, scale), tolerance)

    step = Ts / DELAY_STEPS
    d = _search(lambda v: ok(replace(imp, delay=v)), 0.0, Ts, lambda v: 2 * v, DELAY_STEPS * Ts,
                lambda lo, hi: None if hi - lo <= step * (1 + 1e-9) else 0.5 * (lo + hi))
    nz = _search(lambda v: ok(replace(imp, noise=v)), 0.0, 1.0, lambda v: 2 * v, NOISE_CAP,
                 lambda lo, hi: None if hi <= 1.1 * lo or hi - lo <= 0.05 else (math.sqrt(lo * hi) if lo > 0 else 0.5 * hi))
    pl = _search(lambda v: ok(imp, v), payload, payload + 0.25, lambda v: payload + 2 * (v - payload), PAYLOAD_CAP,
                 lambda lo, hi: None if hi - lo <= 0.05 + 1e-12 else 0.5 * (lo + hi))
    ms = lambda v: None if v is None else v * 1e3  # noqa: E731
    return [Margin("delay", "ms", ms(d[0]), ms(d[1]), f"to {step * 1e3:g} ms, searched to {DELAY_STEPS} T_s"),
            Margin("noise", "counts RMS", nz[0], nz[1], f"to 10 %, searched to {NOISE_CAP:g} counts"),
            Margin("payload", "x nominal", pl[0], pl[1], f"to 0.05, searched to {PAYLOAD_CAP:g}x")]


def report(m, controller, name: str, gains, trajectory, imp: Imperfections, payload: float = 1.0, qe0: float = INITIAL_ERROR,
           tolerance: float = TOLERANCE, with_margins: bool = False, t_final: float | None = None) -> Report:
    """Run `controller` (law `name`, its `gains` for T_s and the Lyapunov function) on the realistic loop."""
    Ts = gains.dt
    imp = imp.at(Ts)
    t_final = float(trajectory.tf) + SETTLE if t_final is None else float(t_final)
    run = loop(m, controller, trajectory, imp, Ts, payload, qe0, t_final)
    s = summarize(name, run, m, gains, Ts, payload)
    per_joint = (run.saturated.sum(axis=0) * Ts).tolist() if len(run.t) else [0.0] * m.n
    found = margins(m, controller, trajectory, imp, Ts, tolerance, payload) if with_margins else []
    lim = m.robot.effort_limits
    return Report(m.robot.name, Ts, payload, imp, s, run.saturation_time, per_joint, lim.tolist(), tolerance, found,
                  float(qe0), t_final, run)


def write_plots(r: Report, out, title: str, hint: str | None = None) -> None:
    """The run's plots into the folder `out`: q and q_r, the drive's torques (chattering flagged with `hint`, the
    remedy), and each joint's |q_e| on a log axis against the tolerance."""
    from . import plots

    plots.figures(r.run, r.summary.law, out, title, hint, r.tolerance, torque_title="the drive's torques")


# ---------------------------------------------------------------- the command line

FLAGS = ("counts_per_rev", "counts_per_metre", "velocity_filter", "delay", "coulomb", "ripple", "noise", "seed",
         "no_saturation", "tolerance")


def add_arguments(p: argparse.ArgumentParser, margins_flag: bool = True) -> None:
    """The realistic loop's flags (on `simulate` and `verify`)."""
    p.add_argument("--realistic", action="store_true", help="run the realistic loop: quantized encoder, filtered velocity, "
                   "one sample of delay, saturation at limits.effort, Coulomb friction and torque ripple, sensor noise")
    p.add_argument("--counts-per-rev", metavar="N", help="with --realistic: encoder counts per revolution (default 2^18), or off")
    p.add_argument("--counts-per-metre", metavar="N", help=f"with --realistic: counts per metre of a prismatic joint "
                   f"(default {realistic.COUNTS_PER_METRE:g}), or off")
    p.add_argument("--velocity-filter", metavar="HZ", help="with --realistic: the first-order velocity filter's cutoff in Hz "
                   f"(default 1/({realistic.DEFAULT_CUTOFF_SAMPLES:g} T_s)); none: the raw difference; exact: the true velocity")
    p.add_argument("--delay", metavar="S", help="with --realistic: computation delay in s, 0 to T_s (default T_s)")
    p.add_argument("--coulomb", metavar="F", help=f"with --realistic: unmodelled Coulomb friction, share of each joint's peak "
                   f"torque (default {realistic.COULOMB:g})")
    p.add_argument("--ripple", metavar="F", help=f"with --realistic: torque ripple, share of the command (default {realistic.RIPPLE:g})")
    p.add_argument("--noise", metavar="COUNTS", help=f"with --realistic: sensor noise, RMS encoder counts (default {realistic.NOISE:g})")
    p.add_argument("--seed", metavar="N", help="with --realistic: the noise's seed (default 0)")
    p.add_argument("--no-saturation", action="store_true", help="with --realistic: do not clamp to limits.effort")
    p.add_argument("--tolerance", metavar="RAD", help=f"with --realistic: max |q_e| over the last second that passes "
                   f"(default {TOLERANCE:g} rad)")
    if margins_flag:
        p.add_argument("--margins", action="store_true", help="with --realistic: also search the delay, noise and payload margins")


def _value(text: str, flag: str, expected: str, ok, off: bool = False):
    if off and text.strip().lower() == "off":
        return None
    try:
        v = float(text)
    except ValueError:
        raise InputError("command line", flag, text, expected) from None
    if not (math.isfinite(v) and ok(v)):
        raise InputError("command line", flag, text, expected)
    return v


def chain_from_args(args: argparse.Namespace, Ts: float) -> dict:
    """The measurement chain's fields (velocity, cutoff, delay) that --velocity-filter and --delay give, checked."""
    kw = {}
    if getattr(args, "velocity_filter", None) is not None:
        word = args.velocity_filter.strip().lower()
        if word == "none":
            kw["velocity"] = "difference"
        elif word == "exact":
            kw["velocity"] = "exact"
        else:
            kw["cutoff"] = _value(args.velocity_filter, "--velocity-filter", "a cutoff > 0 in Hz, none or exact", lambda v: v > 0)
    if getattr(args, "delay", None) is not None:  # `generate` has --velocity-filter (the C's) and no --delay
        kw["delay"] = _value(args.delay, "--delay", f"a computation delay in s from 0 to one sample period (T_s = {Ts:g} s)",
                             lambda v: 0 <= v <= Ts * (1 + 1e-12))
    return kw


def from_args(args: argparse.Namespace, Ts: float) -> tuple[Imperfections | None, float]:
    """The Imperfections (T_s-resolved) and tolerance of the command line; (None, tolerance) without --realistic.
    A realistic flag without --realistic, or a bad value, is an InputError naming the flag."""
    given = [f for f in FLAGS + ("margins",) if getattr(args, f, None) not in (None, False)]
    if not args.realistic:
        if given:
            raise InputError("command line", "--" + given[0].replace("_", "-"), getattr(args, given[0]), "--realistic with it")
        return None, TOLERANCE
    kw = {}
    if args.counts_per_rev is not None:
        kw["counts_per_rev"] = _value(args.counts_per_rev, "--counts-per-rev", "a positive number of counts or off", lambda v: v > 0, True)
    if args.counts_per_metre is not None:
        kw["counts_per_metre"] = _value(args.counts_per_metre, "--counts-per-metre", "a positive number of counts or off",
                                        lambda v: v > 0, True)
    kw.update(chain_from_args(args, Ts))
    for name, ok, expected in (("coulomb", lambda v: v >= 0, "a share >= 0 of the peak torque"),
                               ("ripple", lambda v: 0 <= v < 1, "a share of the command in [0, 1)"),
                               ("noise", lambda v: v >= 0, "RMS counts >= 0")):
        if getattr(args, name) is not None:
            kw[name] = _value(getattr(args, name), f"--{name}", expected, ok)
    if args.seed is not None:
        if not args.seed.isdigit():
            raise InputError("command line", "--seed", args.seed, "an integer >= 0")
        kw["seed"] = int(args.seed)
    if args.no_saturation:
        kw["saturation"] = False
    tol = TOLERANCE if args.tolerance is None else _value(args.tolerance, "--tolerance", "a tolerance > 0 in rad", lambda v: v > 0)
    return Imperfections(**kw).at(Ts), tol
