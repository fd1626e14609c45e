"""A control law's step as SX expressions, built in candidate forms and lowered to the IR.

The expressions are the same laws as `generator.control` (the numerical
reference): Eqs. 16 and 21/25 for the exact model, Eqs. 34 and 46/49 for the
simplified one. Candidates:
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
from .control import ExactAdaptiveLaw, ExactLaw, SimplifiedAdaptiveLaw, SimplifiedLaw
from .control.exact import model_terms
from .recursive import christoffel_terms, slotine_li_terms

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


def _monomial(t, q: ca.SX) -> ca.SX:
    mono = ca.SX(1)
    for j, pw in enumerate(t.powers):
        if pw:
            mono = mono * q[j] ** pw
    return mono


def _trig(terms, q: ca.SX, recurrence: bool) -> list[ca.SX]:
    """phi_l(q) for the given basis terms, directly or by angle-sum recurrences on the single joints."""
    n = q.shape[0]
    if not recurrence:
        out = []
        for t in terms:
            arg = sum((f * q[j] for j, f in enumerate(t.freq) if f), ca.SX(0))
            trig = ca.SX(1) if not any(t.freq) else (ca.sin(arg) if t.trig == "sin" else ca.cos(arg))
            out.append(_monomial(t, q) * trig)
        return out
    c1 = [ca.cos(q[j]) for j in range(n)]
    s1 = [ca.sin(q[j]) for j in range(n)]
    index, parent, joint, unit = _combinations([t.freq for t in terms], n)
    cs = [(ca.SX(1), ca.SX(0))]
    for k in range(1, len(parent)):
        c, s = cs[parent[k]]
        cj, sj = c1[joint[k]], unit[k] * s1[joint[k]]
        cs.append((c * cj - s * sj, s * cj + c * sj))
    return [_monomial(t, q) * cs[k][t.trig == "sin"] for t, k in zip(terms, index)]


def _combinations(freqs, n: int) -> tuple[list[int], list[int], list[int], list[int]]:
    """The tree of joint combinations that angle-sum recurrences walk to reach the frequencies freqs.

    Node 0 is the zero combination; node k > 0 is node parent[k] plus unit[k] (+1 or -1) of
    joint[k], the last joint with a nonzero entry (one unit is peeled from it). Parents come
    before their children. Returns each frequency's node, and parent, joint and unit per node.
    """
    node: dict[tuple[int, ...], int] = {tuple([0] * n): 0}
    parent, joint, unit = [0], [0], [0]

    def index(freq: tuple[int, ...]) -> int:
        if freq not in node:
            j = max(i for i, f in enumerate(freq) if f)
            u = 1 if freq[j] > 0 else -1
            rest = list(freq)
            rest[j] -= u
            p = index(tuple(rest))
            node[freq] = len(parent)
            parent.append(p)
            joint.append(j)
            unit.append(u)
        return node[freq]

    return [index(tuple(int(f) for f in freq)) for freq in freqs], parent, joint, unit


def _multiplied(indices, n: int, alpha: list[ca.SX], qd: ca.SX, v: ca.SX, a: ca.SX) -> ca.SX:
    """D_ a + C_ v + G_ from coefficient expressions: Eq. 1's multipliers times alpha."""
    return _multiplier_matrix(indices, n, qd, v, a) @ ca.vertcat(*alpha)


def _alpha(K: np.ndarray, phi: list[ca.SX]) -> list[ca.SX]:
    return [sum((float(K[r, l]) * phi[l] for l in np.flatnonzero(K[r])), ca.SX(0)) for r in range(K.shape[0])]


def _symbols(n: int):
    return tuple(ca.SX.sym(k, n) for k in ("q", "qd", "qr", "qdr", "qddr"))


def _tracking(g, q, qd, qr, qdr, qddr):
    P12 = ca.DM(g.P12)
    qe, qde = q - qr, qd - qdr
    return qe, qde, qde + P12 @ qe, qddr - P12 @ qde, qdr - P12 @ qe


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
    node, parent, joint, unit = _combinations([t.freq for t in terms], m.n)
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


