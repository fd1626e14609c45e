"""Maximum searches for the error bounds: along a trajectory, over the workspace, over a tube.

Each search evaluates |e_m| = |sum_l dK_ml phi_l(q)| for all coefficients m at
once on a dense set of points, then refines the largest local maxima of each
column by a local search that only ever accepts improvements. The result is the
larger of the sampled and the refined values, so it never falls below what the
dense sampling saw, and the refinement recovers what lies between samples.

Memory and time stay bounded for large bases (the 7-joint Panda has p = 13257
functions): only the rows of dK with a nonzero and the columns they use are
evaluated, rows that use similar columns are taken together (`_split`), large
groups of trigonometric terms are evaluated from two small tables of complex
exponentials (`_Halves`) instead of one sine or cosine per function, and basis
values are held BLOCK bytes at a time (kept across calls only up to CACHE).
"""
from __future__ import annotations

import numpy as np

from .basis import evaluate_derivatives, evaluate_rates
from .model import ExactModel

GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0
BLOCK = 256 * 2**20  # bytes: the largest array of basis values (or derivatives) built at a time
CACHE = 512 * 2**20  # bytes: the basis values at a search's dense points are kept across calls up to this
# Costs, in multiply-adds of a matrix product (~0.05 ns on two cores): a sine or a
# cosine in numpy (~18 ns), a complex product in numpy (~3.5 ns), and the work of a
# group of rows that does not grow with its columns (Python, calls into numpy): per
# dense point (in blocks of thousands) and per evaluation of a local search's chunk.
COS, OUTER, FIXED, FIXED_LOCAL = 400.0, 80.0, 512.0, 16384.0
# `_split` weighs the evaluation of a basis function at a dense point between a direct
# one (COS) and one through `_Halves` (~20, and ~2.5 multiply-adds per row instead of 1);
# only the groups with at least FACTOR columns take `_Halves`, smaller bases keep the direct one.
SHARED, FACTOR = 150.0, 1024
SMALL = 2**18  # multiply-adds: see `_product`


