"""The bounds Section 3 needs from a simplified model.

- Eq. 10: the error over the set E_q of position tracking errors. Since
  alpha_m^(zeta+1)(q_r) = alpha_m(q_r) - alpha_m_(q_r), the expression of Eq. 10
  is the simplification error at q_r + q_e: Delta alpha_m = max |e_m(q_r(t) + q_e)|.
- Eqs. 41-43: E_q = {q_e : 1/2 q_e^T P_qq q_e <= V_max} from bounds on the
  initial errors and the gains.
- Eqs. 26-33: the matrices Delta D, Delta h, Delta G, Delta C (Eq. 30, with the
  joints' velocity limits as max |qd_k|) and Delta B (Eq. 32) from an assumed
  relative friction uncertainty.
- Eq. 44: the bounds over a payload set (the last link with its payload having
  `low`..`high` times its nominal mass, with its mass distribution unchanged),
  by a maximum search and by the paper's k_m factor.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .matrix_bounds import model_bounds, with_bounds
from .model import assemble
from .search import BoxMax, Maxima, TrajectoryMax, TubeMax

if TYPE_CHECKING:
    from .simplify import Simplified

__all__ = ["model_bounds"]  # Eqs. 26-33 live in matrix_bounds (simplify needs them for Eq. 9); the other bounds here


def gain_matrix(name: str, value, n: int) -> np.ndarray:
    """A gain given as a number (times I), a list (the diagonal) or rows, as (n, n); must be symmetric positive definite."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        a = a * np.eye(n)
    elif a.ndim == 1 and a.shape == (n,):
        a = np.diag(a)
    if a.shape != (n, n) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} = {value!r}: expected a number, {n} diagonal entries or {n} rows of {n}")
    if not np.allclose(a, a.T, rtol=1e-12, atol=0.0) or np.linalg.eigvalsh(0.5 * (a + a.T)).min() <= 0:
        raise ValueError(f"{name} = {value!r}: expected a symmetric positive definite matrix")
    return 0.5 * (a + a.T)


@dataclass(frozen=True)
class ErrorSet:
    """E_q = {q_e : 1/2 q_e^T P_qq q_e <= V_max} (Eq. 42); angles in rad (m for prismatic joints)."""

    V_max: float  # Eq. 41, with the adaptive laws' parameter term when they have one (Eq. 48)
    Pqq: np.ndarray  # (n, n)
    margin: float  # Eq. 43: (V_max - 1/2 qe0^T P_qq qe0) / (1/2 qe0^T P_qq qe0), should be << 1
    V_theta: float = 0.0  # the largest 1/2 theta~(0)^T P_theta theta~(0) over the payload set (0: no estimates)
    payload: tuple[float, float] | None = None  # the last-link mass scales D(q(0)) was taken over (None: nominal)

    @property
    def shape(self) -> np.ndarray:
        """(n, n) A with E_q = {A u : |u| <= 1}."""
        vals, vecs = np.linalg.eigh(self.Pqq)
        return np.sqrt(2.0 * self.V_max) * (vecs / np.sqrt(vals)) @ vecs.T

    @property
    def radius(self) -> np.ndarray:
        """(n,) the largest |q_e,i| in E_q: sqrt(2 V_max (P_qq^-1)_ii)."""
        return np.sqrt(2.0 * self.V_max * np.diag(np.linalg.inv(self.Pqq)))

    def beyond_limits(self, q_lo: np.ndarray, q_hi: np.ndarray, limits: np.ndarray) -> np.ndarray:
        """(n,) how far (rad or m, >= 0) the tube q_r(t) + E_q reaches past each joint's limits, for a
        reference within [q_lo, q_hi] (n,) and limits (n, 2): zero where it stays inside."""
        lim = np.asarray(limits, dtype=float)
        return np.maximum(0.0, np.maximum(lim[:, 0] - (np.asarray(q_lo) - self.radius), (np.asarray(q_hi) + self.radius) - lim[:, 1]))


