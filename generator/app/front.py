"""The pruned controllers of a grid of thresholds, their Pareto front, and the pick for a budget.

`candidates` builds the controllers of a grid of thresholds (`generator.prune`) and counts each
with the code generator's own counter (the objective); `front` is their Pareto front against
the certified torque-error bound; `pick` answers a budget (`zetagen generate --budget/--max-ops`,
`zetagen pareto`). It sits above the lowering, which it runs to count.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import bounds as eqs
from ..control.factory import INITIAL_ERROR
from ..model import ExactModel
from ..progress import task
from ..prune import Motion, motion, prune, significance, torque_bound


# fractions of each joint's peak torque: from nearly the whole model dropped to nearly nothing
THRESHOLDS = (0.5, 0.3, 0.2, 0.1, 0.05, 0.03, 0.02, 0.01, 0.007, 0.005, 0.003, 0.002, 0.0015, 0.001, 7e-4, 5e-4, 3e-4, 2e-4,
              1e-4, 3e-5, 1e-5)
RHO_FORMS = ("state", "constant")


@dataclass
class Candidate:
    """One pruned controller: the model, the law on it, its real operation count and its certified bound."""

    threshold: float | None  # None: the paper's plain selection (no pruning)
    rho: str  # "state" (Eq. 34's braces) or "constant" (their bound along the motion)
    zeta: int
    law: object  # a SimplifiedLaw (or SimplifiedAdaptiveLaw)
    form: str  # the candidate form `lowering.build` emitted
    ops: dict  # by kind, with "total" and "cycles"
    torque_bound: np.ndarray  # (n,) certified |tau_model - tau| along the motion (Eq. 10 tube), N m / N
    relative_bound: float  # max_i torque_bound_i / peak_i
    terms: int
    rms: float | None = None  # closed-loop RMS |q_e| from the initial error set (rad), when simulated
    rms_from_rest: float | None = None  # the same from zero initial error
    chattering: float | None = None  # N m / s, total variation of tau per second from the initial error, when simulated

    def describe(self) -> str:
        what = f"pruned at {self.threshold:g} of peak torque" if self.threshold is not None else "the paper's selection"
        return (f"zeta {self.zeta}, {what}, {self.terms} terms, rho {self.rho}: {self.ops['total']} operations, "
                f"certified torque error <= {100 * self.relative_bound:.3g} % of peak")


def candidates(m: ExactModel, trajectory, gains, law: str = "robust", zeta: int | None = None, qe0: float = INITIAL_ERROR,
               qde0: float = 0.0, thresholds=THRESHOLDS, rho_forms=RHO_FORMS, boundary_layer: float | None = None,
               paper_zetas=(), per_coefficient: bool = False, say=None) -> tuple[Motion, list[Candidate]]:
    """Every pruned controller of the grid, counted by the code generator's own counter.

    For each threshold the paper's selection at `zeta` (default: p, every term; with
    per_coefficient, its per-coefficient variant) is
    pruned (`prune`), the law's bounds are computed on it (robust: Eq. 44 over the
    payload set; adaptive: the same, re-estimated), and the law is built in each
    rho form and lowered to the IR: its operation count is the objective. The
    torque-error bound is the nominal model's (Eq. 10 over the law's E_q from the
    initial errors qe0, qde0: `control.factory.error_set_for`, with Eq. 41's parameter
    term for the adaptive law). paper_zetas adds the paper's unpruned selections for comparison.
    """
    from ..control.factory import error_set_for, law_bounds, simplified_law, varied_max
    from ..lowering import build
    from ..simplify import simplify

    if law not in ("robust", "adaptive", "simplified"):
        raise ValueError(f"candidates: law = {law!r}: expected robust, adaptive or simplified")
    zeta = m.p if zeta is None else int(zeta)
    mo = motion(m, trajectory)
    q0 = trajectory.sample(0.0)[0]
    errors = error_set_for("robust" if law == "adaptive" else law, m, gains, q0, qe0, qde0)
    with task("pruning: the selection to prune and each term's significance"):
        base = simplify(m, zeta, trajectory, per_coefficient=per_coefficient)
        sig = significance(m, base.K, mo, errors)
    out: list[Candidate] = []
    varied = varied_max(base, errors) if law == "robust" else None

    def add(s, threshold, forms, errors):
        b = law_bounds(law, s, gains, errors, varied)
        tb = torque_bound(m, s.bounds["Dalpha"], mo)
        for rho in forms:
            rho_max = (eqs.rho_bound(b, gains.P12, m.robot.velocity_limits, mo.qd_hi, mo.qdd_hi, gains.integral,
                                     errors.radius) if rho == "constant" else None)
            lw = simplified_law(law, s, gains, b, boundary_layer, rho_max)
            lw.errors = errors
            built = build(lw)
            ops = dict(built.program.ops(), cycles=built.program.cycles())
            out.append(Candidate(threshold, rho, s.zeta, lw, built.form, ops, tb, float((tb / mo.peak).max()),
                                 int(np.count_nonzero(s.K))))
            if say:
                say(out[-1].describe())

    # the adaptive law's E_q carries Eq. 41's parameter term, which depends on the kept terms: each
    # candidate's own (as make_law builds it), its structure found first without a tube; the searches
    # are shared between candidates with the same E_q
    memos: dict = {}
    along: dict = {}
    with task("pruning candidates (thresholds, then the paper's ζ)", total=len(thresholds) + len(paper_zetas)) as t:
        for th in thresholds:
            es = errors
            if law == "adaptive":
                es = error_set_for(law, m, gains, q0, qe0, qde0, s=prune(base, float(th), sig, memo=along))
            add(prune(base, float(th), sig, es, memo=memos.setdefault(es.V_max, {})), float(th), rho_forms, es)
            t.advance()
        for z in paper_zetas:
            es = errors if law != "adaptive" else error_set_for(law, m, gains, q0, qe0, qde0, s=simplify(m, int(z), trajectory))
            add(eqs.attach(simplify(m, int(z), trajectory), errors=es), None, ("state",), es)
            t.advance()
    return mo, out


def front(cands: list[Candidate], key: str = "relative_bound") -> list[Candidate]:
    """The Pareto front of the candidates by (operations, key), cheapest first: each point has a
    strictly smaller `key` than every cheaper one, so more operations never give a larger bound."""
    pts = sorted((c for c in cands if getattr(c, key) is not None), key=lambda c: (c.ops["total"], getattr(c, key)))
    out, best = [], np.inf
    for c in pts:
        if getattr(c, key) < best:
            out.append(c)
            best = getattr(c, key)
    return out


def pick(cands: list[Candidate], peak: np.ndarray, budget: np.ndarray | None = None, max_ops: int | None = None) -> Candidate:
    """The cheapest candidate whose certified torque bound is within `budget` (n,) on every joint,
    or, with only max_ops, the one with the smallest bound within max_ops operations.

    Raises ValueError naming what the best candidate reaches when none qualifies.
    """
    pool = [c for c in cands if c.threshold is not None]
    if max_ops is not None:
        pool = [c for c in pool if c.ops["total"] <= max_ops]
        if not pool:
            raise ValueError(f"no pruned controller takes {max_ops} operations or fewer; the cheapest takes "
                             f"{min(c.ops['total'] for c in cands if c.threshold is not None)}")
    if budget is None:
        return min(pool, key=lambda c: (c.relative_bound, c.ops["total"]))
    budget = np.broadcast_to(np.asarray(budget, dtype=float), peak.shape)
    ok = [c for c in pool if np.all(c.torque_bound <= budget)]
    if not ok:
        best = min(pool, key=lambda c: float((c.torque_bound / budget).max()))
        worst = int(np.argmax(best.torque_bound / budget))
        raise ValueError(f"no pruned controller meets the budget: the closest bounds joint {worst + 1} by "
                         f"{best.torque_bound[worst]:.4g} against {budget[worst]:.4g} ({best.ops['total']} operations)")
    return min(ok, key=lambda c: (c.ops["total"], c.relative_bound))
