"""A law's step as CasADi expressions: the symbols every law reads, and the pieces laws build from.

Each law (`generator.control`) gives its step as a `SymbolicStep` over the `Symbols` of one
controller call; the lowering (`generator.lowering`) turns it into the IR without knowing
which law it is. The pieces here are the ones several laws share: the tracking errors, the
basis functions phi_l(q) (directly or by angle-sum recurrences), and Eq. 1's multipliers
of the coefficients (`generator.multipliers`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..multipliers import multiplier_matrix


@dataclass(frozen=True)
class Symbols:
    """The inputs of one step, (n,) SX each, and the tracking errors of Eq. 12 built from them:
    q_e = q - q_r, qd_e, the sliding vector s = qd_e + P_12 q_e, a = qdd_r - P_12 qd_e, v = qd_r - P_12 q_e."""

    q: ca.SX
    qd: ca.SX
    qr: ca.SX
    qdr: ca.SX
    qddr: ca.SX
    qe: ca.SX
    qde: ca.SX
    s: ca.SX
    a: ca.SX
    v: ca.SX

    @property
    def inputs(self) -> list[tuple[str, ca.SX]]:
        """The step's arguments in the C signature's order."""
        return [("q", self.q), ("qd", self.qd), ("qr", self.qr), ("qdr", self.qdr), ("qddr", self.qddr)]


def symbols(n: int, P12: np.ndarray) -> Symbols:
    """The symbols of a step of an n-joint law with the gain P_12 (n, n)."""
    q, qd, qr, qdr, qddr = (ca.SX.sym(k, n) for k in ("q", "qd", "qr", "qdr", "qddr"))
    P = ca.DM(P12)
    qe, qde = q - qr, qd - qdr
    return Symbols(q, qd, qr, qdr, qddr, qe, qde, qde + P @ qe, qddr - P @ qde, qdr - P @ qe)


@dataclass(frozen=True)
class Expansion:
    """The model terms D_ a + C_ v + B qd + G_ as the basis expansion alpha = K phi (Eq. 1's form): the
    coefficients K (r, p) of `model` over the basis functions `used`. The lowering builds it in each of its
    forms (direct, recurrences, table stages) and adds the law's other terms."""

    model: object  # ExactModel
    K: np.ndarray
    used: tuple[int, ...]


@dataclass
class SymbolicStep:
    """What the lowering needs of a law: its step in candidate forms.

    candidates: form name -> outputs [(name, SX)], "tau" first (and "theta_next" for a law with state);
    expansion, rest: more candidates, tau = the expansion's forms + rest (the law's other terms);
    inputs: the arguments after the Symbols' (the state, e.g. ("theta", SX)); state_size and
    state_init: the state the C keeps (its size and initial value: theta_hat(0), the integral's zero);
    symbols: the Symbols the expansion's forms are built on (None: the lowering's own; a law that shifts its
    reference, `control.integral`, gives its own); extra: outputs the expansion's forms carry after tau
    (the state's update, "theta_next")."""

    candidates: dict[str, list[tuple[str, ca.SX]]] = field(default_factory=dict)
    expansion: Expansion | None = None
    rest: ca.SX | None = None
    inputs: list[tuple[str, ca.SX]] = field(default_factory=list)
    state_size: int = 0
    state_init: np.ndarray = field(default_factory=lambda: np.zeros(0))
    symbols: Symbols | None = None
    extra: list[tuple[str, ca.SX]] = field(default_factory=list)


def feedback(gains, x: Symbols) -> ca.SX:
    """-K s + P_qq q_e: the feedback of Eqs. 16 and 21 (K = W + P_qq Omega^-1 P_qq)."""
    return -ca.DM(gains.feedback) @ x.s + ca.DM(gains.Pqq) @ x.qe


def monomial(t, q: ca.SX) -> ca.SX:
    mono = ca.SX(1)
    for j, pw in enumerate(t.powers):
        if pw:
            mono = mono * q[j] ** pw
    return mono


def trig(terms, q: ca.SX, recurrence: bool) -> list[ca.SX]:
    """phi_l(q) for the given basis terms, directly or by angle-sum recurrences on the single joints."""
    n = q.shape[0]
    if not recurrence:
        out = []
        for t in terms:
            arg = sum((f * q[j] for j, f in enumerate(t.freq) if f), ca.SX(0))
            tr = ca.SX(1) if not any(t.freq) else (ca.sin(arg) if t.trig == "sin" else ca.cos(arg))
            out.append(monomial(t, q) * tr)
        return out
    c1 = [ca.cos(q[j]) for j in range(n)]
    s1 = [ca.sin(q[j]) for j in range(n)]
    index, parent, joint, unit = combinations([t.freq for t in terms], n)
    cs = [(ca.SX(1), ca.SX(0))]
    for k in range(1, len(parent)):
        c, s = cs[parent[k]]
        cj, sj = c1[joint[k]], unit[k] * s1[joint[k]]
        cs.append((c * cj - s * sj, s * cj + c * sj))
    return [monomial(t, q) * cs[k][t.trig == "sin"] for t, k in zip(terms, index)]


def combinations(freqs, n: int) -> tuple[list[int], list[int], list[int], list[int]]:
    """The tree of joint combinations that angle-sum recurrences walk to reach the frequencies freqs.

    Node 0 is the zero combination; node k > 0 is node parent[k] plus unit[k] (+1 or -1) of
    joint[k], the last joint with a nonzero entry (one unit is peeled from it). Parents come
    before their children. Returns each frequency's node, and parent, joint and unit per node.
    """
    node: dict[tuple[int, ...], int] = {tuple([0] * n): 0}
    parent, joint, unit = [0], [0], [0]
    for freq in freqs:  # each frequency's chain of ancestors, nearest first, then added root-down (no recursion)
        chain = []
        f = tuple(int(v) for v in freq)
        while f not in node:
            j = max(i for i, v in enumerate(f) if v)
            u = 1 if f[j] > 0 else -1
            chain.append((f, j, u))
            rest = list(f)
            rest[j] -= u
            f = tuple(rest)
        for f, j, u in reversed(chain):
            rest = list(f)
            rest[j] -= u
            node[f] = len(parent)
            parent.append(node[tuple(rest)])
            joint.append(j)
            unit.append(u)
    return [node[tuple(int(v) for v in freq)] for freq in freqs], parent, joint, unit


def multiplied(indices, n: int, alpha: list[ca.SX], qd: ca.SX, v: ca.SX, a: ca.SX) -> ca.SX:
    """D_ a + C_ v + G_ from coefficient expressions: Eq. 1's multipliers times alpha."""
    return multiplier_matrix(indices, n, qd, v, a) @ ca.vertcat(*alpha)


def coefficients(K: np.ndarray, phi: list[ca.SX]) -> list[ca.SX]:
    """alpha_m = sum_l K_ml phi_l, one SX per row of K (r, p), phi (p,).

    One sparse product: CasADi sums each row's K_ml phi_l from l ascending, starting from 0, the expressions
    a Python sum over the row's nonzeros builds (30 times faster on a 6-joint arm's K); a row of zeros is 0."""
    if not K.size:
        return [ca.SX(0) for _ in range(K.shape[0])]
    prod = ca.mtimes(ca.sparsify(ca.DM(np.asarray(K, dtype=float))), ca.vertcat(*phi))
    return [prod[r] if np.any(K[r]) else ca.SX(0) for r in range(K.shape[0])]


def basis_model(m, K: np.ndarray, used, q, qd, a, v, recurrence: bool) -> ca.SX:
    """D_ a + C_ v + B qd + G_ of the expansion K over the `used` basis functions of m."""
    terms = [m.decomposition.terms[l] for l in used]
    phi_used = trig(terms, q, recurrence)
    phi = [ca.SX(0)] * m.p
    for l, e in zip(used, phi_used):
        phi[l] = e
    return multiplied(m.indices, m.n, coefficients(K, phi), qd, v, a) + ca.DM(m.B) @ qd
