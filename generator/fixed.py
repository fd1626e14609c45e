"""Fixed-point plan of a controller step: the operating envelope, interval range analysis, Q formats, error bound.

Every IR temporary becomes an int32 value x with real value x * 2^-F (F its
fractional bits, chosen from its range); products and alignments go through
int64 and right shifts round to nearest. The range of each temporary comes from
interval arithmetic over the step's straight-line program, starting from the
envelope the controller is verified on: q in the trajectory's range widened by
the tracking-error set E_q (Eqs. 41-42), qd within the velocity limits (Eq. 30's
premise), the reference within its own range. The step first clamps every input
to that envelope (setting the state's saturation flag when one lay outside), so
the analysis holds for every call: interval arithmetic never underestimates a
range, and a store whose range plus its error bound fits int32 (`Plan.proved`;
one headroom bit leaves room for the error) is a plain conversion. Only a store
the analysis cannot prove saturates to +-(2^31 - 1): the saturations and their
comparisons are spent where the ranges need them, not on every value.

sin and cos are a table of 2^B + 1 entries over one turn, linearly interpolated,
indexed by a 32-bit phase (2^32 = one turn, so angles wrap for free).

The error bound propagates, through the same program, the worst-case absolute
difference between the fixed-point value and the exact one: input and constant
quantisation, every rounding shift, the table's interpolation error, and the
operations' sensitivity over the ranges (|a| e_b + |b| e_a + e_a e_b for a
product). sign() is discontinuous: the bound holds where no sign argument lies
within its own error of zero (`discontinuities`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .control.factory import INITIAL_ERROR
from .ir import Operand, Program

WORD = 31  # magnitude bits of an int32 (saturation at +-(2^31 - 1))
MAX_FRAC = 60
# fractional bits a product gives up to be rounded at its high word (`analyse`): 4 took the PUMA 560's
# --max-ops 300 law from 1904 to 1817 Cortex-M3 instructions per step (2: 1904) with its worst torque error
# at 1000 envelope states unchanged (2.65e-4 N m, `zetagen verify`'s torques check)
WORD_LOSS = 4
LUT_BITS = 10  # 1024 segments: interpolation error (2 pi / 1024)^2 / 8 = 4.7e-6


def lut_error(bits: int = LUT_BITS) -> float:
    """Max |table interpolation - sin| over a turn: h^2/8 max|sin''| plus the entries' and the interpolation's rounding (Q30)."""
    h = 2 * math.pi / 2**bits
    return h * h / 8 + 2 * 2.0**-31 + 2.0**-30


def lut_table(bits: int = LUT_BITS) -> list[int]:
    """sin over one turn in Q30, 2^bits + 1 entries (the last closes the turn)."""
    k = np.arange(2**bits + 1)
    return [int(v) for v in np.round(np.sin(2 * np.pi * k / 2**bits) * 2.0**30).astype(np.int64)]


def frac_for(r: float, headroom: int = 1) -> int:
    """The most fractional bits with which magnitude r (and `headroom` bits more) fits an int32."""
    if r <= 0.0:
        return MAX_FRAC
    f = math.floor(math.log2((2.0**WORD - 1) / r)) - headroom
    if f < 0:
        raise ValueError(f"fixed point: a value up to {r:.3g} needs more than 31 integer bits")
    return min(f, MAX_FRAC)


def const_frac(k: float) -> int:
    """Fractional bits of a constant factor: as many as fit an int32."""
    return frac_for(abs(k), headroom=0)


def quantise(k: float, frac: int) -> int:
    return int(round(k * 2.0**frac))


@dataclass
class Plan:
    """The fixed-point form of a Program: formats, ranges and error bounds for its temporaries and vectors."""

    program: Program
    input_frac: dict[str, int]  # input vector -> fractional bits (the caller converts with these)
    output_frac: dict[str, int]
    ranges: list[tuple[float, float]]  # per temporary
    frac: list[int]  # per temporary
    error: list[float]  # per temporary: max |fixed - exact|
    work: list[int | None]  # per temporary: the int64 format an addition or comparison aligns in (None elsewhere)
    output_error: dict[str, np.ndarray]  # per output vector: the bound on each element
    discontinuities: list[tuple[int, float]] = field(default_factory=list)  # (temp of a sign argument, its error)
    lut_bits: int = LUT_BITS
    envelope: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    narrow: list[bool] = field(default_factory=list)  # per temporary: a sum whose operands fit int32 at its format

    def proved(self, i: int, f: int | None = None) -> bool:
        """Temporary i, stored with f fractional bits (default its own), provably within +-(2^31 - 1) for
        inputs in the envelope: its range widened by its error bound and the store's rounding, in int32."""
        lo, hi = self.ranges[i]
        f = self.frac[i] if f is None else f
        return (max(abs(lo), abs(hi)) + self.error[i]) * 2.0**f + 1.0 <= 2.0**WORD - 1

    def headroom(self) -> list[float]:
        """Spare magnitude bits of each temporary over its analysed range."""
        out = []
        for (lo, hi), f in zip(self.ranges, self.frac):
            r = max(abs(lo), abs(hi))
            out.append(float("inf") if r == 0 else WORD - f - math.log2(r))
        return out