def error_set(s_or_model, q0: np.ndarray, qe0, qde0=0.0, Pqq=4.0, Omega=1.0, payload: tuple[float, float] | None = None,
              theta_errors: np.ndarray | None = None, Ptheta=None) -> ErrorSet:
    """E_q from the initial-error bounds |q_e(0)| <= qe0, |qd_e(0)| <= qde0 and the gains (Eqs. 41-43).

    q0 (n,) the desired initial position q_r(0); qe0, qde0 a number or (n,).
    V(0) = 1/2 (s^T D(q(0)) s + q_e^T P_qq q_e) with s = qd_e + P_12 q_e and
    P_12 = P_qq^-1 Omega (Eq. 14). It is a convex quadratic in the errors for a
    fixed D, so its maximum over the box of initial errors is at a vertex; D is
    evaluated at each vertex's own position q_r(0) + q_e(0). The defaults are the
    paper's P_qq = 4I, Omega = I.

    payload (low, high): the plant's last link at any mass scale in the set; V uses the
    plant's own D, which is affine in the scale, so V(0) is largest at low or at high.
    theta_errors (2, d): an adaptive law's initial parameter error theta~(0) = theta_hat(0) -
    theta at the scales low and high, with Ptheta (d, d) its gain. The adaptive laws'
    Lyapunov function adds 1/2 theta~^T P_theta theta~ (Eq. 48), so Eq. 41's V_max must carry
    it too (Section 3.3); theta is affine in the scale (the model is linear in its
    parameters, and so is the re-estimation), so the term is convex in it and, with the
    D part, largest at one of the two ends: V_max is the larger end's sum.
    """
    m = getattr(s_or_model, "model", s_or_model)
    n = m.n
    P = gain_matrix("Pqq", Pqq, n)
    Om = gain_matrix("Omega", Omega, n)
    P12 = np.linalg.solve(P, Om)
    qe0 = np.broadcast_to(np.asarray(qe0, dtype=float), (n,))
    qde0 = np.broadcast_to(np.asarray(qde0, dtype=float), (n,))
    if np.any(qe0 < 0) or np.any(qde0 < 0):
        raise ValueError(f"error_set: initial error bounds must be >= 0, got {qe0.tolist()} and {qde0.tolist()}")
    if n > 8:
        raise ValueError(f"error_set: {n} joints: the vertex search handles at most 8")
    if payload is not None:
        _check_payload(*payload)
    scales = (1.0,) if payload is None else (float(payload[0]), float(payload[1]))
    V_theta = np.zeros(len(scales))
    if theta_errors is not None:
        if payload is None or Ptheta is None:
            raise ValueError("error_set: theta_errors needs the payload set they were taken at and Ptheta")
        te = np.asarray(theta_errors, dtype=float)
        Pt = gain_matrix("Ptheta", Ptheta, te.shape[-1]) if te.ndim == 2 else None
        if te.ndim != 2 or te.shape[0] != 2:
            raise ValueError(f"error_set: theta_errors has shape {te.shape}; expected (2, d): at the payload set's low and high ends")
        V_theta = 0.5 * np.einsum("ci,ij,cj->c", te, Pt, te)
    signs = np.array(list(itertools.product((-1.0, 1.0), repeat=n)))
    qe = signs * qe0  # (2^n, n)
    q = np.asarray(q0, dtype=float) + qe
    phi = m.phi(q)  # (2^n, p)
    sv = (signs * qde0)[None, :, :] + (qe @ P12.T)[:, None, :]  # (2^n q_e, 2^n qd_e, n)
    potential = np.einsum("ai,ij,aj->a", qe, P, qe)
    totals = []
    for c, vt in zip(scales, V_theta):
        D = m.D(q) if c == 1.0 else assemble(m, phi @ (m.K + (c - 1.0) * m.K_last).T)[0]  # (2^n, n, n)
        kinetic = np.einsum("aki,aij,akj->ak", sv, D, sv)
        totals.append(float((0.5 * (kinetic + potential[:, None])).max()) + float(vt))
    V_max = max(totals)
    base = 0.5 * float(qe0 @ P @ qe0)
    margin = (V_max - base) / base if base > 0 else float("inf")
    return ErrorSet(V_max, P, margin, float(V_theta.max()), None if payload is None else scales)


def search_over(s: Simplified, errors: ErrorSet | None):
    if errors is None:
        if s.search is not None:
            return s.search
        return BoxMax(s.model) if s.trajectory is None else TrajectoryMax(s.model, s.trajectory)
    if s.trajectory is None:
        raise ValueError("bounds: Eq. 10 needs the trajectory; a workspace simplification already bounds the whole box")
    # the trajectory lies in the tube, and its own search samples it twenty times more densely
    # than the tube's: what it finds is a floor for the tube's
    along = s.search if isinstance(s.search, TrajectoryMax) else TrajectoryMax(s.model, s.trajectory)
    return TubeMax(s.model, s.trajectory, errors.shape, along=along)


