"""Maximum searches for the error bounds: along a trajectory, over the workspace, over a tube.

Each search evaluates |e_m| = |sum_l dK_ml phi_l(q)| for all coefficients m at
once on a dense set of points, then refines the largest local maxima of each
column by a local search that only ever accepts improvements. The result is the
larger of the sampled and the refined values, so it never falls below what the
dense sampling saw, and the refinement recovers what lies between samples.

Memory and time stay bounded for large bases (a 7-joint arm has p ~ 13000
functions): only the rows of dK with a nonzero and the columns they use are
evaluated, rows that use similar columns are taken together (`_split`), and the
basis values are held BLOCK bytes at a time (kept across calls only up to CACHE).
"""
from __future__ import annotations

import numpy as np

from .basis import evaluate_derivatives
from .model import ExactModel

GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0
BLOCK = 256 * 2**20  # bytes: the largest array of basis values (or derivatives) built at a time
CACHE = 512 * 2**20  # bytes: the basis values at a search's dense points are kept across calls up to this
# Costs of a group of rows in `_split`, in multiply-adds per point and row: evaluating
# one basis function at a dense point (a cosine) costs as much as ~150 of them, and a
# group's fixed work (Python, the calls into numpy) ~512 per point in a block.
EVALUATE, FIXED = 150.0, 512.0
# In a local search every start has its own point, so nothing is shared between the
# rows of a group; what a group costs there is its calls into numpy, ~16384 products.
FIXED_LOCAL = 16384.0
# `_Halves`: a complex product in the outer product of its tables costs ~30 multiply-adds;
# groups with fewer columns than FACTOR are always evaluated directly.
OUTER, FACTOR = 30.0, 1024