# E_q (Eqs. 41-42) holds for the nominal model; off-nominal payloads (0.8-1.2) take the error a little
# outside it (0.02 rad on bartoszewicz3 at 0.8), so the envelope widens it by half
TUBE_MARGIN = 1.5


def envelope(law, trajectory, qe0: float = INITIAL_ERROR, qde0: float = 0.0, samples: int = 20001) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Input intervals (lo (n,), hi (n,)) of the verified operating envelope: q within TUBE_MARGIN times E_q's
    radius of the trajectory's range, qd within the velocity limits, the reference within its own range."""
    from .control.factory import law_error_set

    m = law.model if hasattr(law, "model") else law.simplified.model
    t = np.linspace(0.0, float(trajectory.tf), samples)
    qr, qdr, qddr = trajectory.sample(t)
    errors = law_error_set(law, qr[0], qe0, qde0)  # Eq. 41 with the adaptive laws' parameter term
    radius = TUBE_MARGIN * errors.radius
    v = m.robot.velocity_limits
    def span(x):  # the sampled extremes, padded by 0.1 % of the span for what lies between samples
        lo, hi = x.min(axis=0), x.max(axis=0)
        pad = 1e-3 * (hi - lo) + 1e-9
        return lo - pad, hi + pad

    (qr_lo, qr_hi), qdr_iv = span(qr), span(qdr)
    env = {"q": (qr_lo - radius, qr_hi + radius), "qr": (qr_lo, qr_hi),
           "qd": (np.minimum(-v, qdr_iv[0]), np.maximum(v, qdr_iv[1])), "qdr": qdr_iv, "qddr": span(qddr)}
    k = int(getattr(law, "dynamic_state", 0))  # the integral's reference shift leads the state, within its clamp
    if len(law.initial_state()):
        parts = [(np.full(k, -law.gains.integral_limit), np.full(k, law.gains.integral_limit))] if k else []
        if len(law.initial_state()) > k:
            parts.append(theta_envelope(law, errors.V_max))
        env["theta"] = (np.concatenate([lo for lo, _ in parts]), np.concatenate([hi for _, hi in parts]))
    return env


def theta_envelope(law, V_max: float) -> tuple[np.ndarray, np.ndarray]:
    """Where the adaptive estimates stay: the true parameters over the payload set, plus the Lyapunov radius.

    V = 1/2 s^T D s + 1/2 q_e^T P_qq q_e + 1/2 theta~^T P_theta theta~ does not increase
    (Eqs. 22, 47), so |theta_hat - theta| <= sqrt(2 V(0) / lambda_min(P_theta)), with V(0) at
    most V_max: Eq. 41 with the estimates' initial term over the payload set (`law_error_set`).
    """
    low, high = law.gains.payload_range
    true = [law.true_parameters(c) for c in (low, 1.0, high)]  # theta is affine in the scale: the ends span it
    P = np.linalg.inv(law.Ptheta_inv)
    r = math.sqrt(2.0 * V_max / float(np.linalg.eigvalsh(0.5 * (P + P.T)).min()))
    T = np.array(true)
    return T.min(axis=0) - r, T.max(axis=0) + r


