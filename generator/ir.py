"""The one intermediate representation between the symbolic layer and C.

A controller step is a CasADi SX function of named vector inputs. After
common-subexpression elimination (`casadi.cse`) it is lowered to a typed,
straight-line list of single assignments: every instruction computes one new
temporary from operands that are earlier temporaries, input elements or
constants. The printers and the operation counter read only this.

A step over a large basis also has table stages, run before the straight-line
body: `Basis` (the basis functions by angle-sum recurrences over a table of
joint combinations) and `Product` (a constant sparse matrix times a vector:
alpha = K phi). Each fills a named array that later stages and the body read
as an input; printed as loops over constant tables, they keep the C (and its
compile time) proportional to the tables, not to an unrolled statement each.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

# CasADi opcode -> (IR op, operation kind counted per step)
_OPS = {
    ca.OP_ADD: ("add", "add"), ca.OP_SUB: ("sub", "add"), ca.OP_NEG: ("neg", "add"), ca.OP_TWICE: ("twice", "add"),
    ca.OP_MUL: ("mul", "mul"), ca.OP_SQ: ("sq", "mul"), ca.OP_DIV: ("div", "div"), ca.OP_INV: ("inv", "div"),
    ca.OP_SQRT: ("sqrt", "sqrt"), ca.OP_SIN: ("sin", "sin"), ca.OP_COS: ("cos", "cos"),
    ca.OP_TAN: ("tan", "call"), ca.OP_EXP: ("exp", "call"), ca.OP_LOG: ("log", "call"), ca.OP_POW: ("pow", "call"),
    ca.OP_CONSTPOW: ("pow", "call"), ca.OP_ATAN2: ("atan2", "call"), ca.OP_ATAN: ("atan", "call"),
    ca.OP_FABS: ("fabs", "cmp"), ca.OP_SIGN: ("sign", "cmp"), ca.OP_FMIN: ("fmin", "cmp"), ca.OP_FMAX: ("fmax", "cmp"),
    ca.OP_LT: ("lt", "cmp"), ca.OP_LE: ("le", "cmp"), ca.OP_EQ: ("eq", "cmp"), ca.OP_NE: ("ne", "cmp"),
    ca.OP_NOT: ("not", "cmp"), ca.OP_IF_ELSE_ZERO: ("if_else_zero", "cmp"),
}
KINDS = ("add", "mul", "div", "sqrt", "sin", "cos", "call", "cmp")
# a sign is printed as P_sign(x), two comparisons that both run (printer._sign, FixedPrinter)
_COUNT = {"sign": 2}
# Approximate cycles per operation on a Cortex-M4F (single precision; newlib's sinf/cosf
# and other libm calls are tens of cycles): what the choice between candidates weighs.
CYCLES = {"add": 1, "mul": 1, "div": 14, "sqrt": 14, "sin": 40, "cos": 40, "call": 60, "cmp": 2}


@dataclass(frozen=True)
class Operand:
    """A temporary ("t", id), an input element ("in", name, index) or a constant ("const", value)."""

    kind: str
    ref: object
    index: int = 0


@dataclass(frozen=True)
class Instr:
    out: int  # the temporary it defines
    op: str
    args: tuple[Operand, ...]


@dataclass(frozen=True)
class Basis:
    """A table stage: cos and sin of integer joint combinations by angle sums, then the basis functions.

    Node 0 is the zero combination (cos 1, sin 0); node k > 0 is node parent[k] plus one unit of a
    joint: step[k] indexes the joints' (cos, sin) pairs, the first len(joints) for +1 unit and the
    next len(joints) (the sine negated) for -1. The array `name` holds cos, sin of node k at 2k, 2k + 1,
    then one entry per monomial (trig entry, powers of the joints): that entry times prod q_j^power_j.
    """

    name: str
    angles: str  # the input vector of joint angles
    joints: tuple[int, ...]  # the joints whose cos and sin the nodes use
    parent: tuple[int, ...]  # per node; parent[0] = 0 is unused
    step: tuple[int, ...]
    monomials: tuple[tuple[int, tuple[int, ...]], ...] = ()

    @property
    def size(self) -> int:
        return 2 * len(self.parent) + len(self.monomials)

    def ops(self) -> dict[str, int]:
        J, N = len(self.joints), len(self.parent) - 1
        return {"cos": J, "sin": J, "add": J + 2 * N,  # the negated sines, then c = cp cj - sp sj, s = sp cj + cp sj
                "mul": 4 * N + sum(sum(p) for _, p in self.monomials)}


@dataclass(frozen=True)
class Product:
    """A table stage: out[r] = sum of value[i] source[col[i]] over start[r] <= i < start[r + 1] (no empty row)."""

    name: str
    source: str
    start: tuple[int, ...]
    col: tuple[int, ...]
    value: tuple[float, ...]

    @property
    def size(self) -> int:
        return len(self.start) - 1

    def ops(self) -> dict[str, int]:
        return {"mul": len(self.value), "add": len(self.value) - self.size}


@dataclass(frozen=True)
class Program:
    name: str
    inputs: tuple[tuple[str, int], ...]  # (name, size): the step's arguments
    outputs: tuple[tuple[str, int], ...]
    body: tuple[Instr, ...]
    writes: tuple[tuple[str, int, Operand], ...]  # output name, index, value
    stages: tuple[Basis | Product, ...] = ()  # run before the body, which reads their arrays as inputs

    def ops(self) -> dict[str, int]:
        """Operations per evaluation by kind (KINDS) and their total."""
        out = dict.fromkeys(KINDS, 0)
        for stage in self.stages:
            for k, v in stage.ops().items():
                out[k] += v
        for ins in self.body:
            out[_KIND[ins.op]] += _COUNT.get(ins.op, 1)
        out["total"] = sum(out[k] for k in KINDS)
        return out

    def cycles(self) -> int:
        """The operations weighted by CYCLES: an estimate of the step's cost on a Cortex-M4F."""
        ops = self.ops()
        return sum(CYCLES[k] * ops[k] for k in KINDS)