class _Basis:
    """The basis functions as arrays, cosines first: freq (p, n), powers (p, n), is_sin (p,).

    order (p,): the position in the model's basis of each function here; a dK (r, p)
    is taken into this order by `take`. outer (p, n * n): the f_l f_l^T, for Hessians.
    Cosines before sines let a block of values be computed in place.
    """

    def __init__(self, terms) -> None:
        sin = np.array([t.trig == "sin" for t in terms], dtype=bool)
        self.order = np.argsort(sin, kind="stable")
        self.terms = tuple(terms[l] for l in self.order)
        p = len(terms)
        self.freq = np.array([t.freq for t in self.terms], dtype=float).reshape(p, -1)
        self.powers = np.array([t.powers for t in self.terms], dtype=int).reshape(p, -1)
        self.is_sin = sin[self.order]
        self.outer = (self.freq[:, :, None] * self.freq[:, None, :]).reshape(p, -1)
        self.n = self.freq.shape[1]

    def take(self, dk: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """dK (r, p) in this order, restricted to its rows with a nonzero (the others have max 0), and those rows."""
        dk = np.atleast_2d(np.asarray(dk, dtype=float))
        used = np.flatnonzero(np.any(dk != 0, axis=1))
        return dk[used][:, self.order], used

    def values(self, q: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """phi_cols(q) (N, len(cols)) for q (N, n) and ascending cols, as basis.evaluate."""
        out = q @ self.freq[cols].T
        k = len(cols) - np.count_nonzero(self.is_sin[cols])  # ascending: the cosines come first
        np.cos(out[:, :k], out=out[:, :k])
        np.sin(out[:, k:], out=out[:, k:])
        powers = self.powers[cols]
        for j in np.flatnonzero(powers.any(axis=0)):  # prismatic coordinates only
            out *= q[:, j, None] ** powers[:, j]
        return out

    def trig_only(self, cols: np.ndarray) -> bool:
        return not self.powers[cols].any()

    def derivatives(self, q: np.ndarray, cols: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """e_k = sum_l c_kl phi_l(q_k) (K,), its gradient (K, n) and Hessian (K, n, n), for q (K, n), c (K, len(cols)).

        Trigonometric terms T(f.q) need no (K, p, n, n) array: de = (c T') @ F and
        d2e = -(c T) @ (f f^T) are matrix products. Terms with powers (prismatic
        coordinates) take the product rule of basis.evaluate_derivatives.
        """
        if not self.trig_only(cols):
            f, df, d2f = evaluate_derivatives(tuple(self.terms[l] for l in cols), q)
            return np.einsum("kp,kp->k", f, c), np.einsum("kpi,kp->ki", df, c), np.einsum("kpij,kp->kij", d2f, c)
        arg = q @ self.freq[cols].T
        cos, sin = np.cos(arg), np.sin(arg)
        s = self.is_sin[cols]
        cT = c * np.where(s, sin, cos)
        cT1 = c * np.where(s, cos, -sin)  # T' (cos' = -sin, sin' = cos)
        return cT.sum(axis=1), cT1 @ self.freq[cols], -(cT @ self.outer[cols]).reshape(len(q), self.n, self.n)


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
    """exp(i f_l.q) = exp(i fa.q) exp(i fb.q) for the frequencies f_l (u, n) of trigonometric terms.

    The joints are split in two; fa (na, n) are the distinct parts of the f_l on
    the first set (zero on the other), fb (nb, n) on the second. The outer product
    of the two tables holds every f_l (and a few sums that are not in the basis),
    at na + nb complex exponentials per point instead of u sines and cosines.
    index (u,): where f_l is in the outer product (na * nb), row-major.
    """

    def __init__(self, freq: np.ndarray, joints: np.ndarray) -> None:
        mask = np.zeros(freq.shape[1], dtype=bool)
        mask[joints] = True
        fa, ia = np.unique(np.where(mask, freq, 0.0), axis=0, return_inverse=True)
        fb, ib = np.unique(np.where(mask, 0.0, freq), axis=0, return_inverse=True)
        self.fa, self.fb = fa, fb
        self.index = ia.ravel() * len(fb) + ib.ravel()

    @staticmethod
    def best(freq: np.ndarray, rows: int) -> tuple[float, np.ndarray | None]:
        """The cost per point of the cheapest split (see `_Group`) for `rows` rows, and its first set of joints."""
        active = np.flatnonzero(np.any(freq != 0, axis=0))
        span = int(np.abs(freq).max()) if freq.size else 0
        codes = (freq[:, active] + span).astype(np.int64)  # digits base 2 span + 1, one per active joint
        weight = (2 * span + 1) ** np.arange(len(active), dtype=np.int64)
        best, joints = np.inf, None
        for bits in range(2 ** (len(active) - 1) - 1):  # the proper subsets with the last joint (the other half is B)
            first = np.array([(bits >> k) & 1 for k in range(len(active) - 1)] + [1], dtype=bool)
            na = len(np.unique(codes[:, first] @ weight[first]))
            nb = len(np.unique(codes[:, ~first] @ weight[~first]))
            cost = 2 * EVALUATE * (na + nb) + (OUTER + 2 * rows) * na * nb
            if cost < best:
                best, joints = cost, active[first]
        return best, joints

    def width(self) -> int:
        return 2 * len(self.fa) * len(self.fb)

    def values(self, q: np.ndarray) -> np.ndarray:
        """Re and Im of exp(i f.q) over the outer product (N, 2 na nb), interleaved, for q (N, n)."""
        ea, eb = np.exp(1j * (q @ self.fa.T)), np.exp(1j * (q @ self.fb.T))
        return (ea[:, :, None] * eb[:, None, :]).reshape(len(q), -1).view(float)


class _Group:
    """dk[rows] @ phi(q) for a group of rows of dk (in the basis order) over the columns they use.

    Large trigonometric groups are evaluated through `_Halves` when that is cheaper:
    per point and row, a direct evaluation costs (EVALUATE + rows) * cols, the
    split 2 EVALUATE (na + nb) + (OUTER + 2 rows) na nb. Small bases keep the direct
    evaluation: it is cheap there, and it is the reference the other rounds against.
    """

    def __init__(self, basis: _Basis, dk: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> None:
        self.basis, self.rows, self.cols = basis, rows, cols
        self.c = dk[np.ix_(rows, cols)]
        self.halves = None
        if len(cols) >= FACTOR and basis.trig_only(cols):
            cost, joints = _Halves.best(basis.freq[cols], len(rows))
            if cost < (EVALUATE + len(rows)) * len(cols):
                self.halves = _Halves(basis.freq[cols], joints)
                # Re holds the cosines, Im the sines
                self.w = np.zeros((self.halves.width(), len(rows)))
                self.w[2 * self.halves.index + basis.is_sin[cols]] = self.c.T

    def width(self) -> int:
        """Values per point."""
        return len(self.cols) if self.halves is None else self.halves.width()

    def __call__(self, q: np.ndarray, cached: np.ndarray | None = None) -> np.ndarray:
        """dk[rows] @ phi(q) (N, rows) at q (N, n), from the basis values (N, p) if cached."""
        if cached is not None:
            return cached[:, self.cols] @ self.c.T
        if self.halves is not None:
            return self.halves.values(q) @ self.w
        return self.basis.values(q, self.cols) @ self.c.T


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
        return [_Group(self.basis, dk, rows, cols) for rows, cols in _split(dk != 0, EVALUATE, FIXED)]

    def errors(self, plan: list[_Group], start: int, stop: int) -> np.ndarray:
        """|phi(q) @ dk.T| (stop - start, r) at the points start..stop, for the plan of a dk (r, p)."""
        out = np.empty((stop - start, sum(len(g.rows) for g in plan)))
        width = len(self.basis.terms) if self.values is not None else max(g.width() for g in plan)
        step = max(1, BLOCK // (8 * width))
        for s in range(start, stop, step):
            e = min(stop, s + step)
            cached = None if self.values is None else self.values[s:e]
            for g in plan:
                out[s - start : e - start, g.rows] = g(self.q[s:e], cached)
        return np.abs(out, out=out)


class _Starts:
    """e_k(q) = sum_l dk[row_k, l] phi_l(q) at K points, each with its own row of dk (the local searches).

    The starts are taken by groups of their rows (`_split`), so that each touches
    only the columns its group uses, and in chunks of at most BLOCK bytes of values.
    """

    def __init__(self, basis: _Basis, dk: np.ndarray, rows: np.ndarray) -> None:
        self.basis, self.K = basis, len(rows)
        used = np.unique(rows)
        per_row = len(rows) / len(used)  # the products of a group grow with its starts, its fixed work does not
        self.parts = []
        for group, cols in _split(dk[used] != 0, 0.0, FIXED_LOCAL / per_row):
            ks = np.flatnonzero(np.isin(rows, used[group]))
            # about eight arrays (K, cols) in derivatives(), or six (K, cols, n, n) by the product rule
            each = 8 * len(cols) * (8 if basis.trig_only(cols) else 6 * basis.n**2)
            step = max(1, BLOCK // each)
            for s in range(0, len(ks), step):
                k = ks[s : s + step]
                self.parts.append((k, cols, dk[np.ix_(rows[k], cols)]))

    def value(self, q: np.ndarray) -> np.ndarray:
        """e_k(q_k) (K,) for q (K, n)."""
        out = np.empty(self.K)
        for k, cols, c in self.parts:
            out[k] = np.einsum("kp,kp->k", self.basis.values(q[k], cols), c)
        return out

    def derivatives(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """e_k(q_k) (K,), its gradient (K, n) and Hessian (K, n, n) in q, for q (K, n)."""
        n = self.basis.n
        e, de, d2e = np.empty(self.K), np.empty((self.K, n)), np.empty((self.K, n, n))
        for k, cols, c in self.parts:
            e[k], de[k], d2e[k] = self.basis.derivatives(q[k], cols, c)
        return e, de, d2e


class TrajectoryMax:
    """max over t in [0, tf] of |e_m(q_r(t))| for error coefficients dK (r, p).

    The dense samples (`samples` equispaced times) are computed once, so one
    instance serves many dK (the zeta sweep); their basis values are kept if they
    fit in CACHE. Between samples, golden-section
    search around every sampled local maximum that could beat the column's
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
    for s in range(0, len(pts), 8192):
        v = samples.errors(plan, s, min(len(pts), s + 8192))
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

    # the points' joint positions, in blocks as the points' basis values will be
    q = np.vstack([to_q(pts[s : s + 8192]) for s in range(0, len(pts), 8192)])
    return _max_over_points(_Samples(_Basis(m.decomposition.terms), q, keep=False), dk, pts, to_q, derivs, project, refine)