def _fits32(x: tuple[float, float], ex: float, fx: int | None, f: int) -> bool:
    """An operand (interval x, error ex, format fx; None for a constant) aligned to f fractional bits fits int32."""
    if fx is None:
        return abs(quantise(x[0], f)) <= 2**WORD - 1
    stored = (max(abs(x[0]), abs(x[1])) + ex) * 2.0**fx + 1.0  # the operand's largest int32 value
    if fx > f:  # shifted right by `rs32`, whose rounding bias must not carry it past 2^31
        return stored + 2.0 ** (fx - f - 1) < 2.0**WORD
    return (max(abs(x[0]), abs(x[1])) + ex) * 2.0**f + 1.0 <= 2.0**WORD - 1


def _mul_iv(a, b):
    p = (a[0] * b[0], a[0] * b[1], a[1] * b[0], a[1] * b[1])
    return min(p), max(p)


def analyse(program: Program, env: dict[str, tuple[np.ndarray, np.ndarray]], lut_bits: int = LUT_BITS) -> Plan:
    """Ranges, formats and error bounds of every temporary, for inputs in `env`."""
    if program.stages:
        raise ValueError("fixed point: the analysis is per statement; build the step with tables='never'")
    for name, size in program.inputs:
        if name not in env:
            raise ValueError(f"fixed point: no envelope for the input {name!r} (the adaptive laws' estimates are not supported)")
    input_frac = {name: min(frac_for(max(abs(float(env[name][0][i])), abs(float(env[name][1][i])))) for i in range(size))
                  for name, size in program.inputs}
    ranges: list[tuple[float, float]] = []
    frac: list[int] = []
    err: list[float] = []
    work: list[int | None] = []
    disc: list[tuple[int, float]] = []
    narrow: list[bool] = []

    def info(o: Operand) -> tuple[tuple[float, float], float, int | None]:
        """(interval, error, frac) of an operand; frac None for a constant."""
        if o.kind == "t":
            return ranges[o.ref], err[o.ref], frac[o.ref]
        if o.kind == "in":
            lo, hi = env[o.ref]
            f = input_frac[o.ref]
            return (float(lo[o.index]), float(hi[o.index])), 2.0 ** -(f + 1), f
        return (o.ref, o.ref), 0.0, None

    for ins in program.body:
        args = [info(a) for a in ins.args]
        op = ins.op
        e_round = 0.0
        fw = None
        fits = False
        if op in ("add", "sub", "twice", "neg", "fmin", "fmax"):
            if op == "twice":
                args = [args[0], args[0]]
            (a, ea, fa), (b, eb, fb) = (args[0], args[1]) if len(args) > 1 else (args[0], ((0.0, 0.0), 0.0, None))
            if op == "add" or op == "twice":
                iv = (a[0] + b[0], a[1] + b[1])
            elif op == "sub":
                iv = (a[0] - b[1], a[1] - b[0])
            elif op == "neg":
                iv = (-a[1], -a[0])
            elif op == "fmin":
                iv = (min(a[0], b[0]), min(a[1], b[1]))
            else:
                iv = (max(a[0], b[0]), max(a[1], b[1]))
            fc = frac_for(max(abs(iv[0]), abs(iv[1])))
            # in int32 at the result's own format when every operand fits it there (one rounding per operand
            # shifted right, none after): a 32-bit add on the part, where the int64 form takes a dozen instructions
            fits = all(_fits32(x, ex, fx, fc) for x, ex, fx in args)
            fw = fc if fits else work_frac(args, fc)
            # alignment of each operand to the work format, then the result to its own
            for (x, ex, fx) in args if op not in ("neg",) else args[:1]:
                if fx is None:
                    e_round += abs(x[0] - quantise(x[0], fw) * 2.0**-fw)
                elif fx > fw:
                    e_round += 2.0 ** -(fw + 1)
            if fw > fc:
                e_round += 2.0 ** -(fc + 1)
            e = (max(ea, eb) if op in ("fmin", "fmax") else ea + eb) + e_round
        elif op in ("mul", "sq"):
            (a, ea, fa) = args[0]
            (b, eb, fb) = args[1] if op == "mul" else args[0]
            iv = _mul_iv(a, b) if op == "mul" else ((0.0 if a[0] <= 0 <= a[1] else min(a[0] ** 2, a[1] ** 2)), max(a[0] ** 2, a[1] ** 2))
            fc = frac_for(max(abs(iv[0]), abs(iv[1])))
            A, B = max(abs(a[0]), abs(a[1])), max(abs(b[0]), abs(b[1]))
            for (x, fx), other in (((a, fa), B), ((b, fb), A)):
                if fx is None:  # a constant factor, quantised in its own format
                    eb_q = abs(x[0] - quantise(x[0], const_frac(x[0])) * 2.0 ** -const_frac(x[0]))
                    e_round += eb_q * other
            f_prod = (fa if fa is not None else const_frac(a[0])) + (fb if fb is not None else const_frac(b[0]))
            if 0 < f_prod - 32 < fc <= f_prod - 32 + WORD_LOSS:
                # a shift of exactly 32 keeps the product's high word (one add with carry rounds it) where another
                # takes two more instructions on a 32-bit part: worth up to WORD_LOSS bits of the result's precision
                fc = f_prod - 32
            if f_prod > fc:
                e_round += 2.0 ** -(fc + 1)
            e = A * eb + B * ea + ea * eb + e_round
        elif op in ("sin", "cos"):
            (a, ea, fa) = args[0]
            if fa is None:
                raise ValueError("fixed point: sin/cos of a constant should have been folded")
            iv = (-1.0, 1.0)
            fc = 30
            A = max(abs(a[0]), abs(a[1]))
            S = fa + 1
            C = 2.0 ** (32 + S - fa) / (2 * math.pi)
            c_err = abs(C - round(C))
            phase_err = 2 * math.pi * (A * 2.0**fa * c_err / 2.0**S + 1.0) / 2.0**32  # the factor's rounding, the truncation
            e = ea + phase_err + lut_error(lut_bits)
        elif op == "fabs":
            (a, ea, fa) = args[0]
            iv = (0.0 if a[0] <= 0 <= a[1] else min(abs(a[0]), abs(a[1])), max(abs(a[0]), abs(a[1])))
            fc = frac_for(iv[1])
            e = ea + (2.0 ** -(fc + 1) if (fa or 0) > fc else 0.0)
        elif op == "sign":
            (a, ea, fa) = args[0]
            iv, fc, e = (-1.0, 1.0), 30, 0.0
            disc.append((ins.out, ea))
        else:
            raise ValueError(f"fixed point: the operation {op!r} has no fixed-point form yet")
        narrow.append(fw is not None and fits)
        ranges.append((float(iv[0]), float(iv[1])))
        frac.append(fc)
        err.append(float(e))
        work.append(fw)
    output_frac, output_error = {}, {}
    for name, size in program.outputs:
        ws = [(i, o) for n, i, o in program.writes if n == name]
        fs = [info(o)[2] if o.kind != "const" else frac_for(abs(o.ref)) for _, o in ws]
        # the estimates' update is stored back into the state, in the estimates' own format
        output_frac[name] = input_frac["theta"] if name == "theta_next" else min(f for f in fs if f is not None)
        vec = np.zeros(size)
        for (i, o), f in zip(ws, fs):
            _, e, fx = info(o)
            vec[i] = e + (2.0 ** -(output_frac[name] + 1) if fx is None or fx > output_frac[name] else 0.0)
        output_error[name] = vec
    return Plan(program, input_frac, output_frac, ranges, frac, err, work, output_error, disc, lut_bits, env, narrow)


