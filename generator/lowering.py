"""The lowering: a control law's step, as SX expressions in candidate forms, to the IR.

Each law of `generator.control` gives its step (`symbolic`, a `control.symbolic.SymbolicStep`):
Eqs. 16 and 21/25 for the exact model, Eqs. 34 and 46/49 for the simplified one. The
lowering knows no law: it lowers the law's candidates and, for a basis expansion, builds
each of the expansion's forms. Candidates:
- the model terms D a + C v + B qd + G of the exact law from the Lagrange-Euler
  expressions, from Newton-Euler recursions (D x by recursion, C v from the
  Christoffel symbols by automatic differentiation of them: the same C), or from
  the basis expansion (alpha = K phi, then Eq. 1's multipliers);
- the basis functions by direct cos/sin of each joint combination, or from sin/cos
  of the single joints by angle-sum recurrences (cos(A + B) = cA cB - sA sB, ...);
- above TABLE nonzero coefficients, the basis form as table stages instead (`ir.Basis`,
  `ir.Product`): the recurrences and alpha = K phi as loops over constant tables.
Each candidate is lowered and counted; the cheapest in estimated cycles (`ir.CYCLES`) is emitted.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from . import ir
from .control import ExactLaw
from .control.factory import integrated
from .control.symbolic import Expansion, Symbols, basis_model, combinations, multiplied, symbols

# Nonzero coefficients of K over the used functions above which the basis form is built as table
# stages: unrolled, each is a statement of C, and a step of 10^5 statements takes gcc minutes
# (the Panda's 360762-statement step at the demo's zeta: 4.5 min at -O2, > 15 min under the
# sanitizers), while the tables compile in seconds. Below it the straight line is cheaper: CSE.
TABLE = 20000
TABLES = ("auto", "always", "never")


@dataclass
class Built:
    """A lowered step and what the C header and the report say about it."""

    program: ir.Program
    form: str  # the candidate emitted
    candidates: dict[str, dict] = field(default_factory=dict)  # form -> ops
    state_size: int = 0
    state_init: np.ndarray = field(default_factory=lambda: np.zeros(0))


def _forms(K: np.ndarray, used: list[int], tables: str) -> tuple[str, ...]:
    """The basis-form candidates for the coefficients K over the used functions (see TABLE)."""
    if tables not in TABLES:
        raise ValueError(f"build: tables = {tables!r}: expected one of {', '.join(TABLES)}")
    big = int(np.count_nonzero(K[:, used])) > TABLE
    return ("table",) if tables == "always" or (tables == "auto" and big) else ("direct", "recurrence")


def _table_stages(m, K: np.ndarray, used: list[int]) -> tuple[tuple[ir.Basis, ir.Product], list[ca.SX], ca.SX]:
    """The table stages of alpha = K phi over the used functions, the coefficients as SX (the product's
    array, or 0 for a row without a used function) and that array's symbol."""
    terms = [m.decomposition.terms[l] for l in used]
    node, parent, joint, unit = combinations([t.freq for t in terms], m.n)
    joints = sorted(set(joint[1:]))
    where = {j: i for i, j in enumerate(joints)}
    step = [0] + [where[j] + (0 if u > 0 else len(joints)) for j, u in zip(joint[1:], unit[1:])]
    trig = [2 * k + (t.trig == "sin") for t, k in zip(terms, node)]
    entry, monomials = np.empty(len(used), dtype=int), []  # each used function's place in the array
    for i, (t, e) in enumerate(zip(terms, trig)):
        if any(t.powers):
            entry[i] = 2 * len(parent) + len(monomials)
            monomials.append((e, tuple(int(p) for p in t.powers)))
        else:
            entry[i] = e
    Ku = K[:, used]
    start, col, value, rows = [0], [], [], []
    for r in range(K.shape[0]):
        nz = np.flatnonzero(Ku[r])
        if nz.size:
            order = nz[np.argsort(entry[nz], kind="stable")]  # in the array's order: the loads run forward
            rows.append(r)
            col += entry[order].tolist()
            value += Ku[r, order].tolist()
            start.append(len(col))
    basis = ir.Basis("phi", "q", tuple(joints), tuple(parent), tuple(step), tuple(monomials))
    product = ir.Product("alpha", "phi", tuple(start), tuple(col), tuple(value))
    sym = ca.SX.sym("alpha", len(rows))
    alpha = [ca.SX(0)] * K.shape[0]
    for k, r in enumerate(rows):
        alpha[r] = sym[k]
    return (basis, product), alpha, sym