def _basis_candidates(name: str, m, K: np.ndarray, used: list[int], ins, e, rest: ca.SX, tables: str) -> dict:
    """The basis-form candidates of D a + C v + B qd + G + rest (rest: the law's other terms), lowered."""
    q, qd = ins[0][1], ins[1][1]
    a, v = e[3], e[4]
    out = {}
    for form in _forms(K, used, tables):
        if form == "table":
            stages, alpha, sym = _table_stages(m, K, used)
            tau = _multiplied(m.indices, m.n, alpha, qd, v, a) + ca.DM(m.B) @ qd + rest
            out["basis-table"] = (ir.lower(name, ins + [("alpha", sym)], [("tau", tau)], stages), 0, np.zeros(0))
        else:
            tau = _basis_model(m, K, used, q, qd, a, v, form == "recurrence") + rest
            out["basis-" + form] = (ir.lower(name, ins, [("tau", tau)]), 0, np.zeros(0))
    return out


def _basis_model(m, K: np.ndarray, used: list[int], q, qd, a, v, recurrence: bool) -> ca.SX:
    terms = [m.decomposition.terms[l] for l in used]
    phi_used = _trig(terms, q, recurrence)
    phi = [ca.SX(0)] * m.p
    for l, e in zip(used, phi_used):
        phi[l] = e
    return _multiplied(m.indices, m.n, _alpha(K, phi), qd, v, a) + ca.DM(m.B) @ qd


def _robust(law: SimplifiedLaw, e, qd, qddr) -> ca.SX:
    qe, qde, s, _, _ = e
    g = law.gains
    sg = ca.sign(s) if law.boundary_layer is None else ca.fmin(ca.fmax(s / law.boundary_layer, -1), 1)
    if law.rho_max is not None:
        rho = ca.DM(law.rho_max)
    else:
        rho = ca.DM(law.dB + law.dC) @ ca.fabs(qd) + ca.DM(law.dG) + ca.DM(law.dD) @ (ca.fabs(qddr) + ca.DM(g.P12) @ ca.fabs(qde))
    out = -sg * rho
    if law.dc1 == "alternative":
        out -= sg * (ca.DM(law.dC) @ ca.fabs(s))
    return out


def _best(cands: dict[str, tuple[ir.Program, int, np.ndarray]]) -> Built:
    """The candidate with the fewest estimated cycles (ir.CYCLES); ties to the fewest operations, then the name."""
    counted = {name: dict(prog.ops(), cycles=prog.cycles()) for name, (prog, _, _) in cands.items()}
    form = min(counted, key=lambda k: (counted[k]["cycles"], counted[k]["total"], k))
    prog, size, init = cands[form]
    return Built(prog, form, counted, size, init)


