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
from .quadrature import gauss_legendre


@dataclass(frozen=True)
class Metric:
    """An inner product on span(phi) and the Eq. 2 weights of every coefficient."""

    domain: str  # "trajectory" or "workspace"
    R: np.ndarray  # (p, p) upper triangular, <phi_a, phi_b> = (R^T R)[a, b]
    omega: np.ndarray  # (r,) omega_m of Eq. 2 for every coefficient of the model
    nodes: int  # quadrature nodes used (0 for the exact workspace integrals)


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
    R = np.linalg.qr(m.phi(q) * np.sqrt(w)[:, None], mode="r")
    omega = np.array([sum(float(w @ (u * u)) for u in us) for us in multipliers(m, q, qd, qdd)])
    return Metric("trajectory", R, omega, len(t))


def workspace_metric(m: ExactModel) -> Metric:
    """<f, g> = mean of f g over the joint-limit box; omega over the velocity and acceleration box.

    omega_m is the mean of sum_i U_mi^2 with the velocities and accelerations
    uniform over their limits (the workspace analogue of the time integral of
    Eq. 2 divided by t_f): E[qdd_j^2] = a_j^2 / 3, E[qd_j^2 qd_k^2] = v_j^2 v_k^2 / 9
    (j != k), E[qd_j^4] = v_j^4 / 5, and 1 for g_i.
    """
    gram = workspace_gram(m)
    R = _cholesky_upper(gram)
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
    return Metric("workspace", R, np.array(omega), 0)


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
    P = powers[:, None, :] + powers[None, :, :]  # (p, p, n)
    gram = np.zeros((len(terms), len(terms)), dtype=complex)
    for sa, ca_ in ((1, 0), (-1, 1)):
        for sb, cb in ((1, 0), (-1, 1)):
            F = sa * freq[:, None, :] + sb * freq[None, :, :]
            prod = np.ones(F.shape[:2], dtype=complex)
            for j in range(n):
                prod *= table[j, P[:, :, j], F[:, :, j] + fmax]
            gram += c[:, ca_][:, None] * c[:, cb][None, :] * prod
    gram = gram.real
    return 0.5 * (gram + gram.T)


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
