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

What a search evaluates is a lower estimate of the maximum (`Maxima.found`). Its
upper bound (`Maxima.bound`) is proved: the domain is covered by cells, each
bounded by its centre's value and gradient and the Taylor remainder of
`generator.remainder`, and the cells whose bound exceeds (1 + tol) found are
split (`_branch_and_bound`) until none does or a budget of evaluations is spent;
the bound is the largest cell bound, so a spent budget makes it looser, never
wrong. Along a trajectory the dense samples are the first cells (between two
samples |e| <= the larger end + h^2/8 max |e''|).
"""
from __future__ import annotations

import hashlib
import sys
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from .basis import evaluate_derivatives, evaluate_rates
from .model import ExactModel
from .progress import task
from .remainder import Jets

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
TOL = 0.02  # a cell is split while its bound exceeds (1 + TOL) times the largest value found
CELL_TOL = 0.15  # the same over the tube of Eq. 10 and the box, whose n + 1 and n dimensions cost more cells
# work per search call, in basis-function evaluations (a cell costs its row's functions), before the
# bound is taken as it stands: ~5 s here on a busy machine, ~4 10^5 cells of the PUMA 560 coefficients
BUDGET = 15_000_000
TUBE_BUDGET = 40_000_000  # the tube's: its n + 1 dimensions need more cells to reach CELL_TOL (the PUMA 560 tube reaches it at 4e7, not at 1.5e7)
BATCH = 1 / 32  # the share of the budget a round of the best-first split may take
# A cell whose bound is below FLOOR times its row's triangle bound (sum_l |c_l| max |phi_l|) is not split
# further, whatever was found: an error that vanishes on the domain (a joint the trajectory holds still)
# has found = 0, and without a floor its cells would be halved until the budget is spent.
FLOOR = 1e-12
# Results kept per process, keyed by the content of everything a search's result depends on
# (its class, its basis, trajectory, box or tube, its parameters, the constants above and dK):
# generate's robust and adaptive laws, verify's rebuild and a sweep's candidates ask for the same
# proofs again. Entries are two (r,) arrays; 0 turns the memo off.
MEMO = 256
_MEMO: "OrderedDict[bytes, Maxima]" = OrderedDict()


@dataclass(frozen=True)
class Maxima:
    """A maximum search's result per error coefficient (r,): what it found and what it proved.

    found: the largest |e| at the points the search evaluated, a lower estimate of the
    maximum; bound: a proved upper bound of the maximum (bound >= found).
    """

    found: np.ndarray
    bound: np.ndarray


def _digest(*parts) -> bytes:
    """A content hash of numbers, strings and arrays (their dtype, shape and bytes)."""
    h = hashlib.sha256()
    for part in parts:
        if isinstance(part, np.ndarray):
            h.update(f"{part.dtype}{part.shape}".encode())
            h.update(np.ascontiguousarray(part).tobytes())
        else:
            h.update(repr(part).encode())
        h.update(b"|")
    return h.digest()


def _constants() -> tuple:
    """The module's tuning constants as they stand (tests and users may set them)."""
    mod = sys.modules[__name__]
    return tuple(getattr(mod, k) for k in ("BLOCK", "CACHE", "COS", "OUTER", "FIXED", "FIXED_LOCAL", "SHARED", "FACTOR",
                                           "SMALL", "TOL", "CELL_TOL", "BUDGET", "TUBE_BUDGET", "BATCH", "FLOOR"))


def _basis_key(basis: "_Basis") -> bytes:
    return _digest(basis.order, basis.freq, basis.powers, basis.is_sin)


class _Search:
    """A maximum search: `both(dk)` gives its Maxima, calling it gives the proved bound (r,).

    A search defines `_both` and `key` (bytes: a hash of everything `_both`'s result depends
    on besides dk); `both` memoises by it.
    """

    key: bytes

    def both(self, dk: np.ndarray) -> Maxima:
        dk = np.atleast_2d(np.asarray(dk, dtype=float))
        what = (f"search: the largest errors of {len(dk)} coefficient{'s' if len(dk) != 1 else ''} and their bounds "
                f"({type(self).__name__})")
        if MEMO <= 0:
            with task(what):
                return self._both(dk)
        k = _digest(type(self).__name__, self.key, _constants(), dk)
        hit = _MEMO.get(k)
        if hit is None:
            with task(what):
                hit = self._both(dk)
            _MEMO[k] = Maxima(hit.found.copy(), hit.bound.copy())
            while len(_MEMO) > MEMO:
                _MEMO.popitem(last=False)
        else:
            _MEMO.move_to_end(k)
        return Maxima(hit.found.copy(), hit.bound.copy())

    def _both(self, dk: np.ndarray) -> Maxima:  # pragma: no cover - every search defines it
        raise NotImplementedError

    def found(self, dk: np.ndarray) -> np.ndarray:
        """(r,) the search's largest values without the bound's cells: a lower estimate of the maximum."""
        return self.both(dk).found

    def __call__(self, dk: np.ndarray) -> np.ndarray:
        return self.both(dk).bound