def tracking_maxima(s: Simplified, errors: ErrorSet) -> Maxima:
    """Delta alpha_max of Eq. 10 (r,): the error over [0, tf] x E_q (0 for the exact coefficients), found and proved."""
    found, bound = np.zeros(len(s.model.coefficients)), np.zeros(len(s.model.coefficients))
    rows = list(s.simplified)
    if rows:
        mx = search_over(s, errors).both((s.model.K - s.K)[rows])
        found[rows], bound[rows] = mx.found, mx.bound
    return Maxima(found, bound)


def tracking_bounds(s: Simplified, errors: ErrorSet) -> np.ndarray:
    """The proved bound of `tracking_maxima` (r,)."""
    return tracking_maxima(s, errors).bound


def attach(s: Simplified, errors: ErrorSet | None = None, payload: tuple[float, float] | None = None,
           friction_uncertainty=0.0) -> Simplified:
    """s with Section 3's bounds added, as a new Simplified (s itself is unchanged):

      "Dalpha" (r,)  Eq. 10 over the tracking-error set `errors`, if given ("Dalpha_found": the values found);
      "payload", "payload_shortcut" (r,)  Eq. 44 over the last-link mass scales payload = (low, high), by the
                     search and by the k_m factor, if given ("payload_found");
      "D", "h", "G", "C", "B"  Eqs. 26-33 from the widest of these (named by "source"), with
                     "B" = friction_uncertainty * |B| (relative, a number or (n, n)).
    All of them proved bounds; Eq. 9's "alpha" is the simplification's own (`simplify.simplify`).
    """
    b = dict(s.bounds)
    widest, source = b["alpha"], "Eq. 9"
    if errors is not None:
        mx = tracking_maxima(s, errors)
        widest = b["Dalpha"] = mx.bound
        b["Dalpha_found"] = mx.found
        source = "Eq. 10"
    if payload is not None:
        low, high = payload
        mx = payload_maxima(s, low, high, errors=errors)
        widest = b["payload"] = mx.bound
        b["payload_found"] = mx.found
        b["payload_shortcut"] = payload_shortcut(s, low, high, errors=errors)
        source = "Eq. 44"
    b.update(model_bounds(s, widest, friction_uncertainty))
    b["source"] = source
    return with_bounds(s, b)


def rho_bound(b: dict, P12: np.ndarray, velocity_limits: np.ndarray, qd_r: np.ndarray, qdd_r: np.ndarray,
              integral: float = 0.0, qe_max: np.ndarray | None = None) -> np.ndarray:
    """(n,) a constant above the braces of Eq. 34 along the motion: max over the rows of
    (dB + dC) v + dG + dD (|qdd_r| + |P12| (v + |qd_r|)), with v the velocity limits.

    The premise of Eq. 30 is |qd| <= v, and then |qd_e| <= v + |qd_r|: wherever it
    holds this is at least the state-dependent value. b holds "D", "C", "G", "B";
    qd_r, qdd_r (N, n) bounds of |qd_r| and |qdd_r|: the expression grows with both, so
    with the proved bounds on every interval of the motion (`prune.Motion.qd_hi`,
    `qdd_hi`) it is a bound over the whole motion, and with samples only at them.

    integral: k_i (1/s) of a law with integral action (`control.integral`), which evaluates the braces on the
    shifted reference: qdd_r' = qdd_r - k_i qd_e and qd_e' = qd_e + k_i q_e, so |qdd_r| grows by k_i (v + |qd_r|)
    and |qd_e| by k_i qe_max, qe_max (n,) a bound of |q_e| (the radius of the law's E_q, the shift's box in it).
    """
    v = np.asarray(velocity_limits, dtype=float)
    P12 = np.abs(np.asarray(P12, dtype=float))  # |P12 x| <= |P12| |x| for any sign of the entries
    qde = v[None, :] + np.abs(qd_r)
    qdd = np.abs(qdd_r)
    if integral > 0:
        if qe_max is None:
            raise ValueError("rho_bound: integral action needs a bound of |q_e| (qe_max)")
        qdd = qdd + integral * qde
        qde = qde + integral * np.asarray(qe_max, dtype=float)[None, :]
    a = qdd + qde @ P12.T
    rho = (b["B"] + b["C"]) @ v + b["G"] + a @ np.asarray(b["D"]).T
    return rho.max(axis=0)