def build(law, name: str = "step", tables: str = "auto") -> Built:
    """Lower a law object of generator.control to the cheapest of its candidate forms.

    tables: "auto" builds the basis form as table stages above TABLE nonzero coefficients,
    "always" or "never" regardless (the adaptive laws' regressors are always straight-line)."""
    g = law.gains
    n = law.n
    q, qd, qr, qdr, qddr = _symbols(n)
    e = _tracking(g, q, qd, qr, qdr, qddr)
    qe, qde, s, a, v = e
    feedback = -ca.DM(g.K) @ s + ca.DM(g.Pqq) @ qe
    ins = [("q", q), ("qd", qd), ("qr", qr), ("qdr", qdr), ("qddr", qddr)]
    cands: dict[str, tuple[ir.Program, int, np.ndarray]] = {}
    if isinstance(law, ExactLaw) and law.coriolis == "slotine-li":
        tau = slotine_li_terms(law.model.robot, law.model.B, q, qd, a, v) + feedback
        return _best({"slotine-li": (ir.lower(name, ins, [("tau", tau)]), 0, np.zeros(0))})
    if isinstance(law, ExactLaw):
        m = law.model
        expr, sq, sqd, sa, sv, _ = model_terms(m, m.theta)
        lag = ca.substitute([expr], [sq, sqd, sa, sv], [q, qd, a, v])[0]
        cands["lagrange"] = (ir.lower(name, ins, [("tau", lag + feedback)]), 0, np.zeros(0))
        rnea = christoffel_terms(m.robot, m.B, q, qd, a, v)
        cands["recursive"] = (ir.lower(name, ins, [("tau", rnea + feedback)]), 0, np.zeros(0))
        cands.update(_basis_candidates(name, m, m.K, list(range(m.p)), ins, e, feedback, tables))
        return _best(cands)
    if isinstance(law, ExactAdaptiveLaw):
        m = law.model
        expr, sq, sqd, sa, sv, theta = model_terms(m)
        th = ca.SX.sym("theta", len(law.theta0))
        psi = ca.substitute([ca.jacobian(expr, theta)], [sq, sqd, sa, sv], [q, qd, a, v])[0]
        tau = psi @ th + feedback
        nxt = th - g.dt * (ca.DM(law.Ptheta_inv) @ (psi.T @ s))  # Eq. 25 at the controller rate
        prog = ir.lower(name, ins + [("theta", th)], [("tau", tau), ("theta_next", nxt)])
        return _best({"lagrange-regressor": (prog, len(law.theta0), law.initial_state())})
    if isinstance(law, SimplifiedAdaptiveLaw):
        m = law.simplified.model
        th = ca.SX.sym("theta", len(law.pattern) + len(law.friction))
        for rec in (False, True):
            phi = _trig([m.decomposition.terms[l] for l in law._used], q, rec)
            U = _multiplier_matrix(m.indices, n, qd, v, a)
            cols = [U[:, r] * phi[c] for r, c in zip(law._rows, law._cols)]
            cols += [ca.SX.eye(n)[:, i] * qd[j] for i, j in law.friction]
            psi = ca.horzcat(*cols)
            tau = psi @ th - ca.DM(law._gain) @ s + ca.DM(g.Pqq) @ qe + _robust(law, e, qd, qddr)
            nxt = th - g.dt * (ca.DM(law.Ptheta_inv) @ (psi.T @ s))  # Eq. 49
            prog = ir.lower(name, ins + [("theta", th)], [("tau", tau), ("theta_next", nxt)])
            cands["basis-" + ("recurrence" if rec else "direct")] = (prog, th.numel(), law.initial_state())
        return _best(cands)
    if isinstance(law, SimplifiedLaw):
        sm = law.simplified
        m = sm.model
        rest = -ca.DM(law._gain) @ s + ca.DM(g.Pqq) @ qe + _robust(law, e, qd, qddr)
        return _best(_basis_candidates(name, m, sm.K, sm.used_functions(), ins, e, rest, tables))
    raise TypeError(f"build: {type(law).__name__} is not a control law")


def cheapest_exact(m, gains, tables: str = "auto") -> tuple[ExactLaw, Built]:
    """The exact law (Eq. 16) in whichever C factorisation lowers to fewer estimated cycles."""
    best = None
    for coriolis in ("christoffel", "slotine-li"):
        law = ExactLaw(m, gains, coriolis)
        b = build(law, tables=tables)
        key = (b.candidates[b.form]["cycles"], b.candidates[b.form]["total"])
        if best is None or key < best[0]:
            best = (key, law, b)
    return best[1], best[2]


def _multiplier_matrix(indices, n: int, qd, v, a) -> ca.SX:
    """U (n, r) with D_ a + C_ v + G_ = U alpha (the SX twin of control.common.Multipliers)."""
    U = ca.SX.zeros(n, len(indices))
    for m, (kind, idx) in enumerate(indices):
        if kind == "d":
            i, j = idx
            U[i, m] += a[j]
            if i != j:
                U[j, m] += a[i]
        elif kind == "h":
            i, j, k = idx
            U[i, m] += v[j] * qd[k] + (v[k] * qd[j] if j != k else 0)
        else:
            U[idx[0], m] += 1
    return U
