"""Basis decomposition: every d_ij, h_ijk, g_i written exactly as sum_l k_l phi_l(q).

The canonical functions are, for revolute coordinates, cosines and sines of
integer combinations of the joint angles and, for prismatic coordinates,
monomials (and their products with the trigonometric terms).

Why this is exact and not a fit: D(q) is a trigonometric polynomial of degree
<= 2 in every revolute angle and an ordinary polynomial of degree <= 2 in every
prismatic coordinate (each link's pose is a product of one rotation/translation
per joint, and D_ij is a product of two columns of pose Jacobians); it does
not depend on q_1 at all (moving the first joint moves the whole arm rigidly,
which leaves kinetic energy unchanged). The potential energy has degree <= 1.
Sampling such a function on a grid of 2d+1 equispaced angles (d+1 nodes for a
polynomial coordinate) determines its coefficients uniquely, and the discrete
Fourier transform (a Vandermonde solve for polynomial coordinates) recovers
them up to floating-point rounding (about 1e-16 relative). The h_ijk
(Christoffel symbols) and g_i are then obtained by differentiating the basis
expansions of D and of the potential energy term by term, which is exact.
The build checks the expansion against the CasADi model at random states.

The model is linear in theta, and the transform is run on two parameter
vectors at once: the nominal one (K) and its last-link part (K_last).
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .dynamics import Symbolic, last_link

# Relative size below which a computed coefficient is rounding noise (the
# transforms are accurate to ~1e-15 of the largest value of the function).
ROUNDING = 1e-11


@dataclass(frozen=True, order=True)
class Term:
    """One basis function: prod_j q_j^power_j  *  trig(sum_j freq_j q_j)."""

    powers: tuple[int, ...]  # per joint (nonzero only for prismatic joints)
    freq: tuple[int, ...]  # per joint (nonzero only for revolute joints)
    trig: str  # "cos" or "sin"; cos with freq == 0 is the plain monomial

    def sort_key(self) -> tuple:
        degree = sum(self.powers) + sum(abs(f) for f in self.freq)
        return (degree, self.trig == "sin", tuple(-p for p in self.powers), tuple(-abs(f) for f in self.freq), tuple(-f for f in self.freq))

    def name(self) -> str:
        mono = []
        for j, p in enumerate(self.powers):
            if p:
                mono.append(f"q{j + 1}" if p == 1 else f"q{j + 1}**{p}")
        if any(self.freq):
            arg = ""
            for j, f in enumerate(self.freq):
                if not f:
                    continue
                sign = "-" if f < 0 else "+"
                mag = "" if abs(f) == 1 else f"{abs(f)}*"
                arg += (f"-{mag}q{j + 1}" if f < 0 else f"{mag}q{j + 1}") if not arg else f" {sign} {mag}q{j + 1}"
            mono.append(f"{self.trig}({arg})")
        return "*".join(mono) if mono else "1"


def canonical_terms(coeffs: dict[tuple[tuple[int, ...], tuple[int, ...]], np.ndarray], n: int) -> dict[Term, np.ndarray]:
    """Turn complex coefficients c[(powers, freq)] of a real function into cos/sin terms."""
    out: dict[Term, np.ndarray] = {}
    for (powers, freq), c in coeffs.items():
        nz = [f for f in freq if f]
        if nz and nz[0] < 0:
            continue  # the conjugate partner carries it
        if not nz:
            out[Term(powers, freq, "cos")] = np.real(c)
            continue
        # c e^{i n.q} + conj(c) e^{-i n.q} = 2 Re(c) cos(n.q) - 2 Im(c) sin(n.q)
        out[Term(powers, freq, "cos")] = 2.0 * np.real(c)
        out[Term(powers, freq, "sin")] = -2.0 * np.imag(c)
    return out


def derivative(series: dict[Term, np.ndarray], k: int) -> dict[Term, np.ndarray]:
    """d/dq_k of sum_T c_T T(q), term by term."""
    out: dict[Term, np.ndarray] = {}

    def add(t: Term, c: np.ndarray) -> None:
        out[t] = out[t] + c if t in out else c

    for t, c in series.items():
        fk = t.freq[k]
        if fk:
            # d/dq cos(n.q) = -n_k sin(n.q); d/dq sin(n.q) = n_k cos(n.q)
            add(Term(t.powers, t.freq, "sin" if t.trig == "cos" else "cos"), (-fk if t.trig == "cos" else fk) * c)
        pk = t.powers[k]
        if pk:
            p = list(t.powers)
            p[k] -= 1
            add(Term(tuple(p), t.freq, t.trig), pk * c)
    return out


def sample_and_transform(fn: ca.Function, degrees: list[int], revolute: np.ndarray, n_out: int, chunk: int = 256) -> dict:
    """Exact coefficients of a vector function of q that has the given degree per coordinate.

    fn maps q (n,) to a dense (n_out, 1) column (for us: one value per theta entry
    and per model entry). Returns {(powers, freq): complex (n_out,)}, without the
    (powers, freq) whose coefficients are all below 1e-14 of the largest of their
    chunk of outputs (rounding noise, which `_clean` would zero anyway). The
    transforms run on `chunk` outputs at a time, so memory stays at the samples
    (5^(n-1) points for D) times the chunk, not times every output.
    """
    n = len(degrees)
    axes = []
    for j, d in enumerate(degrees):
        if revolute[j]:
            m = 2 * d + 1
            axes.append(2 * np.pi * np.arange(m) / m)
        else:
            axes.append(np.linspace(-1.0, 1.0, d + 1) if d else np.zeros(1))
    shape = [len(a) for a in axes]
    grid = np.array(list(itertools.product(*axes))).T  # (n, N)
    values = np.array(fn.map(grid.shape[1])(grid))  # (n_out, N)
    inv_vander = {j: np.linalg.inv(np.vander(axes[j], degrees[j] + 1, increasing=True))  # columns q^0..q^d
                  for j in range(n) if not revolute[j] and degrees[j]}
    out: dict = {}
    for c0 in range(0, n_out, chunk):
        data = values[c0:c0 + chunk].T.reshape(*shape, -1).astype(complex)
        for j, d in enumerate(degrees):
            if revolute[j]:
                data = np.fft.fft(data, axis=j) / shape[j]
            elif d:
                data = np.moveaxis(np.tensordot(inv_vander[j], np.moveaxis(data, j, 0), axes=1), 0, j)
        flat = data.reshape(-1, data.shape[-1])
        mag = np.abs(flat).max(axis=1)
        for k in np.flatnonzero(mag > 1e-14 * max(mag.max(), 1e-300)):
            idx = np.unravel_index(k, shape)
            powers = tuple(0 if revolute[j] else int(idx[j]) for j in range(n))
            # FFT index i stands for frequency i (i <= d) or i - m (i > d)
            freq = tuple((int(idx[j]) if idx[j] <= degrees[j] else int(idx[j]) - shape[j]) if revolute[j] else 0 for j in range(n))
            out.setdefault((powers, freq), np.zeros(n_out, dtype=complex))[c0:c0 + chunk] = flat[k]
    return out


@dataclass(frozen=True)
class Decomposition:
    """The exact expansion of the model's position-dependent coefficients at the nominal parameters.

    The model is linear in theta, so the coefficients for the last link (and
    payload) scaled by s are K + (s - 1) K_last; that is all the bounds of the
    payload set (Eq. 44) need, and far smaller than K per parameter (r, p, n_theta).
    """

    terms: tuple[Term, ...]  # the canonical basis phi_1..phi_p
    coefficients: tuple[str, ...]  # "d11", "h123", "g2" (1-based), the ordered set a
    indices: tuple[tuple[str, tuple[int, ...]], ...]  # ("d", (i, j)) etc., 0-based, j <= k for h
    K: np.ndarray  # (r, p) at the nominal theta
    K_last: np.ndarray  # (r, p) the part of K that comes from the last link's ten inertial parameters


def decompose(sym: Symbolic, revolute: np.ndarray, theta: np.ndarray) -> Decomposition:
    """Basis decomposition of D, h, G (see the module docstring for why it is exact).

    Two parameter vectors are transformed together: the nominal theta and its
    last-link part (the other entries zeroed). Transforming per parameter would
    cost n_theta times more (a 7-joint arm's D alone has 13257 functions), for
    nothing the pipeline uses.
    """
    n = sym.q.shape[0]
    n_theta = sym.theta.shape[0]
    last = np.zeros(n_theta)
    last[last_link(n)] = theta[last_link(n)]
    directions = np.column_stack([theta, last])  # (n_theta, 2)
    k = directions.shape[1]
    s = ca.SX.sym("s", k)
    along = ca.DM(directions) @ s  # theta = directions @ s: the entries are linear in s

    def per_direction(expr: ca.SX) -> ca.Function:
        expr = ca.substitute(expr, sym.theta, along)
        return ca.Function("f", [sym.q], [ca.vec(ca.jacobian(expr, s).T)])  # entry-major, direction-minor

    upper = [(i, j) for i in range(n) for j in range(i, n)]
    d_entries = ca.vertcat(*[sym.D[i, j] for i, j in upper])
    d_raw = canonical_terms(sample_and_transform(per_direction(d_entries), [0] + [2] * (n - 1), revolute, len(upper) * k), n)
    # the potential with its three per-axis parts (sym.potential_parts), transformed together
    p_raw = canonical_terms(sample_and_transform(per_direction(ca.vertcat(sym.potential, sym.potential_parts)), [1] * n,
                                                 revolute, 4 * k), n)
    # The largest nominal coefficient in each family sets the rounding level; for the potential, the largest of its
    # parts': where they cancel (the arm moves normal to g), what is left is rounding and goes. Without gravity
    # (or mass) the potential has no terms: no g_i, and scale 0.
    d_series, d_scale = _clean(d_raw, len(upper), k)
    p_series, p_scale = _clean(p_raw, 4, k)
    p_series = {t: c[0] for t, c in p_series.items() if np.any(c[0])}

    # The D entries and their Christoffel sums live on dense arrays over one index of terms (the D terms and the
    # terms their first derivatives land on): the same sums, in the same order, as term-by-term dictionaries,
    # without a Python operation per term (the Panda has 13257 of them and 196 h_ijk).
    universe = list(d_series)
    dense = np.zeros((len(upper), len(universe), k))
    if universe:
        dense[:] = np.stack([d_series[t] for t in universe], axis=1)
    maps = _derivative_maps(universe, n)
    dense = np.concatenate([dense, np.zeros((len(upper), len(universe) - dense.shape[1], k))], axis=1)
    row_of = {}
    for r, (i, j) in enumerate(upper):
        row_of[(i, j)] = row_of[(j, i)] = r
    # dd[kk][r] = d/dq_kk of D's upper entry r
    dd = np.stack([_derivative_dense(dense, maps[kk]) for kk in range(n)])  # (n, rows, U, k)

    names: list[str] = []
    indices: list[tuple[str, tuple[int, ...]]] = []
    for i, j in upper:
        names.append(f"d{i + 1}{j + 1}")
        indices.append(("d", (i, j)))
    hs = []
    for i in range(n):
        for j in range(n):
            for kk in range(j, n):  # h_ijk = h_ikj
                hs.append((i, j, kk))
                names.append(f"h{i + 1}{j + 1}{kk + 1}")
                indices.append(("h", (i, j, kk)))
    # Eq. 1's h_ijk: Christoffel symbol 1/2 (d_ij,k + d_ik,j - d_jk,i), summed left to right
    h_dense = np.empty((len(hs), len(universe), k))
    for m, (i, j, kk) in enumerate(hs):
        h_dense[m] = (0.5 * dd[kk, row_of[(i, j)]] + 0.5 * dd[j, row_of[(i, kk)]]) + (-0.5) * dd[i, row_of[(j, kk)]]
    g_series = []
    for i in range(n):
        names.append(f"g{i + 1}")
        indices.append(("g", (i,)))
        g_series.append(derivative(p_series, i))

    # The Christoffel sums leave rounding residue where terms cancel exactly; a
    # term below the family's rounding level at the nominal theta is absent for this robot.
    rows_dense = np.concatenate([dense, h_dense])  # (d and h rows, U, k)
    keep = np.abs(rows_dense[..., 0]) > ROUNDING * d_scale
    kept_g = [{t: c for t, c in s.items() if abs(c[0]) > ROUNDING * p_scale} for s in g_series]
    terms_set = {universe[u] for u in np.flatnonzero(keep.any(axis=0))}
    terms_set.update(t for s in kept_g for t in s)
    all_terms = sorted(terms_set, key=Term.sort_key)
    col = {t: l for l, t in enumerate(all_terms)}
    col_of_universe = np.array([col.get(t, -1) for t in universe], dtype=int)
    used_rows = [m for m in range(len(rows_dense)) if keep[m].any()]
    used_rows += [len(rows_dense) + m for m, s in enumerate(kept_g) if s]
    scale = [p_scale if kind == "g" else d_scale for kind, _ in indices]
    kt = np.zeros((len(used_rows), len(all_terms), k))
    for row, m in enumerate(used_rows):
        if m < len(rows_dense):
            sel = np.flatnonzero(keep[m])
            kt[row, col_of_universe[sel]] = rows_dense[m, sel]
        else:
            for t, c in kept_g[m - len(rows_dense)].items():
                kt[row, col[t]] = c
    kt[..., 1][np.abs(kt[..., 1]) <= ROUNDING * np.array([scale[m] for m in used_rows])[:, None]] = 0.0
    return Decomposition(
        terms=tuple(all_terms),
        coefficients=tuple(names[m] for m in used_rows),
        indices=tuple(indices[m] for m in used_rows),
        K=kt[..., 0],
        K_last=kt[..., 1],
    )


def _derivative_maps(universe: list[Term], n: int) -> list[tuple[np.ndarray, ...]]:
    """Per coordinate k, d/dq_k on term indices (the rule of `derivative`): (source, target, factor) for the
    trigonometric part and for the monomial part. Appends to `universe` the targets not in it yet."""
    # keyed by the fields' tuple, hashed and compared in C (a Term's dataclass hash and eq are Python calls)
    index = {(t.powers, t.freq, t.trig): u for u, t in enumerate(universe)}
    base = len(universe)
    fields = [(t.powers, t.freq, t.trig) for t in universe]

    def at(powers: tuple[int, ...], freq: tuple[int, ...], trig: str) -> int:
        u = index.get((powers, freq, trig))
        if u is None:
            u = index[(powers, freq, trig)] = len(universe)
            universe.append(Term(powers, freq, trig))
        return u

    maps = []
    for kk in range(n):
        sf, tf, ff, sp, tp, fp = [], [], [], [], [], []
        for u in range(base):
            powers, freq, trig = fields[u]
            fk = freq[kk]
            if fk:
                sf.append(u)
                tf.append(at(powers, freq, "sin" if trig == "cos" else "cos"))
                ff.append(-fk if trig == "cos" else fk)
            pk = powers[kk]
            if pk:
                p = list(powers)
                p[kk] -= 1
                sp.append(u)
                tp.append(at(tuple(p), freq, trig))
                fp.append(pk)
        maps.append(tuple(np.array(a, dtype=dt) for a, dt in
                          ((sf, int), (tf, int), (ff, float), (sp, int), (tp, int), (fp, float))))
    return maps


def _derivative_dense(dense: np.ndarray, m: tuple[np.ndarray, ...]) -> np.ndarray:
    """`derivative` on dense coefficients (rows, U, k): the targets of one rule are distinct, and a target
    reached by both rules gets the sum of two products (the same in either order)."""
    sf, tf, ff, sp, tp, fp = m
    out = np.zeros_like(dense)
    out[:, tf] += ff[:, None] * dense[:, sf]
    out[:, tp] += fp[:, None] * dense[:, sp]
    return out


def _clean(series: dict[Term, np.ndarray], rows: int, k: int) -> tuple[dict[Term, np.ndarray], float]:
    """Reshape to (rows, k directions), zero what is rounding noise; returns the series and its scale.

    The noise level is set by the family's largest nominal coefficient (column 0). On one stacked array, the
    same comparisons as term by term.
    """
    terms = list(series)
    if not terms:
        return {}, 0.0
    c = np.stack([series[t] for t in terms]).reshape(len(terms), rows, k)
    scale = float(np.abs(c[:, :, 0]).max())
    c = np.where(np.abs(c) <= ROUNDING * scale, 0.0, c)
    alive = np.flatnonzero(c.reshape(len(terms), -1).any(axis=1))
    return {terms[u]: c[u] for u in alive}, scale


def _arrays(terms: tuple[Term, ...], n: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The terms' frequencies (p, n) as floats, powers (p, n) and which are sines (p,); n is taken from the terms,
    and given for none (a pruned law may keep no function at all: p = 0)."""
    n = len(terms[0].freq) if terms else n
    freq = np.array([t.freq for t in terms], dtype=float).reshape(len(terms), n)
    powers = np.array([t.powers for t in terms], dtype=int).reshape(len(terms), n)
    return freq, powers, np.array([t.trig == "sin" for t in terms], dtype=bool)


class Functions:
    """Basis functions with their frequency arrays built once: a control law evaluates them every step
    (building the arrays of the Panda's 3064 functions took longer than evaluating them)."""

    def __init__(self, terms: tuple[Term, ...]) -> None:
        freq, self.powers, self.is_sin = _arrays(tuple(terms))
        self.size = len(self.is_sin)
        self._cos_freq, self._sin_freq = freq[~self.is_sin].T.copy(), freq[self.is_sin].T.copy()
        self._poly = np.flatnonzero(self.powers.any(axis=0))  # prismatic coordinates only

    def __call__(self, q: np.ndarray) -> np.ndarray:
        """phi(q): (p,) for q (n,), or (N, p) for q (N, n)."""
        q = np.asarray(q, dtype=float)
        out = np.empty(q.shape[:-1] + (self.size,))
        if not self.size:  # no function: the arrays have no joint axis to multiply q by
            return out
        out[..., ~self.is_sin] = np.cos(q @ self._cos_freq)
        out[..., self.is_sin] = np.sin(q @ self._sin_freq)
        for j in self._poly:
            out *= q[..., j, None] ** self.powers[:, j]
        return out


def evaluate(terms: tuple[Term, ...], q: np.ndarray) -> np.ndarray:
    """phi(q): (p,) for q (n,), or (N, p) for q (N, n)."""
    return Functions(terms)(q)


def evaluate_rates(terms: tuple[Term, ...], q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """phi (N, p) at q (N, n) and its time derivative along qd (N, n): phi = M T(f . q), so
    d phi / dt = (dM/dt) T + M T' (f . qd) with dM/dt = sum_j P_j q_j^(P_j - 1) qd_j prod_(i != j) q_i^P_i."""
    freq, powers, is_sin = _arrays(terms, np.shape(q)[-1])
    arg = q @ freq.T
    c, s = np.cos(arg), np.sin(arg)
    T = np.where(is_sin, s, c)
    dT = np.where(is_sin, c, -s) * (qd @ freq.T)
    if not powers.any():
        return T, dT
    M = np.ones_like(T)
    dM = np.zeros_like(T)
    poly = np.flatnonzero(powers.any(axis=0))
    for j in poly:
        pj = powers[:, j]
        others = np.ones_like(T)
        for i in poly:
            if i != j:
                others *= q[:, i, None] ** powers[:, i]
        dM += np.where(pj > 0, pj * q[:, j, None] ** np.maximum(pj - 1, 0), 0.0) * qd[:, j, None] * others
        M *= q[:, j, None] ** pj
    return M * T, dM * T + M * dT


def evaluate_derivatives(terms: tuple[Term, ...], q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """phi (N, p), its gradient (N, p, n) and its Hessian (N, p, n, n) at q (N, n).

    phi = M(q) T(f.q) with the monomial M = prod q_j^P_j and T = cos or sin:
    the product rule with dT = T'(f.q) f, d2T = T''(f.q) f f^T.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    freq, powers, is_sin = _arrays(terms, q.shape[1])
    arg = q @ freq.T
    c, s = np.cos(arg), np.sin(arg)
    T = np.where(is_sin, s, c)
    T1 = np.where(is_sin, c, -s)  # T'
    T2 = -T  # T''
    dT = T1[..., None] * freq
    d2T = T2[..., None, None] * freq[:, :, None] * freq[:, None, :]
    if not powers.any():
        return T, dT, d2T
    n = q.shape[1]
    qp = q[:, None, :] ** powers  # (N, p, n) per-coordinate factors
    M = np.prod(qp, axis=-1)
    dfac = np.where(powers > 0, powers * q[:, None, :] ** np.maximum(powers - 1, 0), 0.0)
    d2fac = np.where(powers > 1, powers * (powers - 1) * q[:, None, :] ** np.maximum(powers - 2, 0), 0.0)
    dM = np.zeros(M.shape + (n,))
    d2M = np.zeros(M.shape + (n, n))
    for j in range(n):
        others = np.prod(np.delete(qp, j, axis=-1), axis=-1)
        dM[..., j] = dfac[..., j] * others
        d2M[..., j, j] = d2fac[..., j] * others
        for k in range(j + 1, n):
            rest = np.prod(np.delete(qp, [j, k], axis=-1), axis=-1)
            d2M[..., j, k] = d2M[..., k, j] = dfac[..., j] * dfac[..., k] * rest
    phi = M * T
    dphi = dM * T[..., None] + M[..., None] * dT
    d2phi = (d2M * T[..., None, None] + dM[..., :, None] * dT[..., None, :] + dT[..., :, None] * dM[..., None, :]
             + M[..., None, None] * d2T)
    return phi, dphi, d2phi