def work_frac(args, fc: int) -> int:
    """The int64 format an addition or comparison aligns its operands in: two bits below the result's,
    not finer than its finest operand, and coarse enough that the sum cannot overflow int64."""
    fs = [f for _, _, f in args if f is not None]
    fw = min(max(fs + [fc]), fc + 2)
    total = sum(max(abs(x[0]), abs(x[1])) for x, _, _ in args) + 1.0
    # an operand shifted left by at most 30 bits stays below 2^61 even when saturated
    return min(fw, 61 - math.ceil(math.log2(total)), min(fs, default=fw) + 30)


class FixedPrinter:
    """C99 statements of a Plan: int32 values, int64 intermediates, rounding shifts, saturating stores.

    `P` is the symbol prefix; the helpers (`helpers`) are static functions of the
    generated file; every store passes the state's saturation flag.
    """

    def __init__(self, plan: Plan, prefix: str, names: dict[str, str]) -> None:
        self.plan, self.P, self.names = plan, prefix, names
        self.counts = dict.fromkeys(FIXED_KINDS, 0)
        self.used: set[str] = set()  # helpers the statements call (only those are emitted)

    def _ref(self, o: Operand) -> tuple[str, int]:
        if o.kind == "t":
            return f"t{o.ref}", self.plan.frac[o.ref]
        return f"{o.ref}_in{o.index}", self.plan.input_frac[o.ref]  # the input clamped to the envelope (`clamps`)

    def clamps(self) -> list[str]:
        """Each input element the step reads, clamped to its envelope in its Q format: what the range analysis
        assumes, so that it holds for every call (the flag says when an input lay outside)."""
        used = {(o.ref, o.index) for ins in self.plan.program.body for o in ins.args if o.kind == "in"}
        used |= {(o.ref, o.index) for _, _, o in self.plan.program.writes if o.kind == "in"}
        out = []
        for name, size in self.plan.program.inputs:
            lo, hi = self.plan.envelope[name]
            f = self.plan.input_frac[name]
            for i in range(size):
                if (name, i) in used:
                    self.counts["sat"] += 1
                    self.counts["cmp"] += 2
                    self.used.add("clamp")
                    out.append(f"const int32_t {name}_in{i} = {self.P}_clamp({self.names[name]}[{i}], "
                               f"INT32_C({quantise(float(lo[i]), f)}), INT32_C({quantise(float(hi[i]), f)}), &s->saturation);")
        return out

    def aligned(self, o: Operand, to: int, bits: int = 64) -> str:
        """An int64 (or, with bits=32, an int32: `analyse` checked that it fits) expression of the operand in `to`
        fractional bits."""
        if o.kind == "const":
            return f"INT{bits}_C({quantise(o.ref, to)})"
        x, f = self._ref(o)
        if to == f:
            return f"(int64_t){x}" if bits == 64 else x
        self.counts["shift"] += 1
        if to > f:
            return f"(int64_t){x} * INT64_C({2 ** (to - f)})" if bits == 64 else f"({x} * INT32_C({2 ** (to - f)}))"
        self.counts["add"] += 1  # the rounding bias
        if bits == 64:
            self.used.add("rs")
            return f"{self.P}_rs((int64_t){x}, {f - to})"
        self.used.add("rs32")
        return f"{self.P}_rs32({x}, {f - to}u)"

    def store(self, expr: str, f: int, fc: int, proved: bool = False) -> str:
        """The int64 expression `expr` (f fractional bits) as an int32 with fc: saturated unless `proved` in range."""
        if proved:
            if f > fc:
                self.counts["shift"] += 1
                self.counts["add"] += 1
                self.used.add("rs")
                return f"(int32_t){self.P}_rs({expr}, {f - fc})"
            if f < fc:
                self.counts["shift"] += 1
                return f"(int32_t)(({expr}) * INT64_C({2 ** (fc - f)}))"
            return f"(int32_t)({expr})"
        self.counts["sat"] += 1
        if f > fc:
            self.counts["shift"] += 1
            self.counts["add"] += 1
            self.used |= {"sat", "rs"}
            return f"{self.P}_sat({self.P}_rs({expr}, {f - fc}), &s->saturation)"
        if f < fc:
            self.counts["shift"] += 1
            self.used.add("shl")
            return f"{self.P}_shl({expr}, {fc - f}, &s->saturation)"
        self.used.add("sat")
        return f"{self.P}_sat({expr}, &s->saturation)"

    def expression(self, ins) -> str:
        plan, op = self.plan, ins.op
        fc = plan.frac[ins.out]
        a = ins.args
        ok = plan.proved(ins.out)
        if op in ("add", "sub", "twice", "fmin", "fmax", "neg"):
            args = [a[0], a[0]] if op == "twice" else list(a)
            fw = plan.work[ins.out]
            narrow = plan.narrow[ins.out] and ok  # every operand fits int32 at fc (`analyse`), and so does the result
            xs = [self.aligned(x, fw, 32 if narrow else 64) for x in args]
            if op == "neg":
                self.counts["add"] += 1
                return self.store(f"-({xs[0]})", fw, fc, ok)
            if op in ("fmin", "fmax"):
                self.counts["cmp"] += 1
                rel = "<" if op == "fmin" else ">"
                return self.store(f"((({xs[0]}) {rel} ({xs[1]})) ? ({xs[0]}) : ({xs[1]}))", fw, fc, ok)
            self.counts["add"] += 1
            return self.store(f"{xs[0]} {'-' if op == 'sub' else '+'} {xs[1]}", fw, fc, ok)
        if op in ("mul", "sq"):
            args = [a[0], a[0]] if op == "sq" else list(a)
            parts, f = [], 0
            for x in args:
                if x.kind == "const":
                    k = const_frac(x.ref)
                    parts.append(f"INT64_C({quantise(x.ref, k)})")
                    f += k
                else:
                    name, fx = self._ref(x)
                    parts.append(f"(int64_t){name}")
                    f += fx
            self.counts["mul"] += 1
            return self.store(" * ".join(parts), f, fc, ok)
        if op in ("sin", "cos"):
            x, fa = self._ref(a[0])
            c = round(2.0**33 / (2 * math.pi))
            self.counts["mul"] += 2  # the phase, and the interpolation
            self.counts["shift"] += 3
            self.counts["add"] += 3
            self.counts["lut"] += 1
            self.used |= {"sin", "rs"}
            quarter = " + UINT32_C(1073741824)" if op == "cos" else ""
            return self.store(f"(int64_t){self.P}_sin((uint32_t)(((int64_t){x} * INT64_C({c})) >> {fa + 1}){quarter})", 30, fc, ok)
        if op == "fabs":
            x, fa = self._ref(a[0])
            self.counts["cmp"] += 1
            return self.store(f"(((int64_t){x} < INT64_C(0)) ? -(int64_t){x} : (int64_t){x})", fa, fc, ok)
        if op == "sign":
            x, _ = self._ref(a[0])
            self.counts["cmp"] += 2
            self.used.add("sign")
            return f"{self.P}_sign({x})"
        raise ValueError(f"fixed point: the operation {op!r} has no fixed-point form yet")

    def body(self) -> list[str]:
        return self.clamps() + [f"const int32_t t{ins.out} = {self.expression(ins)};" for ins in self.plan.program.body]

    def writes(self, targets: dict[str, str]) -> list[str]:
        out = []
        for n, i, o in self.plan.program.writes:
            fo = self.plan.output_frac[n]
            if o.kind == "const":
                out.append(f"{targets[n]}[{i}] = INT32_C({quantise(o.ref, fo)});")
                continue
            x, f = self._ref(o)
            if o.kind == "t":
                ok = self.plan.proved(o.ref, fo)
            else:  # a clamped input: its envelope in the output's format
                lo, hi = self.plan.envelope[o.ref]
                ok = max(abs(float(lo[o.index])), abs(float(hi[o.index]))) * 2.0**fo + 1.0 <= 2.0**WORD - 1
            out.append(f"{targets[n]}[{i}] = {self.store(f'(int64_t){x}', f, fo, ok)};" if f != fo else f"{targets[n]}[{i}] = {x};")
        return out

    def helpers(self) -> list[str]:
        """The static helper functions and the sine table, as C lines."""
        P, B = self.P, self.plan.lut_bits
        parts = {
            # one return per function (MISRA C:2012 15.5)
            "sat": [
                f"static int32_t {P}_sat(int64_t x, uint32_t *flag)",
                "{",
                "    int32_t r;",
                "    if (x > INT64_C(2147483647)) {", "        *flag = 1u;", "        r = INT32_C(2147483647);",
                "    } else if (x < -INT64_C(2147483647)) {", "        *flag = 1u;", "        r = -INT32_C(2147483647);",
                "    } else {", "        r = (int32_t)x;", "    }",
                "    return r;",
                "}"],
            "rs": [
                "/* x / 2^k rounded to nearest (half up) */",
                f"static int64_t {P}_rs(int64_t x, int k)",
                "{",
                "    return (x + (INT64_C(1) << (k - 1))) >> k;",
                "}"],
            # offset by 2^31 into unsigned arithmetic: MISRA C:2012 10.1 forbids shifting a signed value; `analyse`
            # uses it only where x + 2^(k-1) < 2^31 (`_fits32`), so the sum cannot wrap
            "rs32": [
                "/* x / 2^k rounded to nearest (half up), in int32, for x + 2^(k-1) < 2^31 */",
                f"static int32_t {P}_rs32(int32_t x, uint32_t k)",
                "{",
                "    const uint32_t v = ((uint32_t)x + (UINT32_C(2147483648) + (UINT32_C(1) << (k - 1u)))) >> k;",
                "    const uint32_t off = UINT32_C(1) << (31u - k);",
                "    return (int32_t)v - (int32_t)off;",
                "}"],
            "shl": [
                "/* x * 2^k, saturated before it could overflow */",
                f"static int32_t {P}_shl(int64_t x, int k, uint32_t *flag)",
                "{",
                "    const int64_t lim = INT64_C(2147483647) >> k;",
                "    int32_t r;",
                "    if (x > lim) {", "        *flag = 1u;", "        r = INT32_C(2147483647);",
                "    } else if (x < -lim) {", "        *flag = 1u;", "        r = -INT32_C(2147483647);",
                "    } else {", "        r = (int32_t)(x * (INT64_C(1) << k));", "    }",
                "    return r;",
                "}"],
            "clamp": [
                "/* x within [lo, hi]; the flag set when it was not */",
                f"static int32_t {P}_clamp(int32_t x, int32_t lo, int32_t hi, uint32_t *flag)",
                "{",
                "    int32_t r = x;",
                "    if (x < lo) {", "        *flag = 1u;", "        r = lo;", "    }",
                "    if (x > hi) {", "        *flag = 1u;", "        r = hi;", "    }",
                "    return r;",
                "}"],
            # sign(x) in Q30 chosen by two comparisons, not computed from their ints (MISRA C:2012 10.4)
            "sign": [
                f"static int32_t {P}_sign(int32_t x)",
                "{",
                "    int32_t r = 0;",
                "    if (x > 0) {", "        r = INT32_C(1073741824);", "    }",
                "    if (x < 0) {", "        r = -INT32_C(1073741824);", "    }",
                "    return r;",
                "}"],
        }
        if "sin" in self.used:
            table = lut_table(B)
            rows = [", ".join(str(v) for v in table[i:i + 8]) + "," for i in range(0, len(table), 8)]
            parts["sin"] = [
                f"/* sin over one turn in Q30, {2 ** B + 1} entries: |interpolated - sin| <= {lut_error(B):.3g},",
                "   and sin of a phase (2^32 = one turn) in Q30, by linear interpolation in it */",
                f"static int32_t {P}_sin(uint32_t phase)",
                "{",
                f"    static const int32_t {P}_sin_table[{2 ** B + 1}] = {{",
                *[f"        {r}" for r in rows],
                "    };",
                f"    const uint32_t i = phase >> {32 - B};",
                f"    const int64_t f = (int64_t)(phase & UINT32_C({2 ** (32 - B) - 1}));",
                f"    const int64_t a = {P}_sin_table[i];",
                f"    const int64_t b = {P}_sin_table[i + 1u];",
                f"    return (int32_t)(a + {P}_rs((b - a) * f, {32 - B}));",
                "}"]
        # a preprocessor check, not an unused typedef (MISRA C:2012 2.3): the preprocessor computes in intmax_t
        # (C99 6.10.1), and GCC, Clang and Arm's compilers shift negative values arithmetically there as in code
        out = ["/* right shifts of negative values must be arithmetic (GCC, Clang and Arm's compilers do): checked here */",
               "#if (-2 >> 1) != -1", f"#error \"{P}.c needs arithmetic right shifts of negative values\"",
               "#endif"]
        for key in ("clamp", "sat", "rs", "rs32", "shl", "sign", "sin"):
            if key in self.used:
                out += [""] + parts[key]
        return out + [""]


FIXED_KINDS = ("add", "mul", "shift", "sat", "cmp", "lut")