class _Cells:
    """How a search's cells map to joint space: q(x) for cell coordinates x (d of them).

    at(x (K, d)) -> q (K, n), J = dq/dx (K, n, d) (None for the identity), and the second
    derivative of q along the cell's first coordinate, time (K, n) (None for the identity); reach(w (K, d)) ->
    W, Z, Y (K, n): proved bounds, over a cell of half-widths w and along any of its
    segments x_c + s v (|v| <= w), of |dq/ds|, |d^2q/ds^2| and |d^3q/ds^3|; scale (d,):
    a typical |dq/dx_d| summed over the joints, to weigh the coordinates when splitting.
    """

    def at(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover
        raise NotImplementedError

    def reach(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover
        raise NotImplementedError


class _AlongCells(_Cells):
    """x = (t,): q = q_r(t)."""

    def __init__(self, trajectory) -> None:
        self.trajectory = trajectory
        self.sup = [trajectory.sup(k) for k in (1, 2, 3)]
        self.scale = np.array([self.sup[0].sum()])

    def sample(self, t: np.ndarray):
        """q_r, qd_r, qdd_r (K, n) at the times t (K,), each distinct time evaluated once: cells split in
        (t, u) share their centres' times, and a Fourier trajectory costs more than its lookup."""
        u, inverse = np.unique(t, return_inverse=True)
        if len(u) == len(t):
            return self.trajectory.sample(t)
        return tuple(a[inverse.ravel()] for a in self.trajectory.sample(u))

    def at(self, x):
        q, qd, qdd = self.sample(x[:, 0])
        return q, qd[:, :, None], qdd

    def reach(self, w):
        wt = w[:, :1]
        return wt * self.sup[0], wt**2 * self.sup[1], wt**3 * self.sup[2]


class _BoxCells(_Cells):
    """x = q."""

    def __init__(self, n: int) -> None:
        self.n, self.scale = n, np.ones(n)

    def at(self, x):
        return x, None, None  # J = I: the gradient and Hessian are the joint-space ones

    def reach(self, w):
        return w, np.zeros_like(w), np.zeros_like(w)


class _TubeCells(_AlongCells):
    """x = (t, u): q = q_r(t) + A u."""

    def __init__(self, trajectory, shape: np.ndarray) -> None:
        super().__init__(trajectory)
        self.A, self.absA = shape, np.abs(shape)
        self.scale = np.concatenate([self.scale, self.absA.sum(axis=0)])

    def at(self, x):
        qr, qdr, qddr = self.sample(x[:, 0])
        J = np.concatenate([qdr[:, :, None], np.broadcast_to(self.A, (len(x),) + self.A.shape)], axis=2)
        return qr + x[:, 1:] @ self.A.T, J, qddr

    def reach(self, w):
        W, Z, Y = super().reach(w)
        return W + w[:, 1:] @ self.absA.T, Z, Y


def _forms(rows: np.ndarray, W: np.ndarray, H: np.ndarray, T3: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
    """H[row] W (K, n) and T3[row][W, W, W] (K,) for every cell, row by row (one matrix product each)."""
    K, n = W.shape
    HW = np.empty((K, n))
    cube = None if T3 is None else np.empty(K)
    order = np.argsort(rows, kind="stable")
    cuts = np.flatnonzero(np.diff(rows[order])) + 1
    for idx in np.split(order, cuts):
        r = rows[idx[0]]
        Wr = W[idx]
        HW[idx] = Wr @ H[r]
        if T3 is not None:
            WW = (Wr[:, :, None] * Wr[:, None, :]).reshape(len(idx), n * n)
            cube[idx] = np.einsum("ki,ki->k", WW @ T3[r].reshape(n * n, n), Wr)
    return HW, cube


def _branch_and_bound(basis: "_Basis", dk: np.ndarray, jets: Jets, cells: _Cells, rows: np.ndarray, lo: np.ndarray,
                      hi: np.ndarray, found: np.ndarray, feasible=None, linear=None, tol: float | None = None,
                      budget: int | None = None, ub: np.ndarray | None = None, contains=None) -> np.ndarray:
    """Proved upper bounds (R,) of max |e_row| over the cells [lo, hi] (C, d), cell c belonging to rows[c].

    e_row(q) = dk[row] . phi(q) (dk (R, p) in the basis order), q = q(x) as `cells` maps it.
    A cell's bound is Taylor's at its centre x_c with the exact value, gradient and (for
    trigonometric bases) Hessian there:

      |e| + |grad e| . w + 1/2 w^T |Hess e| w + 1/6 (T3[W, W, W] + 3 W^T H Z + g . Y)

    (third order: T3 = sum_l |c_l| |k_l|^3), or |e| + |grad e| . w + 1/2 (W^T H W + g . Z)
    (second order, for bases with monomials of prismatic coordinates, see
    `generator.remainder`), plus the rounding allowance. Cells above (1 + tol) found are
    halved along the coordinate with the largest share of their bound, until none is or
    `budget` basis-function evaluations are spent (then the bound is taken as it stands, and
    never above the triangle inequality sum_l |c_l| max |phi_l|).
    found (R,) is raised in place to the centre values. feasible(lo, hi) -> (C,) bool
    drops the cells outside the domain; linear(x, w, e, de) -> (K,) replaces the bound
    |e| + |grad e| . w over the cell's part of the domain; contains(x) -> (K,) bool says which
    centres lie in the domain (only their values raise found). ub (C,): bounds the cells already
    have (default: the triangle inequality's). A row without cells gets 0.
    """
    tol = TOL if tol is None else tol
    budget = BUDGET if budget is None else budget
    # rows with the same coefficients (h_ijk = h_ikj ...) have the same maximum: bound each once
    triangle = jets.triangle(dk)
    ub = triangle[rows] if ub is None else np.minimum(ub, triangle[rows])
    uniq, inverse = np.unique(dk, axis=0, return_inverse=True)
    inverse = inverse.ravel()
    if len(uniq) < len(dk):
        dk = uniq
        low = np.zeros(len(dk))
        np.maximum.at(low, inverse, found)
        cells_ = np.unique(np.hstack([inverse[rows][:, None], lo, hi, ub[:, None]]), axis=0)
        d = lo.shape[1]
        out = _branch_and_bound(basis, dk, jets, cells, cells_[:, 0].astype(int), cells_[:, 1 : 1 + d],
                                cells_[:, 1 + d : 1 + 2 * d], low, feasible, linear, tol, budget, cells_[:, -1], contains)
        np.maximum(found, low[inverse], out=found)
        return out[inverse]
    return _cells_bound(basis, dk, jets, cells, rows, lo, hi, found, feasible, linear, tol, budget, ub, contains)


def _cells_bound(basis, dk, jets, cells, rows, lo, hi, found, feasible, linear, tol, budget, ub, contains) -> np.ndarray:
    """`_branch_and_bound` on rows without duplicates; ub (C,) the cells' bounds known so far.

    Best first: the open cells (bound above (1 + tol) found) wait in a pool, and each round
    halves those whose bound is the largest against their row's found value, as many as
    BATCH of the budget allows; so a spent budget leaves the bound as low as its work could.
    """
    work = np.count_nonzero(dk, axis=1)
    g, H = jets.of(dk)
    T3 = jets.cubic(dk)
    reach = float(np.abs(basis.freq).sum(axis=1).max() * max(1.0, float(np.max(cells.reach(0.5 * (hi - lo))[0]))))
    rnd = jets.rounding(dk, reach)
    out = np.zeros(len(found))
    floor = FLOOR * jets.triangle(dk)

    def evaluate(rows, lo, hi, ub):
        """The cells' bounds (Taylor's, or their parent's if smaller: both cover them) and split weights."""
        x, w = 0.5 * (lo + hi), 0.5 * (hi - lo)
        q, J, acc = cells.at(x)
        e, dq, d2q = _Starts(basis, dk, rows).derivatives(q)
        held = slice(None) if contains is None else contains(x)  # a centre outside the domain is no value it takes
        np.maximum.at(found, rows[held], np.abs(e[held]))
        de = dq if J is None else (dq[:, None, :] @ J)[:, 0]
        W, Z, Y = cells.reach(w)
        HW, WTW = _forms(rows, W, H, T3)
        first = np.abs(de) * w
        if T3 is None:
            quad = np.zeros_like(w)
            tail = 0.5 * (np.einsum("ki,ki->k", W, HW) + np.einsum("ki,ki->k", g[rows], Z))
        else:
            d2e = d2q if J is None else np.swapaxes(J, 1, 2) @ d2q @ J
            if J is not None:
                d2e[:, 0, 0] += np.einsum("ki,ki->k", dq, acc)  # time coordinates first: q'' along t
            quad = 0.5 * w * (np.abs(d2e) @ w[:, :, None])[:, :, 0]
            tail = (WTW + 3.0 * np.einsum("ki,ki->k", HW, Z) + np.einsum("ki,ki->k", g[rows], Y)) / 6.0
        linear_part = np.abs(e) + first.sum(axis=1) if linear is None else linear(x, w, e, de)
        wide = w * cells.scale
        share = first + quad + tail[:, None] * wide / np.maximum(wide.sum(axis=1, keepdims=True), np.finfo(float).tiny)
        return np.minimum(ub, linear_part + quad.sum(axis=1) + tail + rnd[rows]), np.argmax(share, axis=1)

    def retire(rows, ub):
        """Record the cells that need no split; the mask of those that do."""
        open_ = (ub > (1.0 + tol) * found[rows]) & (ub > floor[rows])
        np.maximum.at(out, rows[~open_], ub[~open_])
        return open_

    spent = int(work[rows].sum())
    if spent > budget:  # not even one look at every cell: the bounds they came with
        np.maximum.at(out, rows, ub)
        return out
    ub, axis = evaluate(rows, lo, hi, ub)
    keep = retire(rows, ub)
    pool = _Pool(rows[keep], lo[keep], hi[keep], ub[keep], axis[keep])
    tiny = np.finfo(float).tiny
    while True:
        at = pool.live()
        keep = retire(pool.rows[at], pool.ub[at])  # found may have risen since they were bounded
        pool.drop(at[~keep])
        at = at[keep]
        if not len(at):
            break
        prow = pool.rows[at]
        pw = work[prow]
        key = -pool.ub[at] / np.maximum(found[prow], tiny)
        order = _smallest_first(key, pw, lambda first: min(budget - spent, max(BATCH * budget, 2 * int(pw[first]))))
        room = min(budget - spent, max(BATCH * budget, 2 * int(pw[order[0]])))
        take = at[order[np.cumsum(2 * pw[order]) <= room]]
        if not len(take):
            break
        rows, lo, hi, ub, d = pool.rows[take], pool.lo[take], pool.hi[take], pool.ub[take], pool.axis[take]
        pool.drop(take)
        k = np.arange(len(rows))
        mid = 0.5 * (lo[k, d] + hi[k, d])
        lo2, hi1 = lo.copy(), hi.copy()
        hi1[k, d] = mid
        lo2[k, d] = mid
        rows, lo, hi, ub = np.concatenate([rows, rows]), np.vstack([lo, lo2]), np.vstack([hi1, hi]), np.concatenate([ub, ub])
        if feasible is not None:
            inside = feasible(lo, hi)
            rows, lo, hi, ub = rows[inside], lo[inside], hi[inside], ub[inside]
        spent += int(work[rows].sum())
        ub, axis = evaluate(rows, lo, hi, ub)
        keep = retire(rows, ub)
        pool.append(rows[keep], lo[keep], hi[keep], ub[keep], axis[keep])
    at = pool.live()
    np.maximum.at(out, pool.rows[at], pool.ub[at])  # what the budget left open stands as bounded
    return out


class _Pool:
    """`_cells_bound`'s open cells in the order they joined: arrays grown by doubling, and a mask of the live ones.

    Dropping a cell clears its mask entry instead of copying the pool (which reaches 1.4e6 cells of 2 d + 3 numbers
    on the UR5's tube, 44 rounds); the live cells' order, in which the best-first split breaks its ties, is that of
    a pool rebuilt each round as [the cells not split, in their order] + [the new open cells]. Dead entries are
    squeezed out when they are the larger part.
    """

    def __init__(self, rows, lo, hi, ub, axis) -> None:
        self.rows, self.lo, self.hi, self.ub, self.axis = rows, lo, hi, ub, axis
        self.alive = np.ones(len(rows), dtype=bool)
        self.size, self.count = len(rows), len(rows)

    def live(self) -> np.ndarray:
        """The live cells' indices, ascending (their order in the pool)."""
        if 2 * self.count < self.size:
            at = np.flatnonzero(self.alive[: self.size])
            self.rows, self.lo, self.hi, self.ub, self.axis = (a[at] for a in (self.rows, self.lo, self.hi, self.ub, self.axis))
            self.alive = np.ones(len(at), dtype=bool)
            self.size = self.count = len(at)
        return np.flatnonzero(self.alive[: self.size])

    def drop(self, at: np.ndarray) -> None:
        self.alive[at] = False
        self.count -= len(at)

    def append(self, rows, lo, hi, ub, axis) -> None:
        k = len(rows)
        if self.size + k > len(self.rows):
            grow = max(2 * len(self.rows), self.size + k)
            arrays = []
            for a in (self.rows, self.lo, self.hi, self.ub, self.axis, self.alive):
                b = np.zeros((grow,) + a.shape[1:], dtype=a.dtype)
                b[: self.size] = a[: self.size]
                arrays.append(b)
            self.rows, self.lo, self.hi, self.ub, self.axis, self.alive = arrays
        end = self.size + k
        self.rows[self.size : end], self.lo[self.size : end], self.hi[self.size : end] = rows, lo, hi
        self.ub[self.size : end], self.axis[self.size : end], self.alive[self.size : end] = ub, axis, True
        self.size, self.count = end, self.count + k


def _smallest_first(key: np.ndarray, work: np.ndarray, room) -> np.ndarray:
    """The start of np.argsort(key, kind="stable") (K,): at least the cells a round of `_cells_bound` can take.

    room(first) is the round's room (in basis-function evaluations) when `first` is the stable sort's first cell, a
    cell costing 2 work. The cells with a key at most some v, in index order and sorted stably by key, are exactly
    the stable sort's first ones (its ties in index order too); once they cost more than the room, the round takes
    its cells from among them, the same cells in the same order as from the full sort. v is raised along a sorted
    sample of the keys until they do: no sort of the whole pool (1.4e6 cells on the UR5's tube) and no
    np.partition (whose selection degrades to ~0.1 s a call on these nearly ordered keys).
    """
    cost = 2 * work
    r = room(int(np.argmin(key)))  # argmin: the first of the smallest
    if np.isnan(key).any() or cost.sum() <= r:  # NaN sorts last and fails every <=; or the round takes all: sort all
        return np.argsort(key, kind="stable")
    sample = np.sort(key[:: max(1, len(key) // 4096)])
    last = len(sample) - 1
    place = min(last, int(np.ceil(len(sample) * 2.0 * r / cost.sum())))  # twice the room's share of the pool, first
    while True:
        head = np.flatnonzero(key <= sample[place])
        if cost[head].sum() > r:
            return head[np.argsort(key[head], kind="stable")]
        if place == last:  # keys above the largest sampled one may be needed
            return np.argsort(key, kind="stable")
        place = min(last, 2 * place + 1)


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


class TrajectoryMax(_Search):
    """max over t in [0, tf] of |e_m(q_r(t))| for error coefficients dK (r, p).

    The dense samples (`samples` equispaced times) are computed once, so one
    instance serves many dK (the zeta sweep); their basis values are kept if
    they fit in CACHE. found: the samples, then golden-section search around every
    sampled local maximum that could beat the column's
    sampled maximum: near a peak a smooth function rises above its sampled value
    by about an eighth of its second difference there, so a peak is refined
    when its value plus its whole second difference reaches the maximum (at most
    `refine` of them per column, the highest). bound: between two samples h apart,
    |e| <= max(|e| at the ends) + h^2/8 max|e''| (the error of the linear interpolant),
    with |e''| <= qd^T H qd + g . qdd over the trajectory's own proved bounds of |qd_r|
    and |qdd_r| (`Trajectory.sup`); the intervals where that exceeds (1 + TOL) found are
    split further (`_branch_and_bound`).
    """

    def __init__(self, m: ExactModel, trajectory, samples: int = 20001, refine: int = 8) -> None:
        self.m, self.trajectory, self.refine = m, trajectory, refine
        self.tf = float(trajectory.tf)
        self.t = np.linspace(0.0, self.tf, samples)
        self.basis = _Basis(m.decomposition.terms)
        self.samples = _Samples(self.basis, trajectory.sample(self.t)[0])
        self.jets = Jets(self.basis.freq, self.basis.powers, trajectory.sup(0))
        self.key = _digest(_basis_key(self.basis), trajectory.digest, samples, refine)

    def _both(self, dk: np.ndarray) -> Maxima:
        r = np.atleast_2d(dk).shape[0]
        found, bound = np.zeros(r), np.zeros(r)
        dk, used = self.basis.take(dk)
        if len(used):
            found[used], bound[used] = self._search(dk, r)
        return Maxima(found, bound)

    def found(self, dk: np.ndarray) -> np.ndarray:
        r = np.atleast_2d(dk).shape[0]
        out = np.zeros(r)
        dk, used = self.basis.take(dk)
        if len(used):
            out[used] = self._refine(dk, self.samples.errors(self.samples.plan(dk), 0, len(self.t)), r)
        return out

    def _search(self, dk: np.ndarray, r: int) -> tuple[np.ndarray, np.ndarray]:
        """found and bound (len(dk),) for the rows dk (in the basis order, each with a nonzero) of a dK with r rows."""
        v = self.samples.errors(self.samples.plan(dk), 0, len(self.t))
        best = self._refine(dk, v, r)
        return best, _interval_bounds(self, dk, v, best)

    def _refine(self, dk: np.ndarray, v: np.ndarray, r: int) -> np.ndarray:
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


def _interval_bounds(search, dk: np.ndarray, v: np.ndarray, found: np.ndarray, slack: np.ndarray | float = 0.0) -> np.ndarray:
    """Proved bounds (R,) of max_t |e| from values v (S, R) at the equispaced times search.t, within `slack` (R,) of e.

    Between samples h apart |e| <= the larger end + h^2/8 max |e''| (+ slack + rounding),
    max |e''| <= qd^T H qd + g . qdd over the trajectory's proved bounds. The intervals
    where that exceeds (1 + TOL) found go to `_branch_and_bound`, whose cells are
    evaluated exactly (found (R,) is raised in place to the values it meets).
    """
    h = search.t[1] - search.t[0]
    g, H = search.jets.of(dk)
    qd, qdd = search.trajectory.sup(1), search.trajectory.sup(2)
    curvature = np.einsum("i,rij,j->r", qd, H, qd) + g @ qdd
    tail = h * h / 8.0 * curvature + slack + search.jets.rounding(dk)
    ub = np.maximum(v[:-1], v[1:]) + tail
    flag = ub > (1.0 + TOL) * found
    bound = np.where(flag, 0.0, ub).max(axis=0)
    i, rows = np.nonzero(flag)
    if len(rows):
        lo, hi = search.t[i][:, None], search.t[i + 1][:, None]
        cells = _AlongCells(search.trajectory)
        bound = np.maximum(bound, _branch_and_bound(search.basis, dk, search.jets, cells, rows, lo, hi, found, ub=ub[i, rows]))
    return np.maximum(bound, found)


class SubspaceTrajectoryMax(_Search):
    """TrajectoryMax for a large basis, in the few dimensions the functions span along the trajectory.

    R (k, p) is the trajectory metric's compressed factor (`metric.compressed_factor`):
    along q_r(t) every phi_l is, to 1e-12 of its norm, a combination of k functions
    (k = 128 for the Panda's 13257). With V (p, k) an orthonormal basis of R's row
    space, e(t) = phi(q_r(t)) . dk = psi(t) . (V^T dk) + phi(q_r(t)) (I - V V^T) dk, where
    psi = phi V is kept at the samples with its time derivative: a search costs
    samples x k per row instead of samples x p basis values. The second term is
    bounded at each sample by rho |dk|_2 with rho = max_t |phi(q_r(t)) (I - V V^T)|_2,
    measured at the samples (with its rounding), and added. found: the maximum of the
    cubic Hermite interpolant of the psi part (values and derivatives at both ends),
    evaluated exactly (every function) where it peaks; bound: that maximum of the
    interpolant plus its error, h^4/384 max |e''''| (from the trajectory's proved bounds
    of its first four derivatives), plus what the psi part's values and slopes miss,
    rho |dk|_2 + 8/27 h rho' |dk|_2 (rho' the same residual of d phi/dt); for bases with
    monomials, TrajectoryMax's interval bounds from the sampled psi part within rho |dk|_2.
    """

    def __init__(self, m: ExactModel, trajectory, R: np.ndarray, samples: int = 5001) -> None:
        self.m, self.trajectory = m, trajectory
        self.t = np.linspace(0.0, float(trajectory.tf), samples)
        V, _ = np.linalg.qr(R.T)  # (p, k)
        self.V = V
        q, qd, _ = trajectory.sample(self.t)
        k = V.shape[1]
        self.psi = np.empty((samples, k))
        self.rate = np.empty((samples, k))
        rho, rho_rate = np.empty(samples), np.empty(samples)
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
            dphi -= self.rate[sl] @ V.T
            rho_rate[sl] = np.sqrt(np.einsum("kl,kl->k", dphi, dphi))
        # the residual phi - psi V^T is formed with an error below (2 k + 2) u |phi|_2 |V|^2 per sample
        # (|phi|_2 <= sqrt(p) for cosines and sines), and its norm with a relative p u more
        eps = np.finfo(float).eps
        self.rho = float(rho.max()) * (1.0 + m.p * eps) + (2 * k + 2) * eps * np.sqrt(m.p)
        # d phi/dt is at most |k|.|qd| <= |k|_1 max|qd| per function
        freq = np.abs(np.array([t.freq for t in terms], dtype=float).reshape(len(terms), -1))
        rate = float(np.sqrt(((freq @ trajectory.sup(1)) ** 2).sum()))
        self.rho_rate = float(rho_rate.max()) * (1.0 + m.p * eps) + (2 * k + 2) * eps * rate
        self.basis = _Basis(terms)
        self.jets = Jets(self.basis.freq, self.basis.powers, trajectory.sup(0))
        self.key = _digest(_basis_key(self.basis), trajectory.digest, samples, np.asarray(R, dtype=float))
        # |d^4/dt^4 T(k . q_r(t))| <= a^4 + 6 a^2 b + 3 b^2 + 4 a c + d, with a, b, c, d = |k| . the
        # proved bounds of |qd_r|, |qdd_r|, |qddd_r|, |qdddd_r| (the chain rule to fourth order, |T^(j)| <= 1)
        if not self.basis.powers.any():
            a, b, c, d = (np.abs(self.basis.freq) @ trajectory.sup(j) for j in (1, 2, 3, 4))
            self.fourth = a**4 + 6 * a**2 * b + 3 * b**2 + 4 * a * c + d
        else:
            self.fourth = None

    def _both(self, dk: np.ndarray) -> Maxima:
        dk = np.atleast_2d(dk)
        r = dk.shape[0]
        found, bound = np.zeros(r), np.zeros(r)
        dkb, used = self.basis.take(dk)
        if not len(used):
            return Maxima(found, bound)
        dk = dk[used]
        c = self.V.T @ dk.T  # (k, rows)
        e, de = self.psi @ c, (self.rate @ c) * (self.t[1] - self.t[0])
        v = np.abs(e)
        best = v.max(axis=0)
        at = self.t[np.argmax(v, axis=0)]  # where the found values are evaluated exactly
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
                h = np.where(inside, np.abs(h), 0.0)
                order = np.lexsort((h, col))  # by column, then value: each column's largest last
                last = order[np.r_[col[order][1:] != col[order][:-1], True]]
                up = last[h[last] > best[col[last]]]
                best[col[up]] = h[up]
                at[col[up]] = self.t[k[up]] + x[up] * (self.t[1] - self.t[0])
        rows = np.arange(len(used))
        exact = np.abs(_Starts(self.basis, dkb, rows).value(self.trajectory.sample(at)[0]))
        h = self.t[1] - self.t[0]
        if self.fourth is not None:
            # the cubic Hermite interpolant of e is within h^4/384 max|e''''| of it; the one of the psi
            # part, maximised above, within rho |dk| (the values) + 2 (4/27) h rho' |dk| (the slopes)
            norm = np.linalg.norm(dk, axis=1)
            tail = h**4 / 384.0 * (np.abs(dkb) @ self.fourth) + (self.rho + 8.0 / 27.0 * h * self.rho_rate) * norm
            bound[used] = np.maximum(best * (1.0 + 8 * np.finfo(float).eps) + tail + self.jets.rounding(dkb), exact)
        else:
            bound[used] = _interval_bounds(self, dkb, v, exact, self.rho * np.linalg.norm(dk, axis=1))
        found[used] = exact  # raised in place by the exact evaluations of the split intervals
        return Maxima(found, bound)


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


class BoxMax(_Search):
    """max over the joint-limit box of |e_m(q)| for error coefficients dK (r, p).

    found: dense points (the box's vertices, up to 2^10 of them, and `samples` points
    of a Halton sequence, whose basis values are kept if they fit in CACHE, so that
    one instance serves many dK), then local ascent (projected on the box) from the
    `refine` best points of each column. bound: `_branch_and_bound` from the whole box,
    a cell's remainder 1/2 w^T H w (`generator.remainder`).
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
        self.jets = Jets(self.basis.freq, self.basis.powers, np.maximum(np.abs(self.lo), np.abs(self.hi)))
        self.key = _digest(_basis_key(self.basis), lim, samples, refine)

    def found(self, dk: np.ndarray) -> np.ndarray:
        return _max_over_points(self.samples, dk, self.points, lambda x: x, lambda x, starts: starts.derivatives(x),
                                lambda x: np.clip(x, self.lo, self.hi), self.refine)

    def _both(self, dk: np.ndarray) -> Maxima:
        found = self.found(dk)
        bound = np.zeros(len(found))
        dkb, used = self.basis.take(dk)
        if len(used):
            rows = np.arange(len(used))
            lo, hi = np.tile(self.lo, (len(rows), 1)), np.tile(self.hi, (len(rows), 1))
            f = found[used].copy()
            bound[used] = np.maximum(_branch_and_bound(self.basis, dkb, self.jets, _BoxCells(self.m.n), rows, lo, hi, f,
                                                       tol=CELL_TOL), f)
            found[used] = f
        return Maxima(found, bound)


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
    with task(f"search: {r} errors at {len(pts)} points", total=len(pts)) as t:
        for s in range(0, len(pts), 8192):  # merged 8192 points at a time, as ever: ties fall the same way
            v = samples.errors(plan, s, min(len(pts), s + 8192), scratch)
            allv = np.vstack([keep_v, v])
            alli = np.vstack([keep_i, np.arange(s, s + len(v))[:, None].repeat(r, axis=1)])
            order = np.argsort(-allv, axis=0)[:refine]
            keep_v = np.take_along_axis(allv, order, axis=0)
            keep_i = np.take_along_axis(alli, order, axis=0)
            t.advance(len(v))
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


class TubeMax(_Search):
    """max over t in [0, tf] and q_e in E_q of |e_m(q_r(t) + q_e)| (Eq. 10).

    E_q = {shape @ u : |u| <= 1} (an ellipsoid, `shape` (n, n)). found: at every one
    of `times` instants, the centre, the ends of the axes, the pair diagonals
    (+-e_i +- e_j)/sqrt 2 and `directions` Halton directions on the sphere; local
    ascent then moves (t, u) jointly, with t clipped to [0, tf] and u to the unit
    ball (and, with `along`, what a search along the trajectory found). bound:
    `_branch_and_bound` over cells in (t, u), from `cells` intervals of time times the
    box [-1, 1]^n; the cells that miss the unit ball are dropped, and the first-order
    term of a cell that crosses its surface is taken over the ball's part only.
    """

    def __init__(self, m: ExactModel, trajectory, shape: np.ndarray, times: int = 1001, directions: int = 128,
                 refine: int = 16, cells: int = 16, along: _Search | None = None) -> None:
        self.along = along  # a search along the trajectory (u = 0): its found values floor the tube's
        self.m, self.trajectory, self.times, self.directions, self.refine, self.cells = m, trajectory, times, directions, refine, cells
        self.shape = np.asarray(shape, dtype=float)
        self.basis = _Basis(m.decomposition.terms)
        reach = np.abs(self.shape).sum(axis=1)  # max |A u|_j over the box |u_d| <= 1
        self.jets = Jets(self.basis.freq, self.basis.powers, trajectory.sup(0) + reach)
        self.key = _digest(_basis_key(self.basis), trajectory.digest, self.shape, times, directions, refine, cells,
                           b"" if along is None else type(along).__name__.encode() + along.key)

    def found(self, dk: np.ndarray) -> np.ndarray:
        found = _tube_search(self.m, self.trajectory, dk, self.shape, self.times, self.directions, self.refine)
        return found if self.along is None else np.maximum(found, self.along.found(dk))

    def _both(self, dk: np.ndarray) -> Maxima:
        m, trajectory, shape = self.m, self.trajectory, self.shape
        found = self.found(dk)
        bound = np.zeros(len(found))
        dkb, used = self.basis.take(dk)
        if not len(used):
            return Maxima(found, bound)
        n, tf = m.n, float(trajectory.tf)

        def linear(x: np.ndarray, w: np.ndarray, e: np.ndarray, de: np.ndarray) -> np.ndarray:
            # over the cell's part of the ball u - u_c lies in the box and in the ball, where
            # max +-du . (u - u_c) = |du|_2 -+ du . u_c: the smaller of the two bounds for each sign
            du, uc = de[:, 1:], x[:, 1:]
            box = np.einsum("ki,ki->k", np.abs(du), w[:, 1:])
            norm, at = np.linalg.norm(du, axis=1), np.einsum("ki,ki->k", du, uc)
            return np.maximum(e + np.minimum(box, norm - at), -e + np.minimum(box, norm + at)) + np.abs(de[:, 0]) * w[:, 0]

        def feasible(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
            gap = np.maximum(0.0, np.maximum(lo[:, 1:], -hi[:, 1:]))  # the box's distance to the origin per axis
            return (gap**2).sum(axis=1) <= 1.0

        edges = np.linspace(0.0, tf, self.cells + 1)
        R = len(used)
        rows = np.repeat(np.arange(R), self.cells)
        lo = np.hstack([np.tile(edges[:-1], R)[:, None], -np.ones((len(rows), n))])
        hi = np.hstack([np.tile(edges[1:], R)[:, None], np.ones((len(rows), n))])
        f = found[used].copy()
        bound[used] = np.maximum(_branch_and_bound(self.basis, dkb, self.jets, _TubeCells(trajectory, shape), rows, lo, hi, f,
                                                   feasible, linear, tol=CELL_TOL, budget=TUBE_BUDGET,
                                                   contains=lambda x: np.einsum("ki,ki->k", x[:, 1:], x[:, 1:]) <= 1.0), f)
        found[used] = f
        return Maxima(found, bound)



def tube_max(m: ExactModel, trajectory, dk: np.ndarray, shape: np.ndarray, times: int = 1001, directions: int = 128, refine: int = 16) -> np.ndarray:
    """The proved bound (r,) of `TubeMax` (Eq. 10) for dK (r, p) over the tube {q_r(t) + shape u : |u| <= 1}."""
    return TubeMax(m, trajectory, shape, times, directions, refine)(dk)


def _tube_search(m: ExactModel, trajectory, dk: np.ndarray, shape: np.ndarray, times: int, directions: int, refine: int) -> np.ndarray:
    """The largest |e_m| (r,) found over the tube: the dense set of `TubeMax`, then local ascent in (t, u)."""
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
