"""The inner products of the simplification: along a trajectory or over the workspace.

Every function the simplifier handles (the basis functions phi_l and the
coefficients alpha_m = sum_l K_ml phi_l) lies in the span of the p basis
functions, so an inner product <f, g> is fixed by the p x p Gram matrix
M = [<phi_a, phi_b>]. We keep it as an upper-triangular factor R with
M = R^T R: the columns of R are coordinates of the phi_l in an orthonormal
basis of their span, so Gram-Schmidt on the columns of R is Gram-Schmidt on the
functions themselves, with N quadrature nodes reduced to p coordinates.

- Trajectory (Eqs. 2-7): <f, g> = int_0^tf f(q_r(t)) g(q_r(t)) dt, composite
  Gauss-Legendre; R comes from a Householder QR of the weighted samples, which
  is backward stable (no Gram matrix is formed).
- Workspace (after Eq. 9): <f, g> = mean over the joint-limit box of f(q) g(q).
  Each phi is a monomial times cos/sin of an integer combination of angles,
  i.e. a sum of separable complex exponentials, so the box integral of a product
  is a sum of products of one-dimensional integrals, computed exactly (see
  `_line_integrals`). No cubature error.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .model import ExactModel
from .progress import task
from .quadrature import gauss_legendre


# Above this many basis functions the metric is kept in a form whose size does not grow
# as p^2 per step of the selection (a 7-joint arm has p = 13257): along a trajectory a
# factor with as few rows as the functions' span there needs, over the workspace the
# Gram matrix itself (the functions are independent over a box, so no factor is smaller,
# and a Cholesky factor would cost p^3 / 3 for nothing the selection needs).
LARGE = 2000
# The largest tensor of one-dimensional integrals `workspace_gram` forms (complex entries).
TENSOR = 1 << 24


@dataclass(frozen=True)
class Metric:
    """An inner product on span(phi) and the Eq. 2 weights of every coefficient.

    Exactly one of R and gram is set: R (k, p) with <phi_a, phi_b> = (R^T R)[a, b]
    (upper triangular (p, p) for p <= LARGE), or gram (p, p) = [<phi_a, phi_b>].
    """

    domain: str  # "trajectory" or "workspace"
    R: np.ndarray | None  # (k, p) factor of the Gram matrix
    omega: np.ndarray  # (r,) omega_m of Eq. 2 for every coefficient of the model
    nodes: int  # quadrature nodes used (0 for the exact workspace integrals)
    gram: np.ndarray | None = None  # (p, p), kept instead of R for large workspace bases

    def rows(self, idx) -> np.ndarray:
        """(len(idx), p) <phi_a, phi_l> for a in idx and every l."""
        idx = np.atleast_1d(idx)
        return self.gram[idx] if self.gram is not None else self.R[:, idx].T @ self.R

    def norms(self) -> np.ndarray:
        """(p,) <phi_l, phi_l>."""
        return np.diag(self.gram).copy() if self.gram is not None else np.einsum("kl,kl->l", self.R, self.R)

    def inner(self, K: np.ndarray) -> np.ndarray:
        """(r, p) <alpha_m, phi_l> for the coefficients alpha = K phi (K (r, p))."""
        return K @ self.gram if self.gram is not None else (self.R @ K.T).T @ self.R

    def fits(self, cols, K: np.ndarray, counts) -> dict[int, np.ndarray]:
        """{j: (r, j)} the least-squares coefficients of the rows of K (r, p) on the functions cols[:j],
        for each j in counts (Eq. 8's estimates), from one factorisation of the columns cols.

        The fit on the first j columns of a QR (or Cholesky) factorisation is the leading
        j x j part of the one on all of them, so every j costs two triangular solves.
        Householder QR on the factor's columns (Cholesky of the Gram block in the Gram
        form): stable where the selected functions are nearly dependent, as late in a
        selection along a trajectory, where the Gram-row recurrences are not.
        """
        cols = list(cols)
        if self.gram is not None:
            G = self.gram[np.ix_(cols, cols)]
            C = np.linalg.cholesky(G)  # G = C C^T
            rhs = self.gram[cols] @ K.T  # (len(cols), r)
            out = {}
            for j in counts:
                y = np.linalg.solve(C[:j, :j], rhs[:j])
                out[j] = np.linalg.solve(C[:j, :j].T, y).T
            return out
        Q, U = np.linalg.qr(self.R[:, cols])
        rhs = Q.T @ (self.R @ K.T)  # (len(cols), r)
        return {j: np.linalg.solve(U[:j, :j], rhs[:j]).T for j in counts}

    def fit(self, cols, k: np.ndarray) -> np.ndarray:
        """(len(cols),) least-squares coefficients, in this inner product, of k . phi on the functions cols."""
        cols = list(cols)
        if self.gram is not None:
            return np.linalg.lstsq(self.gram[np.ix_(cols, cols)], self.gram[cols] @ k, rcond=None)[0]
        return np.linalg.lstsq(self.R[:, cols], self.R @ k, rcond=None)[0]


def multipliers(m: ExactModel, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> list[list[np.ndarray]]:
    """For each coefficient, the variables U_mi that multiply it in Eq. 1, each (N,).

    d_ij (i < j) multiplies qdd_j in row i and qdd_i in row j; h_ijk (j < k) multiplies
    qd_j qd_k twice (as h_ijk and h_ikj); g_i multiplies 1.
    """
    out = []
    for kind, idx in m.indices:
        if kind == "d":
            i, j = idx
            out.append([qdd[:, j]] if i == j else [qdd[:, j], qdd[:, i]])
        elif kind == "h":
            _, j, k = idx
            u = qd[:, j] * qd[:, k]
            out.append([u] if j == k else [u, u])
        else:
            out.append([np.ones(q.shape[0])])
    return out


def trajectory_metric(m: ExactModel, trajectory, nodes: int = 4000) -> Metric:
    """<f, g> = int_0^tf f g dt along q_r(t); omega_m = sum_i int_0^tf U_mi^2 dt (Eq. 2)."""
    t, w = gauss_legendre(0.0, float(trajectory.tf), nodes)
    q, qd, qdd = trajectory.sample(t)
    F = m.phi(q) * np.sqrt(w)[:, None]
    R = np.linalg.qr(F, mode="r") if m.p <= LARGE else compressed_factor(F)
    omega = np.array([sum(float(w @ (u * u)) for u in us) for us in multipliers(m, q, qd, qdd)])
    return Metric("trajectory", R, omega, len(t))


def compressed_factor(F: np.ndarray, tol: float = 1e-12) -> np.ndarray:
    """(k, p) B = Q^T F with Q (N, k) orthonormal and |F_l - Q B_l| <= tol |F_l| for every column l.

    B^T B is then the Gram matrix F^T F to tol. Along a smooth trajectory the p
    functions span few dimensions (on the Panda's 4000 nodes, 13257 functions leave
    under 1e-10 of their energy outside about 400): a randomised range finder (a
    fixed seed, so the result is reproducible) with k doubled until every column
    meets the tolerance costs a few N p k, not the N^2 p of a QR. A column whose norm
    is below tol of the largest is held to tol of the largest.
    """
    N, p = F.shape
    rng = np.random.default_rng(0)
    size = np.linalg.norm(F, axis=0)
    floor = np.maximum(size, tol * size.max())
    k = min(64, N)
    while True:
        Q, _ = np.linalg.qr(F @ rng.standard_normal((p, k)))
        B = Q.T @ F
        if k == N or np.all(np.linalg.norm(F - Q @ B, axis=0) <= tol * floor):
            return B
        k = min(2 * k, N)


def workspace_metric(m: ExactModel) -> Metric:
    """<f, g> = mean of f g over the joint-limit box; omega over the velocity and acceleration box.

    omega_m is the mean of sum_i U_mi^2 with the velocities and accelerations
    uniform over their limits (the workspace analogue of the time integral of
    Eq. 2 divided by t_f): E[qdd_j^2] = a_j^2 / 3, E[qd_j^2 qd_k^2] = v_j^2 v_k^2 / 9
    (j != k), E[qd_j^4] = v_j^4 / 5, and 1 for g_i.
    """
    gram = workspace_gram(m)
    R, gram = (_cholesky_upper(gram), None) if m.p <= LARGE else (None, gram)
    v, a = m.robot.velocity_limits, m.robot.acceleration_limits
    omega = []
    for kind, idx in m.indices:
        if kind == "d":
            i, j = idx
            omega.append(a[j] ** 2 / 3 if i == j else (a[i] ** 2 + a[j] ** 2) / 3)
        elif kind == "h":
            _, j, k = idx
            omega.append(v[j] ** 4 / 5 if j == k else 2 * v[j] ** 2 * v[k] ** 2 / 9)
        else:
            omega.append(1.0)
    return Metric("workspace", R, np.array(omega), 0, gram)


def workspace_gram(m: ExactModel) -> np.ndarray:
    """(p, p) mean over the joint-limit box of phi_a(q) phi_b(q), exact."""
    terms = m.decomposition.terms
    lim = m.robot.position_limits
    freq = np.array([t.freq for t in terms], dtype=int)  # (p, n)
    powers = np.array([t.powers for t in terms], dtype=int)
    # phi = mono * sum_s c_s exp(i s freq.q): cos -> c = (1/2, 1/2), sin -> (-i/2, i/2) for s = (+1, -1)
    is_sin = np.array([t.trig == "sin" for t in terms])
    const = ~freq.any(axis=1)
    c = np.where(is_sin[:, None], np.array([-0.5j, 0.5j]), np.array([0.5, 0.5]))
    c[const] = [1.0, 0.0]  # a plain monomial is one exponential of frequency 0
    pmax = 2 * int(powers.max(initial=0))
    fmax = 2 * int(np.abs(freq).max(initial=0))
    table = _line_integrals(lim, pmax, fmax)  # (n, pmax+1, 2 fmax+1)
    n = freq.shape[1]
    p = len(terms)
    # Every product's mean is prod_j table[j, P_j, F_j]. Where the whole tensor of those
    # products fits, it is formed once and each pair is two look-ups; otherwise the
    # factors are gathered pair by pair, in blocks of rows (the two agree to 1e-16).
    width = 2 * fmax + 1
    sizes = [(2 * int(powers[:, j].max(initial=0)) + 1) * width for j in range(n)]
    if np.prod(sizes, dtype=float) <= TENSOR:
        full = np.ones(1, dtype=complex)
        for j in range(n):
            full = np.multiply.outer(full, table[j, : sizes[j] // width].reshape(-1)).reshape(-1)
        stride = np.array([int(np.prod(sizes[j + 1 :])) for j in range(n)], dtype=np.int64)  # C order
        code = (powers * width + freq) @ stride  # (p,) one index per term; sums of two stay in range
        minus = (powers * width - freq) @ stride
        off = int(fmax * stride.sum())
        # The mean of x^P exp(-i F x) is the conjugate of that of x^P exp(i F x), so of the four sign
        # pairs two are the conjugates of the others: with E+ = E(f_a + f_b), E- = E(f_a - f_b),
        # cos cos = Re(E+ + E-) / 2, sin sin = Re(E- - E+) / 2, sin cos = Im(E+ + E-) / 2, cos sin = Im(E+ - E-) / 2
        # (a constant is the cosine of frequency 0).
        gram = np.zeros((p, p))
        block = max(1, (1 << 22) // p)
        sb = is_sin[None, :]
        with task("workspace Gram matrix (rows)", total=p) as t:
            for a0 in range(0, p, block):
                a = slice(a0, min(p, a0 + block))
                plus = full[code[a, None] + code[None, :] + off]
                diff = full[code[a, None] + minus[None, :] + off]
                sa = is_sin[a, None]
                both_cos, both_sin = plus.real + diff.real, diff.real - plus.real
                sin_cos, cos_sin = plus.imag + diff.imag, plus.imag - diff.imag
                gram[a] = 0.5 * np.where(sa, np.where(sb, both_sin, sin_cos), np.where(sb, cos_sin, both_cos))
                t.advance(a.stop - a0)
        return _symmetrised(gram)
    gram = np.zeros((p, p))
    block = max(1, (1 << 22) // max(1, p * n))
    with task("workspace Gram matrix (rows)", total=p) as t:
        for a0 in range(0, p, block):
            a = slice(a0, min(p, a0 + block))
            P = powers[a, None, :] + powers[None, :, :]  # (rows, p, n)
            part = np.zeros((P.shape[0], p), dtype=complex)
            for sa, ca_ in ((1, 0), (-1, 1)):
                for sb, cb in ((1, 0), (-1, 1)):
                    F = sa * freq[a, None, :] + sb * freq[None, :, :]
                    prod = np.ones(F.shape[:2], dtype=complex)
                    for j in range(n):
                        prod *= table[j, P[:, :, j], F[:, :, j] + fmax]
                    part += c[a, ca_][:, None] * c[:, cb][None, :] * prod
            gram[a] = part.real
            t.advance(a.stop - a0)
    return _symmetrised(gram)


def _symmetrised(g: np.ndarray, block: int = 1024) -> np.ndarray:
    """0.5 (g + g^T), in place and block by block (no p x p temporaries for large p)."""
    p = g.shape[0]
    for a0 in range(0, p, block):
        a = slice(a0, min(p, a0 + block))
        for b0 in range(a0, p, block):
            b = slice(b0, min(p, b0 + block))
            x = 0.5 * (g[a, b] + g[b, a].T)
            g[a, b] = x
            g[b, a] = x.T
    return g


def _line_integrals(lim: np.ndarray, pmax: int, fmax: int) -> np.ndarray:
    """table[j, P, F + fmax] = mean over [lo_j, hi_j] of x^P exp(i F x).

    Gauss-Legendre with 64 nodes per unit panel of the argument F x: the integrand
    is a polynomial of degree <= pmax times an exponential whose phase changes by
    at most fmax * width, so 8 panels of 16 nodes per radian of phase are exact to
    rounding (the truncation term of a 16-node rule on a panel of phase 1/8 is
    below 1e-30).
    """
    n = lim.shape[0]
    table = np.zeros((n, pmax + 1, 2 * fmax + 1), dtype=complex)
    F = np.arange(-fmax, fmax + 1)
    for j in range(n):
        lo, hi = lim[j]
        panels = max(8, int(np.ceil(8 * max(fmax, 1) * (hi - lo))))
        x, w = gauss_legendre(lo, hi, panels * 16, per_panel=16)
        e = np.exp(1j * np.outer(x, F))
        for P in range(pmax + 1):
            table[j, P] = (w * x**P) @ e / (hi - lo)
    return table


def _cholesky_upper(gram: np.ndarray) -> np.ndarray:
    """R with R^T R = gram; the basis functions are linearly independent over a box of nonzero volume."""
    try:
        return np.linalg.cholesky(gram).T
    except np.linalg.LinAlgError:
        # rounding on a near-singular Gram matrix: the symmetric square root is as good a factor
        vals, vecs = np.linalg.eigh(gram)
        return np.linalg.qr((vecs * np.sqrt(np.clip(vals, 0, None))) @ vecs.T, mode="r")
