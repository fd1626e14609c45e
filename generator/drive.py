"""The drive side of the generated step: the encoder's velocity filter and the torque clamp, as C lines.

A real part measures only the encoder's position, and its drive gives at most `limits.effort`. So the
generated controller can (`zetagen generate --velocity-filter HZ|none`) take q alone and estimate qd
itself, as `firmware_sim.realistic.Encoder` does: the backward difference u_k = (q_k - q_k-1) / T_s
through the first-order low-pass y_k = a y_k-1 + (1 - a) u_k, a = exp(-2 pi f_c T_s) (the pole of
1 / (1 + s / (2 pi f_c)) sampled at T_s, unit gain at DC); `none` is the raw difference (a = 0,
y_k = u_k). And when the robot file gives `limits.effort`, the step clamps each tau_i to
+-effort_i and sets bit i of the state's `torque_saturated` (on by default: the drive would clamp
anyway, and the caller should know the law asked for more). A robot without the field gets the
step it always had, byte for byte.

The C computes the filter with the operations of `Encoder.read`, in its order (u = (q - q_prev) / T_s,
then a y + (1 - a) u, a and 1 - a rounded once each in Python and printed with the double's
round-trip digits), so that a double build gives what the Python filter gives.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from .errors import InputError

MAX_CLAMPED = 32  # joints: the bits of torque_saturated (uint32_t)


def check_velocity_filter(value, source: str = "command line") -> float | str | None:
    """`--velocity-filter`'s value as a spec holds it: None (off: the caller passes qd), "none" (the raw
    backward difference) or a cutoff in Hz (a finite number > 0); a string is read as the command line's.
    Anything else is an InputError naming the field."""
    if value is None:
        return None
    given = value  # named in the error as the user wrote it
    if isinstance(value, str):
        if value.strip().lower() == "none":
            return "none"
        try:
            value = float(value)
        except ValueError:
            raise InputError(source, "--velocity-filter", value, "a cutoff frequency > 0 in Hz, or none (the raw "
                             "backward difference)") from None
    if (isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value) or not value > 0):
        raise InputError(source, "--velocity-filter", given, "a cutoff frequency > 0 in Hz, or none (the raw backward difference)")
    return float(value)


def filter_coefficient(cutoff: float | str, Ts: float) -> float:
    """a of y_k = a y_k-1 + (1 - a) u_k for a cutoff in Hz (or "none": 0) at T_s (s); `Encoder`'s expression."""
    return 0.0 if cutoff == "none" else math.exp(-2.0 * math.pi * float(cutoff) * float(Ts))