def _product(a: np.ndarray, b: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """a @ b (K, m) for a (K, u), b (u, m), in slices of rows of at most SMALL multiply-adds, into out if given.

    For the thin and the small products (the phases, the local searches): OpenBLAS
    runs such a slice on one thread, and on a busy machine waking its other
    threads costs more than the product (up to ~16 ms a call, against ~1 ms).
    """
    out = np.empty((a.shape[0], b.shape[1])) if out is None else out
    step = max(1, SMALL // max(1, a.shape[1] * b.shape[1]))
    for s in range(0, a.shape[0], step):
        np.matmul(a[s : s + step], b, out=out[s : s + step])
    return out


class _Basis:
    """The basis functions as arrays, cosines first: freq (p, n), powers (p, n), is_sin (p,).

    order (p,): the position in the model's basis of each function here; a dK (r, p)
    is taken into this order by `take`. Cosines before sines let a block of values
    be computed in place.
    """

    def __init__(self, terms) -> None:
        sin = np.array([t.trig == "sin" for t in terms], dtype=bool)
        self.order = np.argsort(sin, kind="stable")
        self.terms = tuple(terms[l] for l in self.order)
        p = len(terms)
        self.freq = np.array([t.freq for t in self.terms], dtype=float).reshape(p, -1)
        self.powers = np.array([t.powers for t in self.terms], dtype=int).reshape(p, -1)
        self.is_sin = sin[self.order]
        self.n = self.freq.shape[1]

    def take(self, dk: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """dK (r, p) in this order, restricted to its rows with a nonzero (the others have max 0), and those rows."""
        dk = np.atleast_2d(np.asarray(dk, dtype=float))
        used = np.flatnonzero(np.any(dk != 0, axis=1))
        return dk[used][:, self.order], used

    def values(self, q: np.ndarray, cols: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """phi_cols(q) (N, len(cols)) for q (N, n) and ascending cols, as basis.evaluate; in out if given."""
        phi = _product(q, self.freq[cols].T, out)
        k = len(cols) - np.count_nonzero(self.is_sin[cols])  # ascending: the cosines come first
        np.cos(phi[:, :k], out=phi[:, :k])
        np.sin(phi[:, k:], out=phi[:, k:])
        powers = self.powers[cols]
        for j in np.flatnonzero(powers.any(axis=0)):  # prismatic coordinates only
            phi *= q[:, j, None] ** powers[:, j]
        return phi

    def trig_only(self, cols: np.ndarray) -> bool:
        return not self.powers[cols].any()


def _split(nz: np.ndarray, evaluate: float, fixed: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """Groups (rows, cols) of the rows of a nonzero pattern nz (r, p), each with the columns its rows use.

    A group costs (rows + evaluate) * cols + fixed per point: the products of its
    rows with the basis values at its columns, the evaluation of those values, and
    its work that does not grow with the columns. Greedy, rows with the most
    columns first: a row joins the group that it makes the least dearer, unless a
    group of its own is cheaper. Rows and cols come ascending.
    """
    counts = nz.sum(axis=1)
    union = np.zeros((0, nz.shape[1]), dtype=bool)
    size = np.zeros(0)
    members: list[list[int]] = []
    for m in np.argsort(-counts, kind="stable"):
        if len(size):
            was = union.sum(axis=1)
            now = (union | nz[m]).sum(axis=1)
            more = (size + evaluate) * (now - was) + now
            g = int(np.argmin(more))
            if more[g] <= (1.0 + evaluate) * counts[m] + fixed:
                union[g] |= nz[m]
                size[g] += 1
                members[g].append(int(m))
                continue
        union = np.vstack([union, nz[m]])
        size = np.append(size, 1.0)
        members.append([int(m)])
    return [(np.sort(rows), np.flatnonzero(u)) for rows, u in zip(members, union)]


class _Halves:
    """e = c @ phi(q) for trigonometric terms with frequencies f_l (u, n) and coefficients c (rows, u).

    With exp(i f.q) = exp(i fa.q) exp(i fb.q) for a split of the joints in two,
    fa (na, n) the distinct parts of the f_l on one set (zero on the other) and fb
    (nb, n) on the other (na <= nb):

        e_m = Re sum_a exp(i fa_a.q) y_ma,  y_ma = sum_b w_bma exp(i fb_b.q),

    w = c_cos - i c_sin at (b, a) of each f_l. That is na + nb complex exponentials
    per point instead of u sines and cosines, and a complex matrix product
    (4 rows na nb multiply-adds), without any (points, u) array.
    """

    def __init__(self, freq: np.ndarray, sin: np.ndarray, c: np.ndarray, joints: np.ndarray) -> None:
        mask = np.zeros(freq.shape[1], dtype=bool)
        mask[joints] = True
        fa, ia = np.unique(np.where(mask, freq, 0.0), axis=0, return_inverse=True)
        fb, ib = np.unique(np.where(mask, 0.0, freq), axis=0, return_inverse=True)
        if len(fa) > len(fb):  # the second sum runs over the smaller table
            fa, ia, fb, ib = fb, ib, fa, ia
        ia, ib = ia.ravel(), ib.ravel()
        self.fa, self.fb, self.rows = fa, fb, len(c)
        w = np.zeros((len(fb), len(c), len(fa)), dtype=complex)
        # a cosine and a sine of one frequency share the entry (b, a): Re(z w) = Re z c_cos + Im z c_sin
        w.real[ib[~sin], :, ia[~sin]] = c[:, ~sin].T
        w.imag[ib[sin], :, ia[sin]] = -c[:, sin].T
        self.w = w.reshape(len(fb), -1)

    @staticmethod
    def best(freq: np.ndarray, rows: int) -> tuple[float, np.ndarray | None]:
        """The cost per point of the cheapest split for `rows` rows, and one of its sets of joints.

        The cost: 2 COS (na + nb) for the exponentials, 4 rows na nb for the
        product, OUTER rows na for the last sum.
        """
        active = np.flatnonzero(np.any(freq != 0, axis=0))
        if len(active) < 2:
            return np.inf, None
        span = int(np.abs(freq).max())
        codes = (freq[:, active] + span).astype(np.int64)  # digits base 2 span + 1, one per active joint
        weight = (2 * span + 1) ** np.arange(len(active), dtype=np.int64)
        best, joints = np.inf, None
        for bits in range(2 ** (len(active) - 1) - 1):  # the proper subsets with the last joint (the rest is the other set)
            first = np.array([(bits >> k) & 1 for k in range(len(active) - 1)] + [1], dtype=bool)
            na = len(np.unique(codes[:, first] @ weight[first]))
            nb = len(np.unique(codes[:, ~first] @ weight[~first]))
            cost = 2 * COS * (na + nb) + 4 * rows * na * nb + OUTER * rows * min(na, nb)
            if cost < best:
                best, joints = cost, active[first]
        return best, joints

    def width(self) -> int:
        """Floats held per point: the tables and y."""
        return 2 * (len(self.fa) + len(self.fb) + self.rows * len(self.fa))

    def __call__(self, q: np.ndarray) -> np.ndarray:
        """e (N, rows) at q (N, n)."""
        ea, eb = np.exp(1j * _product(q, self.fa.T)), np.exp(1j * _product(q, self.fb.T))
        y = (eb @ self.w).view(float).reshape(len(q), self.rows, 2 * len(self.fa))  # Re, Im interleaved
        # Re(y ea) = Re y Re ea - Im y Im ea, as one product per point
        conj = np.stack([ea.real, -ea.imag], axis=-1).reshape(len(q), -1, 1)
        return (y @ conj)[..., 0]


class _Group:
    """dk[rows] @ phi(q) for a group of rows of dk (in the basis order) over the columns they use.

    Large trigonometric groups are evaluated through `_Halves` when that is cheaper
    than directly, at (COS + rows) * cols per point. Small bases keep the direct
    evaluation: it is cheap there, and it is the reference the other rounds against.
    """

    def __init__(self, basis: _Basis, dk: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> None:
        self.basis, self.rows, self.cols = basis, rows, cols
        self.c = dk[np.ix_(rows, cols)]
        self.halves = None
        if len(cols) >= FACTOR and basis.trig_only(cols):
            cost, joints = _Halves.best(basis.freq[cols], len(rows))
            if cost < (COS + len(rows)) * len(cols):
                self.halves = _Halves(basis.freq[cols], basis.is_sin[cols], self.c, joints)

    def width(self) -> int:
        """Floats held per point."""
        return len(self.cols) if self.halves is None else self.halves.width()

    def __call__(self, q: np.ndarray, cached: np.ndarray | None = None, scratch: np.ndarray | None = None) -> np.ndarray:
        """dk[rows] @ phi(q) (N, rows) at q (N, n), from the basis values (N, p) if cached.

        scratch: at least N * len(cols) floats to hold the values of a direct evaluation in.
        """
        if cached is not None:
            return cached[:, self.cols] @ self.c.T
        if self.halves is not None:
            return self.halves(q)
        buf = None if scratch is None else scratch[: len(q) * len(self.cols)].reshape(len(q), len(self.cols))
        return self.basis.values(q, self.cols, buf) @ self.c.T


class _Samples:
    """The basis at a search's dense points q (M, n), with the values (M, p) if keep and they fit in CACHE."""

    def __init__(self, basis: _Basis, q: np.ndarray, keep: bool = True) -> None:
        self.basis, self.q = basis, q
        p = len(basis.terms)
        self.values = None
        if keep and len(q) * p * 8 <= CACHE:
            every = np.arange(p)
            self.values = np.empty((len(q), p))
            step = max(1, BLOCK // (8 * p))
            for s in range(0, len(q), step):
                self.values[s : s + step] = basis.values(q[s : s + step], every)

    def plan(self, dk: np.ndarray) -> list[_Group]:
        """The groups of the rows of dk (r, p), in the basis order and all with a nonzero."""
        return [_Group(self.basis, dk, rows, cols) for rows, cols in _split(dk != 0, SHARED, FIXED)]

    def step(self, plan: list[_Group]) -> tuple[int, int]:
        """Points per block and the floats of a scratch buffer for them."""
        width = max(g.width() for g in plan)
        step = max(1, BLOCK // (8 * width))
        direct = [len(g.cols) for g in plan if g.halves is None]
        return step, 0 if self.values is not None or not direct else step * max(direct)

    def errors(self, plan: list[_Group], start: int, stop: int, scratch: np.ndarray | None = None) -> np.ndarray:
        """|phi(q) @ dk.T| (stop - start, r) at the points start..stop, for the plan of a dk (r, p).

        scratch: a buffer of self.step(plan)[1] floats, kept by the caller across calls.
        """
        out = np.empty((stop - start, sum(len(g.rows) for g in plan)))
        step, floats = self.step(plan)
        if scratch is None and floats:
            scratch = np.empty(floats)
        for s in range(start, stop, step):
            e = min(stop, s + step)
            cached = None if self.values is None else self.values[s:e]
            for g in plan:
                out[s - start : e - start, g.rows] = g(self.q[s:e], cached, scratch)
        return np.abs(out, out=out)


class _Chunk:
    """Starts k (K,) with the coefficients c (K, cols) of their rows on the columns cols (ascending).

    For trigonometric columns, the cosine and the sine of a frequency share their
    phase: e = sum_f a_f cos(f.q) + b_f sin(f.q) over the distinct frequencies
    freq (F, n), and the derivatives need no (K, p, n, n) array: de = (b cos - a sin) @ freq
    and d2e = -(a cos + b sin) @ (f f^T) are matrix products. Columns with powers
    (prismatic coordinates) take the product rule of basis.evaluate_derivatives.
    """

    def __init__(self, basis: _Basis, k: np.ndarray, cols: np.ndarray, c: np.ndarray) -> None:
        self.basis, self.k, self.cols, self.c = basis, k, cols, c
        self.trig = basis.trig_only(cols)
        if self.trig:
            self.freq, pair = np.unique(basis.freq[cols], axis=0, return_inverse=True)
            pair, sin = pair.ravel(), basis.is_sin[cols]
            self.a, self.b = np.zeros((len(k), len(self.freq))), np.zeros((len(k), len(self.freq)))
            self.a[:, pair[~sin]], self.b[:, pair[sin]] = c[:, ~sin], c[:, sin]
            self.outer = (self.freq[:, :, None] * self.freq[:, None, :]).reshape(len(self.freq), -1)

    @staticmethod
    def bytes(basis: _Basis, cols: np.ndarray) -> int:
        """Bytes per start of the arrays of derivatives(): ~ten (K, F), or ~eight (K, cols, n, n) by the product rule."""
        if basis.trig_only(cols):
            return 80 * len(np.unique(basis.freq[cols], axis=0))
        return 64 * len(cols) * basis.n**2

    def value(self, q: np.ndarray) -> np.ndarray:
        """e_k(q_k) (K,) for q (K, n)."""
        return np.einsum("kp,kp->k", self.basis.values(q, self.cols), self.c)

    def derivatives(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """e_k(q_k) (K,), its gradient (K, n) and Hessian (K, n, n), for q (K, n)."""
        if not self.trig:
            f, df, d2f = evaluate_derivatives(tuple(self.basis.terms[l] for l in self.cols), q)
            c = self.c
            return np.einsum("kp,kp->k", f, c), np.einsum("kpi,kp->ki", df, c), np.einsum("kpij,kp->kij", d2f, c)
        ph = _product(q, self.freq.T)
        cos, sin = np.cos(ph), np.sin(ph)
        t = self.a * cos + self.b * sin
        n = self.basis.n
        return t.sum(axis=1), _product(self.b * cos - self.a * sin, self.freq), -_product(t, self.outer).reshape(len(q), n, n)


class _Starts:
    """e_k(q) = sum_l dk[row_k, l] phi_l(q) at K points, each with its own row of dk (the local searches).

    The starts are taken by groups of their rows (`_split`), so that each touches
    only the columns its group uses, and in chunks (`_Chunk`) of at most BLOCK bytes.
    """

    def __init__(self, basis: _Basis, dk: np.ndarray, rows: np.ndarray) -> None:
        self.n, self.K = basis.n, len(rows)
        used = np.unique(rows)
        per_row = len(rows) / len(used)  # the products of a group grow with its starts, its fixed work does not
        self.chunks = []
        for group, cols in _split(dk[used] != 0, 0.0, FIXED_LOCAL / per_row):
            ks = np.flatnonzero(np.isin(rows, used[group]))
            step = max(1, BLOCK // _Chunk.bytes(basis, cols))
            for s in range(0, len(ks), step):
                k = ks[s : s + step]
                self.chunks.append(_Chunk(basis, k, cols, dk[np.ix_(rows[k], cols)]))

    def value(self, q: np.ndarray) -> np.ndarray:
        """e_k(q_k) (K,) for q (K, n)."""
        out = np.empty(self.K)
        for ch in self.chunks:
            out[ch.k] = ch.value(q[ch.k])
        return out

    def derivatives(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """e_k(q_k) (K,), its gradient (K, n) and Hessian (K, n, n) in q, for q (K, n)."""
        e, de, d2e = np.empty(self.K), np.empty((self.K, self.n)), np.empty((self.K, self.n, self.n))
        for ch in self.chunks:
            e[ch.k], de[ch.k], d2e[ch.k] = ch.derivatives(q[ch.k])
        return e, de, d2e


class TrajectoryMax:
    """max over t in [0, tf] of |e_m(q_r(t))| for error coefficients dK (r, p).

    The dense samples (`samples` equispaced times) are computed once, so one
    instance serves many dK (the zeta sweep); their basis values are kept if
    they fit in CACHE. Between samples, golden-section search around every
    sampled local maximum that could beat the column's
    sampled maximum: near a peak a smooth function rises above its sampled value
    by about an eighth of its second difference there, so a peak is refined
    when its value plus its whole second difference reaches the maximum (at most
    `refine` of them per column, the highest).
    """

    def __init__(self, m: ExactModel, trajectory, samples: int = 20001, refine: int = 8) -> None:
        self.m, self.trajectory, self.refine = m, trajectory, refine
        self.tf = float(trajectory.tf)
        self.t = np.linspace(0.0, self.tf, samples)
        self.basis = _Basis(m.decomposition.terms)
        self.samples = _Samples(self.basis, trajectory.sample(self.t)[0])

    def __call__(self, dk: np.ndarray) -> np.ndarray:
        out = np.zeros(np.atleast_2d(dk).shape[0])
        dk, used = self.basis.take(dk)
        if len(used):
            out[used] = self._search(dk, len(out))
        return out

    def _search(self, dk: np.ndarray, r: int) -> np.ndarray:
        """The maxima (len(dk),) for the rows dk (in the basis order, each with a nonzero) of a dK with r rows."""
        v = self.samples.errors(self.samples.plan(dk), 0, len(self.t))
        best = v.max(axis=0)
        pad = np.vstack([v[1:2], v, v[-2:-1]])  # mirrored ends: an end point can be a peak
        second = np.abs(pad[:-2] - 2 * v + pad[2:])
        # strict on one side, so that the inside of a plateau (the arm at rest) is not a peak
        peak = (v >= pad[:-2]) & (v >= pad[2:]) & ((v > pad[:-2]) | (v > pad[2:])) & (v + second >= best) & (v > 0)
        k, cols = np.nonzero(peak)
        if len(cols) > self.refine * r:  # r counts the zero rows too, as it always has: the same candidates
            # keep the highest `refine` candidates of each column
            order = np.lexsort((-v[k, cols], cols))
            k, cols = k[order], cols[order]
            rank = np.arange(len(cols)) - np.searchsorted(cols, cols)
            k, cols = k[rank < self.refine], cols[rank < self.refine]
        if not len(cols):
            return best
        dt = self.t[1] - self.t[0]
        lo = np.maximum(0.0, self.t[k] - dt)
        hi = np.minimum(self.tf, self.t[k] + dt)
        starts = _Starts(self.basis, dk, cols)

        def g(x: np.ndarray) -> np.ndarray:
            return np.abs(starts.value(self.trajectory.sample(x)[0]))

        # all intervals at once: golden-section search for the local maximum
        x1, x2 = hi - GOLDEN * (hi - lo), lo + GOLDEN * (hi - lo)
        f1, f2 = g(x1), g(x2)
        for _ in range(30):  # the bracket shrinks to 0.618^30 ~ 5e-7 of a sample spacing
            left = f1 >= f2
            hi = np.where(left, x2, hi)
            lo = np.where(left, lo, x1)
            x1n = np.where(left, hi - GOLDEN * (hi - lo), x2)
            x2n = np.where(left, x1, lo + GOLDEN * (hi - lo))
            fx = g(np.where(left, x1n, x2n))
            f1, f2 = np.where(left, fx, f2), np.where(left, f1, fx)
            x1, x2 = x1n, x2n
        refined = np.maximum(np.maximum(f1, f2), g(0.5 * (lo + hi)))
        np.maximum.at(best, cols, refined)
        return best


class SubspaceTrajectoryMax:
    """TrajectoryMax for a large basis, in the few dimensions the functions span along the trajectory.

    R (k, p) is the trajectory metric's compressed factor (`metric.compressed_factor`):
    along q_r(t) every phi_l is, to 1e-12 of its norm, a combination of k functions
    (k = 128 for the Panda's 13257). With V (p, k) an orthonormal basis of R's row
    space, e(t) = phi(q_r(t)) . dk = psi(t) . (V^T dk) + phi(q_r(t)) (I - V V^T) dk, where
    psi = phi V is kept at the samples with its time derivative: a search costs
    samples x k per row instead of samples x p basis values. The second term is
    bounded at each sample by rho(t) |dk|_2 with rho(t) = |phi(q_r(t)) (I - V V^T)|_2,
    measured once, and added. Between samples the maximum of the cubic Hermite
    interpolant of e (values and derivatives at both ends) is taken: its error is
    below dt^4 / 384 max |d^4 e / dt^4|, about (Omega dt)^4 / 384 of |e| with Omega the
    fastest phase rate sum_j |f_j| |qd_j| (14 rad/s on the Panda's trajectory: 1e-10 at
    5001 samples of 5 s, where the plain sampling of TrajectoryMax needs 20001 and a
    golden-section search).
    """

    def __init__(self, m: ExactModel, trajectory, R: np.ndarray, samples: int = 5001) -> None:
        self.m = m
        self.t = np.linspace(0.0, float(trajectory.tf), samples)
        V, _ = np.linalg.qr(R.T)  # (p, k)
        self.V = V
        q, qd, _ = trajectory.sample(self.t)
        k = V.shape[1]
        self.psi = np.empty((samples, k))
        self.rate = np.empty((samples, k))
        rho = np.empty(samples)
        terms = m.decomposition.terms
        block = max(1, BLOCK // (16 * max(1, m.p)))
        for s0 in range(0, samples, block):
            sl = slice(s0, min(samples, s0 + block))
            phi, dphi = evaluate_rates(terms, q[sl], qd[sl])
            # large products: plain BLAS (`_product` slices the thin ones)
            self.psi[sl] = phi @ V
            self.rate[sl] = dphi @ V
            phi -= self.psi[sl] @ V.T
            rho[sl] = np.sqrt(np.einsum("kl,kl->k", phi, phi))
        self.rho = float(rho.max())

    def __call__(self, dk: np.ndarray) -> np.ndarray:
        dk = np.atleast_2d(dk)
        c = self.V.T @ dk.T  # (k, rows)
        e, de = self.psi @ c, (self.rate @ c) * (self.t[1] - self.t[0])
        v = np.abs(e)
        best = v.max(axis=0)
        # The cubic Hermite on each interval, h(x) = y0 H00 + m0 H10 + y1 H01 + m1 H11 on [0, 1], is at
        # most max(|y0|, |y1|) + 4/27 (|m0| + |m1|) (max |H10| = max |H11| = 4/27): only the intervals
        # where that reaches the sampled maximum can hold a larger value, and only they are solved.
        dm = np.abs(de)
        k, col = np.nonzero(np.maximum(v[:-1], v[1:]) + (4.0 / 27.0) * (dm[:-1] + dm[1:]) > best)
        if len(k):
            y0, y1, m0, m1 = e[k, col], e[k + 1, col], de[k, col], de[k + 1, col]
            a = 6 * y0 + 3 * m0 - 6 * y1 + 3 * m1
            b = -6 * y0 - 4 * m0 + 6 * y1 - 2 * m1
            for x in _quadratic_roots(a, b, m0):
                inside = (x > 0.0) & (x < 1.0)
                x = np.where(inside, x, 0.0)
                h = ((2 * x - 3) * x * x + 1) * y0 + ((x - 2) * x + 1) * x * m0 + (3 - 2 * x) * x * x * y1 + (x - 1) * x * x * m1
                np.maximum.at(best, col, np.where(inside, np.abs(h), 0.0))
        return best + self.rho * np.linalg.norm(dk, axis=1)


def _quadratic_roots(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The real roots of a x^2 + b x + c (elementwise; nan where there is none), stably."""
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = b * b - 4 * a * c
        sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
        qq = -0.5 * (b + np.copysign(sq, b))
        lin = np.abs(a) <= 1e-12 * (np.abs(b) + np.abs(c))
        r1 = np.where(lin, -c / b, qq / a)
        r2 = np.where(lin, np.nan, c / qq)
    return r1, r2


def halton(count: int, dim: int) -> np.ndarray:
    """The first `count` points (count, dim) of the Halton sequence in [0, 1)^dim (skipping 0)."""
    primes = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53][:dim]
    if len(primes) < dim:
        raise ValueError(f"halton: dim = {dim}: expected at most 16")
    out = np.zeros((count, dim))
    idx = np.arange(1, count + 1)
    for d, b in enumerate(primes):
        i, f = idx.copy(), 1.0
        while np.any(i):
            f /= b
            out[:, d] += f * (i % b)
            i //= b
    return out


def local_ascent(fgh, x: np.ndarray, project, iterations: int = 30, radius: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Maximise from the starts x (K, d), keeping each point feasible (project (K, d) -> (K, d)).

    fgh(points (K, d)) -> value (K,), gradient (K, d), Hessian (K, d, d) of each
    start's own objective. Trust-region Newton: the step s = (mu I - H)^-1 g with
    mu = max(0, lambda_max(H)) + |g| / radius is an ascent step no longer than the
    radius, and the plain Newton step near a maximum; a step is taken only if it
    increases the value, so the result is never below the start's value.
    """
    x = project(np.array(x, dtype=float))
    K, d = x.shape
    f, g, H = fgh(x)
    rad = np.full(K, radius)
    eye = np.eye(d)
    for _ in range(iterations):
        lam = np.linalg.eigvalsh(H)[:, -1]
        gn = np.linalg.norm(g, axis=1)
        # the last term keeps mu I - H regular where g = 0 and H is singular (a flat direction)
        mu = np.maximum(lam, 0.0) + gn / rad + 1e-12 * (1.0 + np.abs(H).sum(axis=(1, 2)))
        step = np.linalg.solve(mu[:, None, None] * eye - H, g[..., None])[..., 0]
        trial = project(x + step)
        ft, gt, Ht = fgh(trial)
        up = ft > f
        x = np.where(up[:, None], trial, x)
        f = np.where(up, ft, f)
        g = np.where(up[:, None], gt, g)
        H = np.where(up[:, None, None], Ht, H)
        rad = np.where(up, 2.0 * rad, 0.25 * rad)
    return x, f


class BoxMax:
    """max over the joint-limit box of |e_m(q)| for error coefficients dK (r, p).

    Dense points: the box's vertices (up to 2^10 of them) and `samples` points of
    a Halton sequence, whose basis values are kept (if they fit in CACHE) so that
    one instance serves many dK; then local ascent (projected on the box) from
    the `refine` best points of each column.
    """

    def __init__(self, m: ExactModel, samples: int = 32768, refine: int = 4) -> None:
        self.m, self.refine = m, refine
        lim = m.robot.position_limits
        self.lo, self.hi = lim[:, 0], lim[:, 1]
        pts = self.lo + (self.hi - self.lo) * halton(samples, m.n)
        if m.n <= 10:
            corners = np.array(np.meshgrid(*lim, indexing="ij")).reshape(m.n, -1).T
            pts = np.vstack([corners, pts])
        self.points = pts
        self.basis = _Basis(m.decomposition.terms)
        self.samples = _Samples(self.basis, pts)

    def __call__(self, dk: np.ndarray) -> np.ndarray:
        return _max_over_points(self.samples, dk, self.points, lambda x: x, lambda x, starts: starts.derivatives(x),
                                lambda x: np.clip(x, self.lo, self.hi), self.refine)


def _max_over_points(samples: _Samples, dk: np.ndarray, pts: np.ndarray, to_q, derivs, project, refine: int) -> np.ndarray:
    """max |phi(q) @ dk.T| (r,) per row of dk (r, p) over the points (M, d), then local ascent from the best of each.

    samples: the basis at the points' joint positions to_q(pts) (M, n);
    derivs(x, starts) -> e, de/dx, d2e/dx2 at x (K, d) of each start's own e
    (a `_Starts`), for the ascent.
    """
    out = np.zeros(np.atleast_2d(dk).shape[0])
    dk, used = samples.basis.take(dk)
    if not len(used):
        return out
    plan = samples.plan(dk)
    r = len(used)
    # the best `refine` points per column, kept across blocks
    keep_v = np.full((refine, r), -1.0)
    keep_i = np.zeros((refine, r), dtype=int)
    floats = samples.step(plan)[1]
    scratch = np.empty(floats) if floats else None  # one buffer for every block
    for s in range(0, len(pts), 8192):  # merged 8192 points at a time, as ever: ties fall the same way
        v = samples.errors(plan, s, min(len(pts), s + 8192), scratch)
        allv = np.vstack([keep_v, v])
        alli = np.vstack([keep_i, np.arange(s, s + len(v))[:, None].repeat(r, axis=1)])
        order = np.argsort(-allv, axis=0)[:refine]
        keep_v = np.take_along_axis(allv, order, axis=0)
        keep_i = np.take_along_axis(alli, order, axis=0)
    best = keep_v[0].clip(min=0.0)
    cols = np.tile(np.arange(r), refine)
    x0 = pts[keep_i.ravel()]
    active = keep_v.ravel() > 0
    cols, x0 = cols[active], x0[active]
    if len(cols):
        starts = _Starts(samples.basis, dk, cols)
        sign = np.sign(starts.value(to_q(x0)))  # maximise the signed error: smooth where |e| peaks

        def fgh(x: np.ndarray):
            f, df, d2f = derivs(x, starts)
            return sign * f, sign[:, None] * df, sign[:, None, None] * d2f

        _, fx = local_ascent(fgh, x0, project)
        np.maximum.at(best, cols, fx)
    out[used] = best
    return out


def tube_max(m: ExactModel, trajectory, dk: np.ndarray, shape: np.ndarray, times: int = 1001, directions: int = 128, refine: int = 16) -> np.ndarray:
    """max over t in [0, tf] and q_e in E_q of |e_m(q_r(t) + q_e)| (Eq. 10).

    E_q = {shape @ u : |u| <= 1} (an ellipsoid, `shape` (n, n)). The dense set
    holds, at every one of `times` instants, the centre, the ends of the axes,
    the pair diagonals (+-e_i +- e_j)/sqrt 2 and `directions` Halton directions on
    the sphere; local ascent then moves (t, u) jointly, with t clipped to
    [0, tf] and u to the unit ball.
    """
    n = m.n
    tf = float(trajectory.tf)
    g = halton(directions, n) * 2.0 - 1.0
    # the coefficients depend on few joints at a time, so the axes and the pair diagonals come first
    pairs = [np.eye(n)[i] * a + np.eye(n)[j] * b for i in range(n) for j in range(i + 1, n) for a in (-1, 1) for b in (-1, 1)]
    pairs = np.array(pairs).reshape(-1, n) / np.sqrt(2.0)
    dirs = np.vstack([np.zeros(n), np.eye(n), -np.eye(n), pairs, g / np.linalg.norm(g, axis=1, keepdims=True)])
    t = np.linspace(0.0, tf, times)
    pts = np.hstack([np.repeat(t, len(dirs))[:, None], np.tile(dirs, (times, 1))])

    def to_q(x: np.ndarray) -> np.ndarray:
        return trajectory.sample(x[:, 0])[0] + x[:, 1:] @ shape.T

    def derivs(x: np.ndarray, starts: _Starts):
        # q(t, u) = q_r(t) + A u: dq/dt = qd_r, d2q/dt2 = qdd_r, dq/du = A
        qr, qdr, qddr = trajectory.sample(x[:, 0])
        e, de, d2e = starts.derivatives(qr + x[:, 1:] @ shape.T)
        J = np.concatenate([qdr[:, :, None], np.broadcast_to(shape, (len(x), n, n))], axis=2)  # (K, n, 1 + n)
        dx = np.einsum("ki,kia->ka", de, J)
        d2x = np.einsum("kia,kib->kab", J, np.einsum("kij,kjb->kib", d2e, J))
        d2x[:, 0, 0] += np.einsum("ki,ki->k", de, qddr)
        return e, dx, d2x

    def project(x: np.ndarray) -> np.ndarray:
        u = x[:, 1:]
        norm = np.linalg.norm(u, axis=1, keepdims=True)
        return np.hstack([np.clip(x[:, :1], 0.0, tf), np.where(norm > 1.0, u / np.where(norm > 0, norm, 1.0), u)])

    # the joint positions of all the points (small next to their basis values, which
    # serve one dK here and are not kept)
    q = np.vstack([to_q(pts[s : s + 8192]) for s in range(0, len(pts), 8192)])
    return _max_over_points(_Samples(_Basis(m.decomposition.terms), q, keep=False), dk, pts, to_q, derivs, project, refine)