_KIND = {op: kind for op, kind in _OPS.values()}


def lower(name: str, inputs: list[tuple[str, ca.SX]], outputs: list[tuple[str, ca.SX]],
          stages: tuple[Basis | Product, ...] = ()) -> Program:
    """CSE the outputs and lower the SX function to a Program (dense vectors; structural zeros become 0).

    An input named like a stage is that stage's array, not an argument of the step."""
    outs = [ca.cse(ca.densify(e)) for _, e in outputs]
    f = ca.Function(name, [e for _, e in inputs], outs)
    in_names = [n for n, _ in inputs]
    out_names = [n for n, _ in outputs]
    work: dict[int, Operand] = {}
    body: list[Instr] = []
    writes: dict[tuple[str, int], Operand] = {}
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        ins, res = f.instruction_input(k), f.instruction_output(k)
        if op == ca.OP_INPUT:
            work[res[0]] = Operand("in", in_names[ins[0]], ins[1])
        elif op == ca.OP_CONST:
            work[res[0]] = Operand("const", float(f.instruction_constant(k)))
        elif op == ca.OP_OUTPUT:
            writes[(out_names[res[0]], res[1])] = work[ins[0]]
        elif op == ca.OP_ASSIGN:
            work[res[0]] = work[ins[0]]
        elif op in _OPS:
            t = len(body)
            body.append(Instr(t, _OPS[op][0], tuple(work[i] for i in ins)))
            work[res[0]] = Operand("t", t)
        else:
            raise NotImplementedError(f"ir: CasADi operation {op} in {name} has no C form")
    sizes_out = tuple((n, int(e.numel())) for n, e in outputs)
    full = []
    for n, size in sizes_out:
        for i in range(size):
            full.append((n, i, writes.get((n, i), Operand("const", 0.0))))
    local = {st.name for st in stages}
    args = tuple((n, int(e.numel())) for n, e in inputs if n not in local)
    return Program(name, args, sizes_out, tuple(body), tuple(full), tuple(stages))


def run_stage(stage: Basis | Product, values: dict, sin=None, cos=None) -> list[float]:
    """One table stage in Python (double), in the order of operations of its C loop (sin, cos: as `evaluate`)."""
    import math

    sin, cos = sin or math.sin, cos or math.cos

    if isinstance(stage, Product):
        src = values[stage.source]
        out = []
        for r in range(stage.size):
            lo, hi = stage.start[r], stage.start[r + 1]
            acc = stage.value[lo] * src[stage.col[lo]]
            for i in range(lo + 1, hi):
                acc = acc + stage.value[i] * src[stage.col[i]]
            out.append(acc)
        return out
    q = values[stage.angles]
    jc = [cos(float(q[j])) for j in stage.joints]
    js = [sin(float(q[j])) for j in stage.joints]
    jc, js = jc + jc, js + [-v for v in js]
    phi = [1.0, 0.0]
    for k in range(1, len(stage.parent)):
        cp, sp = phi[2 * stage.parent[k]], phi[2 * stage.parent[k] + 1]
        cj, sj = jc[stage.step[k]], js[stage.step[k]]
        phi += [cp * cj - sp * sj, sp * cj + cp * sj]
    for entry, powers in stage.monomials:
        v = phi[entry]
        for j, pw in enumerate(powers):
            for _ in range(pw):
                v = v * float(q[j])
        phi.append(v)
    return phi


def evaluate(program: Program, values: dict[str, list[float]], temps: bool = False, sin=None, cos=None):
    """Run a Program in Python (double), for checking the printers against the IR.

    sin, cos: what computes them (default math's; `printer.table_trig` for a step printed with the sine table).
    Returns the outputs {name: list}, and with temps=True also every temporary's value (a list)."""
    import math

    sin, cos = sin or math.sin, cos or math.cos
    t: list[float] = []
    values = dict(values)
    for stage in program.stages:
        values[stage.name] = run_stage(stage, values, sin, cos)

    def val(o: Operand) -> float:
        if o.kind == "t":
            return t[o.ref]
        if o.kind == "in":
            return float(values[o.ref][o.index])
        return o.ref

    fns = {
        "add": lambda a, b: a + b, "sub": lambda a, b: a - b, "neg": lambda a: -a, "twice": lambda a: a + a,
        "mul": lambda a, b: a * b, "sq": lambda a: a * a, "div": lambda a, b: a / b, "inv": lambda a: 1.0 / a,
        "sqrt": math.sqrt, "sin": sin, "cos": cos, "tan": math.tan, "exp": math.exp, "log": math.log,
        "pow": math.pow, "atan2": math.atan2, "atan": math.atan, "fabs": abs,
        "sign": lambda a: (a > 0) - (a < 0), "fmin": min, "fmax": max, "lt": lambda a, b: float(a < b),
        "le": lambda a, b: float(a <= b), "eq": lambda a, b: float(a == b), "ne": lambda a, b: float(a != b),
        "not": lambda a: float(not a), "if_else_zero": lambda c, x: x if c else 0.0,
    }
    for ins in program.body:
        t.append(float(fns[ins.op](*(val(a) for a in ins.args))))
    out = {n: [0.0] * size for n, size in program.outputs}
    for n, i, o in program.writes:
        out[n][i] = val(o)
    return (out, t) if temps else out
