"""Gains designed for a sample period and a settling time, instead of the paper's printed ones.

The closed loop of the exact law (Eq. 16), linearised at zero error, is

    q_e' = -P_12 q_e + s,      D(q) s' = -(C + K) s + P_qq q_e,      K = W + P_qq Omega^-1 P_qq,

with s = qd_e + P_12 q_e. For K = omega D (the design below, up to D's variation along
the motion) and P_qq = beta K, each joint's characteristic polynomial is
x^2 + (omega + P_12) x + omega (P_12 - beta): for omega >> P_12 a fast mode near
-omega and a slow one near -(P_12 - beta). The paper's W = 40I, P_qq = 4I, Omega = I
(K = 56I, P_12 = 0.25I) give a slow mode of -(0.25 - 4/56) = -0.18 1/s: tens of seconds
to converge. The design places the modes instead:

- the slow modes at -lambda, lambda = 4 / settle (2 % settling time), with
  P_12 = 2 lambda I and P_qq = lambda K (beta = lambda). Of all (P_12, beta) with
  P_12 - beta = lambda this keeps the error set of Eq. 41 smallest: V(0) =
  1/2 s^T D s + 1/2 q_e^T P_qq q_e with s = P_12 q_e has the ratio P_12^2 / (beta omega)
  of its kinetic to its potential term, least at beta = lambda (4 lambda / omega, about
  0.24 at T_s = 2 ms and settle = 1 s), so the tube of Eq. 10, and the robust law's
  bounds with it, stay near the initial errors;
- K = omega_s Dbar, Dbar the mean of D(q_r(t)) over the motion (armature included;
  the full matrix, since the coupling of the links makes a diagonal K far from D in
  some directions): the fast modes are then omega_s times the eigenvalues of
  D(q_r(t))^-1 Dbar, which lie in [mu_lo, mu_hi] over the motion. omega_s is set so that
  the fastest, omega_s mu_hi, times T_s is `reach` (default 0.2): a sampled
  first-order loop s_k+1 = (1 - T_s omega) s_k is stable for T_s omega < 2, and with
  a one-sample delay for T_s omega < 1, so 0.2 leaves a factor 5 of margin;
- W = K - P_qq Omega^-1 P_qq = K / 2, Omega = P_qq P_12 = 2 lambda^2 K.

Where D is lighter than Dbar the fast mode omega_e = omega_s mu is slower, and the
slow root of x^2 + (2 lambda + omega_e) x + lambda omega_e moves from near -lambda towards
-lambda / (1 + 2 lambda / omega_e). So lambda is placed at the lambda' for which -lambda is
a root of x^2 + (2 lambda' + omega_lo) x + lambda' omega_lo, omega_lo = omega_s mu_lo the
slowest fast mode: lambda' = lambda (omega_lo - lambda) / (omega_lo - 2 lambda). The slowest
configuration's slow mode is then -lambda, the others' faster. If omega_lo < 3 lambda the
sample period cannot carry the settling time asked for: lambda' stops at 2 lambda, and
`Design.limited` says so.

`design` computes this from the model alone; whether the sampled loop is stable
with a margin is decided by the sampled-data check (`firmware_sim.tuning`, which
lowers omega_s until the spectral radius meets its target).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model import ExactModel
from .gains import Gains, make_gains

REACH = 0.2  # omega_s T_s of the heaviest configuration (see the module docstring)


@dataclass(frozen=True)
class Design:
    """A gain design: the gains and the numbers they were placed from."""

    gains: Gains
    settle: float  # s, the slow modes' 2 % settling time asked for
    slow: float  # 1/s, lambda = 4 / settle, the slow modes asked for
    placed: float  # 1/s, lambda': P_12 = 2 lambda' I, P_qq = lambda' K
    fast: float  # 1/s, omega_s: K = omega_s Dbar
    inertia: np.ndarray  # (n, n) Dbar: the mean of D along the motion (kg m^2, kg for prismatic joints)
    spread: tuple[float, float]  # mu_lo, mu_hi: the range of the eigenvalues of D(q_r(t))^-1 Dbar over the motion

    @property
    def limited(self) -> bool:
        """True when the slowest fast mode is below 3 lambda: the settling time asked for is out of reach at T_s."""
        return self.fast * self.spread[0] < 3.0 * self.slow

    @property
    def fast_modes(self) -> tuple[float, float]:
        """(1/s) the slowest and the fastest rate of s = qd_e + P_12 q_e over the motion (the exact law's)."""
        return self.fast * self.spread[0], self.fast * self.spread[1]

    def summary(self) -> str:
        lo, hi = self.fast_modes
        reach = (f"slow modes -{self.slow:.4g} 1/s or faster, 2 % settling {self.settle:g} s" if not self.limited else
                 f"slow modes only about -{_slow_root(self.placed, self.fast * self.spread[0]):.4g} 1/s: "
                 f"the {self.settle:g} s settling time asked for needs a shorter sample period")
        return (f"designed gains: P_12 = {2 * self.placed:.4g} I, P_qq = {self.placed:.4g} K ({reach}); "
                f"K = {self.fast:.4g} 1/s x the mean inertia along the motion (fast modes -{lo:.4g} to -{hi:.4g} 1/s, "
                f"the fastest x T_s = {hi * self.gains.dt:.3g})")


def _slow_root(lam: float, omega: float) -> float:
    """The slow rate (1/s) of x^2 + (2 lam + omega) x + lam omega: the cascade's, per joint."""
    b, c = 2.0 * lam + omega, lam * omega
    return 2.0 * c / (b + np.sqrt(b * b - 4.0 * c))


def inertia_spread(m: ExactModel, trajectory, samples: int = 201) -> tuple[np.ndarray, float, float]:
    """Dbar (n, n), the mean of D(q_r(t)) over `samples` instants, and the range [mu_lo, mu_hi] of the
    eigenvalues of D(q_r(t))^-1 Dbar there (the generalized eigenvalues of the pair (Dbar, D))."""
    q = trajectory.sample(np.linspace(0.0, float(trajectory.tf), samples))[0]
    D = m.D(q)  # (N, n, n)
    Dbar = D.mean(axis=0)
    Dbar = 0.5 * (Dbar + Dbar.T)
    # D^-1 Dbar has the eigenvalues of L^-1 Dbar L^-T with D = L L^T: symmetric, so real and positive
    L = np.linalg.cholesky(D)
    X = np.linalg.solve(L, np.broadcast_to(Dbar, D.shape))
    mu = np.linalg.eigvalsh(np.linalg.solve(L, np.swapaxes(X, 1, 2)))
    return Dbar, float(mu.min()), float(mu.max())


def design(m: ExactModel, trajectory, dt: float, settle: float = 1.0, reach: float = REACH,
           boundary_layer: float | None = None, payload_range=(0.8, 1.2), Ptheta=1.0) -> Design:
    """Gains for T_s = dt (s) whose slow modes settle in `settle` (s): see the module docstring.

    omega_s = reach / (dt mu_hi). A settling time too short for the sample period (the slowest
    fast mode omega_s mu_lo not well above 2 lambda) is not refused here: `Design.fast_modes` shows it,
    and the sampled-data check decides.
    """
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"design: dt = {dt!r}: expected a sampling period > 0 in s")
    if not (np.isfinite(settle) and settle > 0):
        raise ValueError(f"design: settle = {settle!r}: expected a settling time > 0 in s")
    if not (np.isfinite(reach) and reach > 0):
        raise ValueError(f"design: reach = {reach!r}: expected omega_s T_s > 0")
    lam = 4.0 / float(settle)
    Dbar, lo, hi = inertia_spread(m, trajectory)
    omega = float(reach) / (float(dt) * hi)
    K = omega * Dbar
    slowest = omega * lo
    placed = lam * (slowest - lam) / (slowest - 2.0 * lam) if slowest > 3.0 * lam else 2.0 * lam
    W, Pqq = 0.5 * K, placed * K
    g = make_gains(m.n, W, Pqq, 2.0 * placed * Pqq, Ptheta, float(dt), boundary_layer, payload_range, source="designed")
    return Design(g, float(settle), lam, placed, omega, Dbar, (lo, hi))
