"""Maximum searches for the error bounds: along a trajectory, over the workspace, over a tube.

Each search evaluates |e_m| = |sum_l dK_ml phi_l(q)| for all coefficients m at
once on a dense set of points, then refines the largest local maxima of each
column by a local search that only ever accepts improvements. The result is the
larger of the sampled and the refined values, so it never falls below what the
dense sampling saw, and the refinement recovers what lies between samples.
"""
from __future__ import annotations

import numpy as np

from .basis import evaluate_derivatives
from .model import ExactModel

GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0


class TrajectoryMax:
    """max over t in [0, tf] of |e_m(q_r(t))| for error coefficients dK (r, p).

    The dense samples (`samples` equispaced times) are computed once, so one
    instance serves many dK (the zeta sweep). Between samples, golden-section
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
        self.phi = m.phi(trajectory.sample(self.t)[0])

    def __call__(self, dk: np.ndarray) -> np.ndarray:
        dk = np.atleast_2d(dk)
        v = np.abs(self.phi @ dk.T)
        best = v.max(axis=0)
        pad = np.vstack([v[1:2], v, v[-2:-1]])  # mirrored ends: an end point can be a peak
        second = np.abs(pad[:-2] - 2 * v + pad[2:])
        # strict on one side, so that the inside of a plateau (the arm at rest) is not a peak
        peak = (v >= pad[:-2]) & (v >= pad[2:]) & ((v > pad[:-2]) | (v > pad[2:])) & (v + second >= best) & (v > 0)
        k, cols = np.nonzero(peak)
        if len(cols) > self.refine * v.shape[1]:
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

        def g(x: np.ndarray) -> np.ndarray:
            return np.abs(np.einsum("kp,kp->k", self.m.phi(self.trajectory.sample(x)[0]), dk[cols]))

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
    a Halton sequence, evaluated once so that one instance serves many dK; then
    local ascent (projected on the box) from the `refine` best points of each column.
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
        self.phi = m.phi(pts)

    def __call__(self, dk: np.ndarray) -> np.ndarray:
        terms = self.m.decomposition.terms
        return _max_over_points(self.m.phi, lambda x, c: _combine(evaluate_derivatives(terms, x), c), np.atleast_2d(dk), self.points,
                                lambda x: np.clip(x, self.lo, self.hi), self.refine, values=self.phi)


def _combine(derivatives, c: np.ndarray):
    """e = phi . c, its gradient and Hessian, from those of phi (K, p), (K, p, d), (K, p, d, d) and c (K, p)."""
    f, df, d2f = derivatives
    return np.einsum("kp,kp->k", f, c), np.einsum("kpi,kp->ki", df, c), np.einsum("kpij,kp->kij", d2f, c)


def _max_over_points(phi, derivs, dk: np.ndarray, pts: np.ndarray, project, refine: int, values: np.ndarray | None = None) -> np.ndarray:
    """max |phi(x) @ dk.T| per column over the points (M, d), then local ascent from the best of each column.

    derivs(x, c) -> e, de/dx, d2e/dx2 of e = phi(x) @ c[k] at each x[k] (K, d), for the ascent.
    """
    r = dk.shape[0]
    # the best `refine` points per column, kept across blocks
    keep_v = np.full((refine, r), -1.0)
    keep_i = np.zeros((refine, r), dtype=int)
    for s in range(0, len(pts), 8192):
        block = phi(pts[s : s + 8192]) if values is None else values[s : s + 8192]
        v = np.abs(block @ dk.T)
        allv = np.vstack([keep_v, v])
        alli = np.vstack([keep_i, np.arange(s, s + len(v))[:, None].repeat(r, axis=1)])
        order = np.argsort(-allv, axis=0)[:refine]
        keep_v = np.take_along_axis(allv, order, axis=0)
        keep_i = np.take_along_axis(alli, order, axis=0)
    best = keep_v[0].clip(min=0.0)
    cols = np.tile(np.arange(r), refine)
    starts = pts[keep_i.ravel()]
    active = keep_v.ravel() > 0
    cols, starts = cols[active], starts[active]
    if len(cols) == 0:
        return best
    c = dk[cols]
    sign = np.sign(np.einsum("kp,kp->k", phi(starts), c))  # maximise the signed error: smooth where |e| peaks

    def fgh(x: np.ndarray):
        f, df, d2f = derivs(x, c)
        return sign * f, sign[:, None] * df, sign[:, None, None] * d2f

    _, fx = local_ascent(fgh, starts, project)
    np.maximum.at(best, cols, fx)
    return best


def tube_max(m: ExactModel, trajectory, dk: np.ndarray, shape: np.ndarray, times: int = 1001, directions: int = 128, refine: int = 16) -> np.ndarray:
    """max over t in [0, tf] and q_e in E_q of |e_m(q_r(t) + q_e)| (Eq. 10).

    E_q = {shape @ u : |u| <= 1} (an ellipsoid, `shape` (n, n)). The dense set
    holds, at every one of `times` instants, the centre, the ends of the axes,
    the pair diagonals (+-e_i +- e_j)/sqrt 2 and `directions` Halton directions on
    the sphere; local ascent then moves (t, u) jointly, with t clipped to
    [0, tf] and u to the unit ball.
    """
    dk = np.atleast_2d(dk)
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

    def derivs(x: np.ndarray, c: np.ndarray):
        # q(t, u) = q_r(t) + A u: dq/dt = qd_r, d2q/dt2 = qdd_r, dq/du = A
        qr, qdr, qddr = trajectory.sample(x[:, 0])
        e, de, d2e = _combine(evaluate_derivatives(m.decomposition.terms, qr + x[:, 1:] @ shape.T), c)
        J = np.concatenate([qdr[:, :, None], np.broadcast_to(shape, (len(x), n, n))], axis=2)  # (K, n, 1 + n)
        dx = np.einsum("ki,kia->ka", de, J)
        d2x = np.einsum("kia,kib->kab", J, np.einsum("kij,kjb->kib", d2e, J))
        d2x[:, 0, 0] += np.einsum("ki,ki->k", de, qddr)
        return e, dx, d2x

    def project(x: np.ndarray) -> np.ndarray:
        u = x[:, 1:]
        norm = np.linalg.norm(u, axis=1, keepdims=True)
        return np.hstack([np.clip(x[:, :1], 0.0, tf), np.where(norm > 1.0, u / np.where(norm > 0, norm, 1.0), u)])

    return _max_over_points(lambda x: m.phi(to_q(x)), derivs, dk, pts, project, refine)
