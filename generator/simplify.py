"""Trajectory-specific simplification: the paper's Gram-Schmidt selection of zeta functions (Eqs. 2-9).

The inner product is <f, g> = int_0^tf f(q_r(t)) g(q_r(t)) dt, computed with a
composite Gauss-Legendre rule (see `quadrature`). The orthogonalisation is the
modified Gram-Schmidt form of Eqs. 6-7 (each remaining function is made
orthogonal to the newly selected one as soon as it is chosen), done twice per
step ("twice is enough") so that rounding does not build up over p steps.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .model import ExactModel
from .quadrature import gauss_legendre

# A function whose remaining part has a squared norm below this fraction of its
# original one is (numerically) a combination of those already selected.
DEPENDENT = 1e-20
# R_l values within this relative distance of the maximum are a tie; the tie goes
# to the function that comes first in m.basis (the lowest index).
TIE = 1e-12


def multipliers(m: ExactModel, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> list[np.ndarray]:
    """For each coefficient of a, the variables U_mi that multiply it in Eq. 1, each (N,).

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


@dataclass(frozen=True)
class Simplified:
    """A simplified model: the exact model's coefficients with those of a replaced (Eq. 8)."""

    model: ExactModel
    zeta: int
    selected: tuple[int, ...]  # indices into model.basis, in selection order
    simplified: tuple[int, ...]  # indices into model.coefficients of the set a (more than zeta terms)
    K: np.ndarray  # (r, p): alpha_simplified(q) = K @ phi(q)
    weights: np.ndarray  # (len(simplified),) omega_m of Eq. 2
    bounds: dict = field(default_factory=dict)

    def alpha(self, q: np.ndarray) -> np.ndarray:
        """Simplified coefficients, (r,) or (N, r)."""
        return self.model.phi(q) @ self.K.T

    def used_functions(self) -> list[int]:
        """Indices of the basis functions the simplified model evaluates."""
        return [int(l) for l in np.flatnonzero(np.any(self.K != 0, axis=0))]

    def D(self, q: np.ndarray) -> np.ndarray:
        return assemble(self.model, self.alpha(q))[0]

    def h(self, q: np.ndarray) -> np.ndarray:
        return assemble(self.model, self.alpha(q))[1]

    def G(self, q: np.ndarray) -> np.ndarray:
        return assemble(self.model, self.alpha(q))[2]

    def C(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        return np.einsum("...ijk,...k->...ij", self.h(q), np.asarray(qd, dtype=float))


def assemble(m: ExactModel, alpha: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """D (.., n, n), h (.., n, n, n), G (.., n) from coefficient values alpha (.., r)."""
    n = m.n
    lead = alpha.shape[:-1]
    D = np.zeros(lead + (n, n))
    h = np.zeros(lead + (n, n, n))
    G = np.zeros(lead + (n,))
    for col, (kind, idx) in enumerate(m.indices):
        v = alpha[..., col]
        if kind == "d":
            i, j = idx
            D[..., i, j] = D[..., j, i] = v
        elif kind == "h":
            i, j, k = idx
            h[..., i, j, k] = h[..., i, k, j] = v
        else:
            G[..., idx[0]] = v
    return D, h, G


def gram_schmidt(phi: np.ndarray, alpha: np.ndarray, omega: np.ndarray, w: np.ndarray, zeta: int) -> tuple[list[int], np.ndarray]:
    """Steps 1-4 of the paper's algorithm.

    phi (N, p) basis values and alpha (N, r) coefficient values at quadrature nodes
    with weights w (N,); omega (r,) the Eq. 2 weights. Returns the selected indices
    and S (r, p): each simplified coefficient in the original basis (Eq. 8).
    """
    sw = np.sqrt(w)[:, None]
    f = phi * sw  # phi_l^(j), weighted so that <f, g> = f . g
    a = alpha * sw  # alpha_m^(j)
    p = phi.shape[1]
    T = np.eye(p)  # phi_l^(j) = sum_i T[l, i] phi_i
    S = np.zeros((alpha.shape[1], p))
    norm0 = np.einsum("nl,nl->l", f, f)
    free = np.ones(p, dtype=bool)
    selected: list[int] = []
    for _ in range(zeta):
        norms = np.einsum("nl,nl->l", f, f)
        free &= norms > DEPENDENT * np.maximum(norm0, 1e-300)
        if not free.any():
            break
        proj = a.T @ f  # (r, p): int alpha_m^(j) phi_l^(j) dt
        with np.errstate(divide="ignore", invalid="ignore"):
            R = omega @ np.where(free, proj**2 / norms, 0.0)  # Eqs. 3, 5
        R[~free] = -np.inf
        best = R.max()
        u = int(np.flatnonzero(R >= best - TIE * abs(best))[0])
        selected.append(u)
        free[u] = False
        fu, nu = f[:, u].copy(), norms[u]
        k = proj[:, u] / nu  # Eq. 4
        a -= fu[:, None] * k[None, :]  # Eq. 7
        k2 = (fu @ a) / nu  # what rounding left of the projection
        a -= fu[:, None] * k2[None, :]
        S += (k + k2)[:, None] * T[u][None, :]  # Eq. 8, in the original basis
        for _ in range(2):  # Eq. 6, and once more to remove what rounding left
            c = np.where(free, (fu @ f) / nu, 0.0)
            f -= fu[:, None] * c[None, :]
            T -= c[:, None] * T[u][None, :]
    return selected, S


def certified_max(f, t0: float, t1: float, samples: int = 20001, refine: int = 8) -> np.ndarray:
    """max over [t0, t1] of |f(t)| per column, f vectorised: (N,) -> (N, r).

    Dense sampling, then golden-section refinement around the `refine` largest
    local maxima of each column; the result is the larger of the sampled and the
    refined values, so it never falls below what the dense sampling saw.
    """
    t = np.linspace(t0, t1, samples)
    v = np.abs(f(t))
    best = v.max(axis=0)
    dt = t[1] - t[0]
    cols, centres = [], []
    for col in range(v.shape[1]):
        c = v[:, col]
        peaks = np.flatnonzero((c >= np.roll(c, 1)) & (c >= np.roll(c, -1)))
        for k in peaks[np.argsort(c[peaks])[::-1][:refine]]:
            cols.append(col)
            centres.append(t[k])
    if not cols:
        return best
    cols = np.array(cols)
    lo = np.maximum(t0, np.array(centres) - dt)
    hi = np.minimum(t1, np.array(centres) + dt)
    golden = (np.sqrt(5.0) - 1.0) / 2.0
    pick = np.arange(len(cols))

    def g(x):
        return np.abs(f(x))[pick, cols]

    # all intervals at once: golden-section search for the local maximum
    x1, x2 = hi - golden * (hi - lo), lo + golden * (hi - lo)
    f1, f2 = g(x1), g(x2)
    for _ in range(40):
        left = f1 >= f2
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        x1n = np.where(left, hi - golden * (hi - lo), x2)
        x2n = np.where(left, x1, lo + golden * (hi - lo))
        fx = g(np.where(left, x1n, x2n))
        f1, f2 = np.where(left, fx, f2), np.where(left, f1, fx)
        x1, x2 = x1n, x2n
    refined = np.maximum(np.maximum(f1, f2), g(0.5 * (lo + hi)))
    np.maximum.at(best, cols, refined)
    return best


def simplify(m: ExactModel, zeta: int, trajectory, nodes: int = 4000) -> Simplified:
    """The paper's trajectory-specific simplification with zeta functions.

    bounds: "alpha" (r,) delta alpha_max of Eq. 9 for every coefficient (0 for the
    exact ones); "D" (n, n), "h" (n, n, n), "G" (n,) the same arranged as the model;
    "C" (n, n) = sum_k Dh_ijk max|qd_k| with the joints' velocity limits (Eq. 30).
    """
    if not isinstance(zeta, (int, np.integer)) or not 1 <= zeta <= m.p:
        raise ValueError(f"simplify: zeta = {zeta!r}: expected an integer in 1..{m.p} (p for {m.robot.name})")
    t, w = gauss_legendre(0.0, float(trajectory.tf), nodes)
    q, qd, qdd = trajectory.sample(t)
    phi = m.phi(q)
    counts = np.count_nonzero(m.K, axis=1)
    a_rows = np.flatnonzero(counts > zeta)
    alpha = phi @ m.K[a_rows].T
    omega = np.array([sum(float(w @ (u * u)) for u in us) for us in (multipliers(m, q, qd, qdd)[r] for r in a_rows)])  # Eq. 2
    K = m.K.copy()
    selected: list[int] = []
    if len(a_rows):
        selected, S = gram_schmidt(phi, alpha, omega, w, zeta)
        K[a_rows] = S
    err = np.zeros(len(m.coefficients))
    if len(a_rows):
        dk = (m.K - K)[a_rows]
        err[a_rows] = certified_max(lambda tt: m.phi(trajectory.sample(tt)[0]) @ dk.T, 0.0, float(trajectory.tf))
    bD, bh, bG = assemble(m, err)
    bounds = {"alpha": err, "D": bD, "h": bh, "G": bG, "C": bh @ m.robot.velocity_limits}
    return Simplified(m, int(zeta), tuple(selected), tuple(int(r) for r in a_rows), K, omega, bounds)