def payload_scaled_K(s: Simplified, scale: float) -> np.ndarray:
    """(r, p) exact coefficients with the last link (and payload) scaled by `scale`."""
    return s.model.K + (scale - 1.0) * s.model.K_last


def refitted(s: Simplified, K: np.ndarray) -> np.ndarray:
    """The simplified model's estimates redone for exact coefficients K (r, p): each row fitted on its own functions."""
    out = K.copy()
    for row, fns in zip(s.simplified, s.fits):
        out[row] = 0.0
        if fns:
            out[row, list(fns)] = s.metric.fit(fns, K[row])
    return out


def _check_payload(low: float, high: float) -> None:
    if not 0 < low <= 1 <= high:
        raise ValueError(f"payload set [{low}, {high}]: expected 0 < low <= 1 <= high")


def payload_search(s: Simplified, low: float = 0.8, high: float = 1.2, refit: bool = False, errors: ErrorSet | None = None) -> np.ndarray:
    """The proved bound of `payload_maxima` (r,)."""
    return payload_maxima(s, low, high, refit, errors).bound


def payload_maxima(s: Simplified, low: float = 0.8, high: float = 1.2, refit: bool = False, errors: ErrorSet | None = None) -> Maxima:
    """Eq. 44 by the maximum search (r,): max over the motion and the mass scales in [low, high].

    refit=False: the simplified model keeps its nominal estimates (the robust law);
    every coefficient then has an error, the exact ones too. refit=True: the
    estimates are redone for each payload on the same functions (the bounds the
    adaptive law needs). At every point of the motion the error is affine in the
    scale (alpha is linear in theta, and so is the refit), so its largest
    magnitude over [low, high] is at low or at high: the search over the payload
    set is exactly the search over the motion at the two ends.
    """
    _check_payload(low, high)
    r = len(s.model.coefficients)
    dks = []
    for c in (low, high):
        K = payload_scaled_K(s, float(c))
        dks.append(K - (refitted(s, K) if refit else s.K))
    mx = search_over(s, errors).both(np.vstack(dks))
    return Maxima(mx.found.reshape(2, r).max(axis=0), mx.bound.reshape(2, r).max(axis=0))


def payload_shortcut(s: Simplified, low: float = 0.8, high: float = 1.2, refit: bool = False, errors: ErrorSet | None = None) -> np.ndarray:
    """Eq. 44 by the paper's k_m factor (r,), without a search over the payload set.

    k_m = 1 + max_i |1 - k_i| over the parameters i whose factor k_i multiplies a
    function that alpha_m contains and the simplified model omits (here the last
    link's ten inertial parameters vary by k_i in [low, high]; where none of
    them does, e_varied below is zero and k_m = 1 changes nothing). The paper
    multiplies the nominal bound by k_m; that is only a bound when the whole
    error comes from the varied parameters (an error made of a fixed part and a
    varied part that partly cancel can grow by more than k_m). So the factor is
    applied to the varied part, and the parts are added (triangle inequality):

      refit=True:  max|e_fixed| + k_m max|e_varied|    (e = e_fixed + k e_varied, re-estimated)
      refit=False: delta alpha_m + (k_m - 1) max|alpha_m,varied|   (nominal estimates)

    Both reduce to the paper's k_m * delta alpha_m when the error is all varied,
    and to delta alpha_m when alpha_m does not depend on the varied parameters.
    """
    _check_payload(low, high)
    m = s.model
    kappa = max(abs(1 - low), abs(high - 1))
    varied = payload_scaled_K(s, 2.0) - m.K  # the last link's part of every coefficient (linear in theta)
    search = search_over(s, errors)
    if refit:
        e_var = varied - refitted(s, varied)
        e_fix = (m.K - varied) - refitted(s, m.K - varied)
        both = search(np.vstack([e_fix, e_var])).reshape(2, -1)
        return both[0] + (1 + kappa) * both[1]  # k_m = 1 + kappa >= every scale in the set
    nominal = search(m.K - s.K)
    return nominal + kappa * search(varied)