@dataclass(frozen=True)
class Drive:
    """What the generated step adds around the law: the velocity filter (cutoff None: off) and the clamp.

    n: joints; Ts: s; cutoff: Hz, "none" or None; limits: (n,) N m (N), inf where the robot gives none."""

    n: int
    Ts: float
    cutoff: float | str | None
    limits: tuple[float, ...]

    @classmethod
    def of(cls, robot, Ts: float, cutoff=None) -> "Drive":
        lim = tuple(float(v) for v in robot.effort_limits)
        d = cls(robot.n, float(Ts), check_velocity_filter(cutoff), lim)
        if len(d.clamped) > MAX_CLAMPED:
            raise InputError(robot.source, "limits.effort", f"{len(d.clamped)} joints", f"at most {MAX_CLAMPED} joints with a "
                             "torque limit (the generated state's torque_saturated has a bit per joint)")
        return d

    @property
    def clamped(self) -> list[int]:
        """The joints with a limit."""
        return [i for i, v in enumerate(self.limits) if math.isfinite(v)]

    @property
    def filtered(self) -> bool:
        return self.cutoff is not None

    @property
    def a(self) -> float:
        return filter_coefficient(self.cutoff, self.Ts)

    def clamp_ops(self) -> dict[str, int]:
        """Two comparisons per clamped joint (both always run: the counted step's count does not depend on tau)."""
        return {"cmp": 2 * len(self.clamped)}

    def filter_ops(self) -> dict[str, int]:
        """P_step_encoder's own operations (before its P_step): per joint a subtraction and a division, and for
        a filter two multiplications and an addition."""
        f = self.cutoff != "none"
        return {"add": self.n * (2 if f else 1), "mul": self.n * (2 if f else 0), "div": self.n}

    def clamp_lines(self, constant, flag: str = "s->torque_saturated") -> list[str]:
        """The step's last statements: tau[i] clamped to +-limit_i (`constant(value)` prints a constant of the
        step's scalar), bit i of `flag` set when it was."""
        if not self.clamped:
            return []
        out = [f"/* the drive's limits (limits.effort): tau[i] clamped, bit i of {flag.split('->')[-1]} set */",
               f"{flag} = 0U;"]
        for i in self.clamped:
            hi, lo = constant(self.limits[i]), constant(-self.limits[i])
            for cmp, val in ((">", hi), ("<", lo)):
                out += [f"if (tau[{i}] {cmp} {val}) {{", f"    tau[{i}] = {val};", f"    {flag} |= UINT32_C({1 << i});", "}"]
        return out

    def members(self, real: str) -> list[str]:
        out = []
        if self.clamped:
            out.append("uint32_t torque_saturated; /* bit i set when the last step clamped tau[i] to +-limits.effort */")
        if self.filtered:
            out += [f"{real} encoder_prev[{self.n}]; /* the last encoder reading q (rad, m): the difference's memory */",
                    f"{real} velocity[{self.n}]; /* the velocity estimate qd (rad/s, m/s) of the last step: the filter's memory */",
                    "uint32_t encoder_primed; /* 0 until the first step_encoder or encoder_start */"]
        return out

    def init_lines(self, constant) -> list[str]:
        out = ["s->torque_saturated = 0U;"] if self.clamped else []
        if self.filtered:
            zero = constant(0.0)
            out += [f"s->encoder_prev[{i}] = {zero};" for i in range(self.n)]
            out += [f"s->velocity[{i}] = {zero};" for i in range(self.n)]
            out.append("s->encoder_primed = 0U;")
        return out

    def encoder_functions(self, prefix: str, real: str, constant) -> list[str]:
        """P_encoder_start and P_step_encoder (C lines), or nothing without a filter. The step's body is then the
        static P_law, which P_step and P_step_encoder call (MISRA C:2012 8.7: no external function that its own
        file calls)."""
        if not self.filtered:
            return []
        P, n = prefix, self.n
        a = self.a
        update = ("s->velocity[i] = u;" if self.cutoff == "none" else
                  f"s->velocity[i] = ({constant(a)} * s->velocity[i]) + ({constant(1.0 - a)} * u);")
        return ["",
                f"void {P}_encoder_start({P}_state *s, const {real} q_prev[{n}], const {real} qd[{n}])",
                "{",
                "    int i;",
                f"    for (i = 0; i < {n}; ++i) {{",
                "        s->encoder_prev[i] = q_prev[i];",
                "        s->velocity[i] = qd[i];",
                "    }",
                "    s->encoder_primed = 1U;",
                "}",
                "",
                f"void {P}_step_encoder({P}_state *s, const {real} q[{n}], const {real} qr[{n}], const {real} qdr[{n}], "
                f"const {real} qddr[{n}], {real} tau[{n}])",
                "{",
                "    int i;",
                "    if (s->encoder_primed == 0U) {",
                "        /* no reading before this one: the arm taken to be at rest */",
                f"        for (i = 0; i < {n}; ++i) {{",
                "            s->encoder_prev[i] = q[i];",
                f"            s->velocity[i] = {constant(0.0)};",
                "        }",
                "        s->encoder_primed = 1U;",
                "    }",
                f"    for (i = 0; i < {n}; ++i) {{",
                f"        const {real} u = (q[i] - s->encoder_prev[i]) / {constant(self.Ts)};",
                "        s->encoder_prev[i] = q[i];",
                f"        {update}",
                "    }",
                f"    {P}_law(s, q, s->velocity, qr, qdr, qddr, tau);",
                "}"]

    def declarations(self, prefix: str, real: str) -> list[str]:
        if not self.filtered:
            return []
        P, n = prefix, self.n
        return [f"void {P}_encoder_start({P}_state *s, const {real} q_prev[{n}], const {real} qd[{n}]);",
                f"void {P}_step_encoder({P}_state *s, const {real} q[{n}], const {real} qr[{n}], const {real} qdr[{n}], "
                f"const {real} qddr[{n}], {real} tau[{n}]);"]

    def documentation(self, prefix: str, macro: str) -> list[str]:
        """The header's comment lines on the filter and the clamp."""
        out = []
        if self.filtered:
            what = (["the raw backward difference (q - q_prev) / T_s."] if self.cutoff == "none" else
                    ["the backward difference u = (q - q_prev) / T_s through the first-order",
                     f"filter qd = a qd_prev + (1 - a) u, a = exp(-2 pi f_c T_s) = {macro}_VELOCITY_A, f_c = {self.cutoff!r} Hz."])
            out += [f"Encoder only: {prefix}_step_encoder(s, q, qr, qdr, qddr, tau), called every T_s instead of {prefix}_step,",
                    f"takes the encoder's q (rad, m) alone, estimates qd and runs {prefix}_step with it. The estimate",
                    "(s->velocity) is " + what[0], *what[1:],
                    f"Its first call after {prefix}_init takes the arm to be at rest (q_prev = q, qd = 0);",
                    f"{prefix}_encoder_start(s, q_prev, qd) sets instead the reading of the sample before the first",
                    "step and the estimate there."]
        if self.clamped:
            lim = ", ".join(f"{self.limits[i]!r}" for i in self.clamped)
            joints = ", ".join(str(i) for i in self.clamped)
            out += [f"Torque limits (limits.effort): tau[i] is clamped to +-({lim}) N m for joints {joints};",
                    "bit i of s->torque_saturated is set when the last step clamped tau[i] (cleared at every step)."]
        return out

    def report(self) -> dict | None:
        """report.json's "drive" entry (None when the step has neither)."""
        if not self.filtered and not self.clamped:
            return None
        return {"velocity_filter": None if not self.filtered else {"cutoff_hz": self.cutoff, "a": self.a,
                                                                   "ops": self.filter_ops()},
                "torque_limits": [None if not math.isfinite(v) else v for v in self.limits],
                "clamp_ops": self.clamp_ops()}


def clamp(tau, limits) -> tuple[np.ndarray, np.ndarray]:
    """The generated clamp in Python: (tau clamped to +-limits, (n,) bool: clamped)."""
    tau = np.asarray(tau, dtype=float)
    lim = np.asarray(limits, dtype=float)
    return np.clip(tau, -lim, lim), np.abs(tau) > lim


class ClampedLaw:
    """A law whose step's torque is clamped as the generated step clamps it: what the C is compared against.
    Everything else (gains, model, initial_state, ...) is the law's."""

    def __init__(self, law, limits) -> None:
        self.law, self.limits = law, np.asarray(limits, dtype=float)

    def __getattr__(self, name):
        return getattr(self.law, name)

    def step(self, state, q, qd, qr, qdr, qddr, *args, **kwargs) -> np.ndarray:
        return clamp(self.law.step(state, q, qd, qr, qdr, qddr, *args, **kwargs), self.limits)[0]


def clamped(law, robot):
    """The law, or a ClampedLaw where the robot gives limits.effort."""
    lim = robot.effort_limits
    return ClampedLaw(law, lim) if np.isfinite(lim).any() else law