def _basis_candidates(name: str, exp: Expansion, ins, x: Symbols, rest: ca.SX, tables: str,
                      extra: list | None = None, size: int = 0, init: np.ndarray | None = None) -> dict:
    """The expansion's forms of D a + C v + B qd + G, plus rest (the law's other terms), lowered; extra: the
    outputs after tau (a state's update), with the state's size and initial value."""
    m, K, used = exp.model, exp.K, list(exp.used)
    extra = list(extra or [])
    init = np.zeros(0) if init is None else init
    out = {}
    for form in _forms(K, used, tables):
        if form == "table":
            stages, alpha, sym = _table_stages(m, K, used)
            tau = multiplied(m.indices, m.n, alpha, x.qd, x.v, x.a) + ca.DM(m.B) @ x.qd + rest
            out["basis-table"] = (ir.lower(name, ins + [("alpha", sym)], [("tau", tau)] + extra, stages), size, init)
        else:
            tau = basis_model(m, K, used, x.q, x.qd, x.a, x.v, form == "recurrence") + rest
            out["basis-" + form] = (ir.lower(name, ins, [("tau", tau)] + extra), size, init)
    return out


def _best(cands: dict[str, tuple[ir.Program, int, np.ndarray]]) -> Built:
    """The candidate with the fewest estimated cycles (ir.CYCLES); ties to the fewest operations, then the name."""
    counted = {name: dict(prog.ops(), cycles=prog.cycles()) for name, (prog, _, _) in cands.items()}
    form = min(counted, key=lambda k: (counted[k]["cycles"], counted[k]["total"], k))
    prog, size, init = cands[form]
    return Built(prog, form, counted, size, init)


def build(law, name: str = "step", tables: str = "auto") -> Built:
    """Lower a law of generator.control (any object with `n`, `gains` and `symbolic`) to the cheapest of its
    candidate forms: those its `SymbolicStep` names, and for a basis expansion each of the forms of `_forms`.

    tables: "auto" builds the basis form as table stages above TABLE nonzero coefficients,
    "always" or "never" regardless (the adaptive laws' regressors are always straight-line)."""
    if not callable(getattr(law, "symbolic", None)):
        raise TypeError(f"build: {type(law).__name__} is not a control law (it has no symbolic step)")
    x = symbols(law.n, law.gains.P12)
    step = law.symbolic(x)
    ins = x.inputs + step.inputs
    cands = {form: (ir.lower(name, ins, outs), step.state_size, step.state_init) for form, outs in step.candidates.items()}
    if step.expansion is not None:
        cands.update(_basis_candidates(name, step.expansion, ins, step.symbols or x, step.rest, tables, step.extra,
                                       step.state_size, step.state_init))
    return _best(cands)


def cheapest_exact(m, gains, tables: str = "auto") -> tuple[ExactLaw, Built]:
    """The exact law (Eq. 16) in whichever C factorisation lowers to fewer estimated cycles."""
    best = None
    for coriolis in ("christoffel", "slotine-li"):
        law = integrated(ExactLaw(m, gains, coriolis), gains)  # with the gains' integral action, as make_law builds it
        b = build(law, tables=tables)
        key = (b.candidates[b.form]["cycles"], b.candidates[b.form]["total"])
        if best is None or key < best[0]:
            best = (key, law, b)
    return best[1], best[2]
