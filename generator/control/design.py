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

The robust and adaptive laws (Eqs. 34, 46) add to the linear loop, and
`design(..., law="robust")` (or "adaptive") chooses these too:

- Delta C_1. The paper's k I (k > sum_ij Delta C_ij, after Eq. 39) is a linear gain set by the
  bounds, not by the design: on arms of light links it alone puts a mode far beyond 1/T_s
  (the SO-101 imported from example-robot-data, on the exact law's design: k = 9.8 N m s
  against D_66 = 1.6e-5 kg m^2, a mode near -7e5 1/s, spectral radius 1494 at 2 ms). The design
  takes the form below Eq. 40 instead, -SG(s) Delta C |s|, which the same proof covers and
  which has no linear part (`Gains.dc1 = "alternative"`, carried by the gains).
- K's share. reach is ROBUST_REACH = 0.4 here, half of TOTAL_REACH = 0.8 (a fifth below the
  2 T_s margin's 1): the layer (next) is sized for the motion's largest rho, so at rest, where
  rho is only the gravity bound, it adds little, and the payload's gravity error is held by
  K P_12 alone.
- The boundary layer. Inside it the robust term -rho sat(s / eps) is the linear gain
  diag(rho) / eps on s, rho(t) the braces of Eq. 34 on the reference. The sampled loop stays
  stable at 2 T_s when every mode of s times T_s is below 1 (a sampled first-order loop is
  stable for T_s omega < 2). lambda_max(A + B, D) <= lambda_max(A, D) + lambda_max(B, D) for
  A, B >= 0, and the cascade's fast root (of x^2 + (2 lambda' + omega) x + lambda' omega) is
  below omega + 2 lambda', so that holds with eps = T_s max_t lambda_max(diag(rho(t)), D(q_r(t)))
  / (TOTAL_REACH - reach - 2 lambda' T_s). Part of the layer's gain is not divided by eps:
  inside it |qd_e| <~ eps, and the braces grow by (dB + dC + dD P_12)|qd_e|, the alternative
  term by dC |s|, so the row sums of dB + 2 dC + 2 lambda' dD are a floor gain no width removes.
  Linearised at zero error, the sampled-data check does not see it (without it planar2 passed
  that check and chattered at 6e6 N m/s). Being a worst case (|qd_e| up to eps), the floor is
  held to NONLINEAR_REACH = 1.6, 0.8 of the stability limit 2, with K, the cascade and the
  layer on top; eps is the wider of the two widths. Where the dC part of the floor alone takes
  half of what K leaves of 1.6 (the SO-101: its Eq. 44 dC, over an E_q as wide as its joint
  ranges, against links of 1.6e-5 kg m^2) no width meets it; the layer is then sized for the
  linear loop alone and `Design.floor` is False (covering it anyway left the SO-101's slow mode
  at -0.4 1/s: the simplified model's gravity-error gradient against its light joints' P_qq). The layer's own bound, |s| <= eps hence
  |q_e| <= eps / P_12 in the quasi-static limit, is reported (`Design.layer_bound`), not relied
  on: a layer narrow enough for it to give 1e-3 rad (eps = 1e-3 P_12 / 2 = 4.4e-3 rad/s on
  bartoszewicz3 with the exact law's design) makes the sampled loop inside it unstable
  (spectral radius 62), and it chatters at 230x the exact law's torque variation.
- The slow modes, for tracking. What the law's model misses (the payload, and the
  simplification) is a torque d(t) along the motion; in the quasi-static limit the loop answers
  it with q_e = (K P_12 - P_qq + 2 diag(rho) / eps)^-1 d = (lambda' (K + 2 diag(rho) / eps))^-1 d
  (alternative form, rho on the reference). The design computes d(t) from the model, tau of
  the plant with the last link at each end of the payload range minus the law's model torque,
  both on the reference, and raises lambda' to TRACK_MARGIN max_t |q_e(t)|_inf / TRACK_TARGET
  for lambda' = 1 (target 1e-3 rad; the margin 2 covers the dynamic response). lambda' is
  capped at omega_lo / 3, where the cascade gives out, and where the cascade and the floor
  would leave the layer less than half of what K and the dC part leave of NONLINEAR_REACH.
- P_theta (adaptive law): Eq. 49's torque Psi P_theta^-1 Psi^T int s acts on the error as P_qq
  does; P_theta = p I with p = max lambda_max(Psi Psi^T, P_qq), Psi on the reference and on
  the slow line back from 0.2 rad errors (where a = qdd_r - P_12 qd_e grows by P_12^2 q_e),
  keeps it within P_qq (the paper's P_theta = I diverged within 8 ms on bartoszewicz3's design).

Not solved: the Panda (shipped, no armature) on its default motion. D(q_r(t)) varies so much
against any constant matrix (the eigenvalues of D^-1 Dbar span 0.23 to 8.2; the mean of D^-1 or
a log-Euclidean mean do worse) that at 2 ms the slowest fast mode is -5.7 1/s: the exact law's
slow mode reaches only -0.74 1/s, and the robust law's continuous loop is unstable (slow mode
+4.7 1/s, also with settle = 3 s), its simplified model's error outweighing P_qq in the light
directions. A constant K cannot match such a D; that needs a configuration-dependent gain.

`design` computes this from the model alone; whether the sampled loop is stable with a
margin and tracks is decided by the sampled-data check and a simulation
(`firmware_sim.tuning.assess`).

The margin. Issue 20 asks for "spectral radius <= 0.98 along the trajectory at T_s". The
sampled loop's radius is at least exp(-lambda T_s) for its slowest mode, so 0.98 at 2 ms
needs a slow mode faster than ln(1/0.98) / T_s = 10.1 1/s, a 2 % settling time under 0.39 s.
That is a statement about the settling time asked for, not a margin against instability:
a loop with radius 0.99 at T_s = 2 ms and settle = 1 s is as far from instability as one with
0.97. The margin here is the sample period's instead: the loop must stay stable at 2 T_s,
every fast mode's omega T_s doubled (`tuning.assess`). The radius at T_s is reported, and
meets 0.98 literally when the slow modes are faster than 10.1 1/s (at 2 ms: settle <= 0.39 s,
or the robust law's tracking raising them, as on bartoszewicz3).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model import ExactModel
from .gains import Gains, make_gains
from .sensing import Sensing, share

REACH = 0.2  # omega_s T_s of the heaviest configuration (see the module docstring)
TOTAL_REACH = 0.8  # the robust laws: (K + the boundary layer's gain) T_s, the fastest mode, at most this
NONLINEAR_REACH = 1.6  # inside the layer, with the floor gain: 0.8 of the sampled loop's limit omega T_s < 2 (the floor is
# a worst case, |qd_e| up to eps, so it gets the stability limit's share rather than the 2 T_s margin's)
MIN_BUDGET = 0.02  # the layer's least share of TOTAL_REACH (below it the width is wide: the settle asked for is too fast)
ROBUST_REACH = 0.4  # the robust laws: K's share of TOTAL_REACH (half; the layer gets the other)
TRACK_TARGET = 1e-3  # rad: max |q_e| the robust laws' slow modes are placed for (issue 20's figure)
TRACK_MARGIN = 2.0  # the quasi-static estimate of q_e times this must meet TRACK_TARGET
# The integral action (`control.integral`): k_i = INTEGRAL_RATIO lambda', the shift following the law's own error e~ at
# the rate e~ settles at. Measured on bartoszewicz3's robust design at 2 ms through the drive's chain, from 0.2 rad
# with a 1.2x last link (benchmarks/realistic_loop.py's loop): max |q_e| over the realistic loop's last second
# 0.040 rad without, 0.0036 rad at k_i = lambda' (spectral radius at 2 T_s 0.9925), 0.0028 rad at 2 lambda'. At
# 2 lambda' the windup from the 0.2 rad initial error (the shift runs to its clamp and back) made the ideal loop's
# torque variation 1.85x the exact law's on the same gains, against 1.19x at lambda', and issue 20 holds it to 1.5x.
# MAX_INTEGRAL_STEP caps k_i T_s, well inside the update's stability limit 1.
INTEGRAL_RATIO = 1.0
MAX_INTEGRAL_STEP = 0.1
ROBUST = ("robust", "adaptive")
INITIAL_ERROR = 0.2  # rad, the demo's and assess's initial error on every joint: the adaptive law's P_theta covers it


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
    law: str = "exact"  # the law designed for: exact (also exact-adaptive, simplified) or robust / adaptive
    tracking_placed: float = 0.0  # 1/s, the lambda' the tracking target asks for (robust laws; 0: none asked)
    layer_bound: float | None = None  # rad, eps / P_12: the boundary layer's quasi-static bound on |q_e|
    floor: bool = True  # the layer's width covers the floor gain (False: its dC part alone is out of reach at T_s)
    sensing: Sensing = Sensing(0.0, "exact")  # the measurement chain designed for (resolved at T_s)
    scale: float = 1.0  # `sensing.share`: the reach constants' factor for that chain
    integral: float = 0.0  # 1/s, the gains' k_i (0: designed without integral action)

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
        slowest = _slow_root(self.placed, self.fast * self.spread[0])
        if self.limited:
            reach = (f"slow modes only about -{slowest:.4g} 1/s: the {self.settle:g} s settling time asked for needs a "
                     f"shorter sample period")
        else:
            reach = f"slow modes -{slowest:.4g} 1/s or faster, for the {self.settle:g} s settling time asked for"
            if self.tracking_placed > self.placed * (1 + 1e-12):
                reach += (" and the tracking, capped (at omega_lo / 3, where the cascade gives out, or where the "
                          "layer's floor gain would leave it less than half its budget)")
        text = (f"designed gains ({self.law} law): P_12 = {2 * self.placed:.4g} I, P_qq = {self.placed:.4g} K ({reach}); "
                f"K = {self.fast:.4g} 1/s x the mean inertia along the motion (fast modes -{lo:.4g} to -{hi:.4g} 1/s, "
                f"the fastest x T_s = {hi * self.gains.dt:.3g})")
        if self.law in ROBUST:
            text += (f"; tracking {TRACK_TARGET:g} rad with margin {TRACK_MARGIN:g} asks for lambda' = "
                     f"{self.tracking_placed:.4g} 1/s; dC1 {self.gains.dc1} (below Eq. 40); boundary layer eps = "
                     f"{self.gains.boundary_layer:.4g} rad/s (K and the layer's gain within {self.scale * TOTAL_REACH:.3g} / T_s"
                     + ("" if self.floor else "; its floor gain, the dC bound against the light links' inertia, is out of "
                        "reach at T_s and not covered") + f"; its quasi-static bound eps / P_12 = {self.layer_bound:.3g} rad)")
        if self.integral > 0:
            text += (f"; integral action k_i = {self.integral:.4g} 1/s ({INTEGRAL_RATIO:g} lambda'), the reference shift "
                     f"clamped at {self.gains.integral_limit:g} rad")
        return text + (f"; for the measurement chain {self.sensing.describe(self.gains.dt)}: the reach constants x "
                       f"{self.scale:.3g}, that chain's share of the ideal loop's stability limit")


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


def _gmax(A: np.ndarray, D: np.ndarray) -> np.ndarray:
    """(N,) the largest generalized eigenvalue of each pair (A_k, D_k), D_k positive definite: lambda_max(D^-1 A)."""
    L = np.linalg.cholesky(D)
    X = np.linalg.solve(L, A)
    return np.linalg.eigvalsh(np.linalg.solve(L, np.swapaxes(X, 1, 2))).max(axis=1)


def _gains(m: ExactModel, K: np.ndarray, placed: float, dt: float, boundary_layer, payload_range, Ptheta, dc1: str,
           integral: float = 0.0) -> Gains:
    return make_gains(m.n, 0.5 * K, placed * K, 2.0 * placed * placed * K, Ptheta, dt, boundary_layer, payload_range,
                      source="designed", dc1=dc1, integral=integral)


def integral_rate(placed: float, dt: float) -> float:
    """k_i (1/s) for the slow rate lambda' (1/s) at T_s = dt: INTEGRAL_RATIO lambda', at most MAX_INTEGRAL_STEP / dt."""
    return min(INTEGRAL_RATIO * placed, MAX_INTEGRAL_STEP / float(dt))


def design(m: ExactModel, trajectory, dt: float, settle: float = 1.0, reach: float | None = None, law: str = "exact",
           zeta: int | None = None, payload_range=(0.8, 1.2), Ptheta=1.0, samples: int = 201,
           sensing: Sensing | None = None, integral: bool = True) -> Design:
    """Gains for T_s = dt (s) whose slow modes settle in `settle` (s), for `law`: see the module docstring.

    omega_s = reach / (dt mu_hi). A settling time too short for the sample period (the slowest
    fast mode omega_s mu_lo not well above 2 lambda) is not refused here: `Design.limited` shows it,
    and the sampled-data check decides. law "robust" or "adaptive" (zeta: the law's, default
    `factory.default_zeta`) also chooses dC1, the slow modes for tracking and the boundary layer,
    from the law built on the gains (its model and its Eq. 44 bounds at `samples` instants).

    sensing: the measurement chain the loop runs with (default `Sensing()`: one sample of delay, the
    differentiated encoder through the filter at 1 / (10 T_s)); every reach constant (REACH, ROBUST_REACH,
    TOTAL_REACH, NONLINEAR_REACH, MIN_BUDGET) and `reach` itself are shares of the ideal loop's stability
    limit, and are scaled by `sensing.share` (`sensing.IDEAL`: 1, the ideal loop).

    integral: give the gains integral action (`control.integral`) at k_i = `integral_rate(lambda', T_s)`, the final
    lambda''s; the robust laws' bounds, and the layer sized from them, are then those over the tube it widens.
    """
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"design: dt = {dt!r}: expected a sampling period > 0 in s")
    if not (np.isfinite(settle) and settle > 0):
        raise ValueError(f"design: settle = {settle!r}: expected a settling time > 0 in s")
    if law not in ("exact", "exact-adaptive", "simplified", *ROBUST):
        raise ValueError(f"design: law = {law!r}: expected exact, exact-adaptive, simplified, robust or adaptive")
    reach = (ROBUST_REACH if law in ROBUST else REACH) if reach is None else reach
    if not (np.isfinite(reach) and 0 < reach < TOTAL_REACH):
        raise ValueError(f"design: reach = {reach!r}: expected 0 < omega_s T_s < {TOTAL_REACH:g}")
    sensing = (Sensing() if sensing is None else sensing).at(float(dt))
    scale = share(sensing, float(dt))
    # the chain's lag takes the same share of every budget: reach and the limits below are all omega T_s figures
    reach, total, nonlinear, budget = (scale * x for x in (reach, TOTAL_REACH, NONLINEAR_REACH, MIN_BUDGET))
    lam = 4.0 / float(settle)
    Dbar, lo, hi = inertia_spread(m, trajectory)
    omega = float(reach) / (float(dt) * hi)
    K = omega * Dbar
    slowest = omega * lo

    def place(target: float) -> float:  # lambda' whose slowest configuration's slow root is -target
        return target * (slowest - target) / (slowest - 2.0 * target) if slowest > 3.0 * target else 2.0 * target

    placed = place(lam)
    if law not in ROBUST:
        ki = integral_rate(placed, dt) if integral else 0.0
        g = _gains(m, K, placed, dt, None, payload_range, Ptheta, "k", ki)
        return Design(g, float(settle), lam, placed, omega, Dbar, (lo, hi), law, sensing=sensing, scale=scale, integral=ki)
    from .factory import default_zeta, make_law, with_gains  # the factory builds laws on gains: imported here, not at load

    zeta = default_zeta(m) if zeta is None else zeta
    t = np.linspace(0.0, float(trajectory.tf), samples)
    q, qd, qdd = trajectory.sample(t)
    D = m.D(q)
    # the torque the law's model misses along the reference, at each end of the payload range (the plant's model
    # with its last link scaled, as bounds.payload_scaled_K): what the slow modes must hold to the target
    def floor(built) -> tuple[float, float]:
        """T_s-free parts of the layer's gain that no width removes: inside the layer |qd_e| <~ eps, so the braces' own
        growth, (dB + dC + dD P_12) |qd_e|, and the alternative term's dC |s| add up to their row sums, divided by eps and
        multiplied by eps again: A = lambda_max(diag(rowsum(dB + 2 dC)), D), B = lambda_max(diag(rowsum dD), D), the
        floor being A + 2 lambda' B (1/s), the largest along the motion. (0, 0) where A alone takes half of what K
        leaves of NONLINEAR_REACH: no width and no lambda' meets it there, and the layer is sized for the linear loop
        alone (`Design.floor` False: the chattering is then the simulation's to judge)."""
        a = _gmax(np.broadcast_to(np.diag((built.dB + 2.0 * built.dC).sum(axis=1)), D.shape), D).max()
        b = _gmax(np.broadcast_to(np.diag(built.dD.sum(axis=1)), D.shape), D).max()
        if float(dt) * a >= 0.5 * (nonlinear - float(reach)):
            return 0.0, 0.0
        return float(a), float(b)

    def cap(built) -> float:
        """The largest lambda' whose cascade (2 lambda') and floor (2 lambda' B) leave the layer half of what K and A
        leave of NONLINEAR_REACH."""
        a, b = floor(built)
        return max(0.0, (nonlinear - float(reach) - float(dt) * a) / (4.0 * float(dt) * (1.0 + b)))

    def layer_for(built, placed: float) -> tuple[np.ndarray, float]:  # rho(t) (N, n) on the reference, the width it allows
        rho = np.array([(built.dB + built.dC) @ np.abs(qd[k]) + built.dG + built.dD @ np.abs(qdd[k]) for k in range(len(t))])
        a, b = floor(built)
        top = float(dt) * float(_gmax(rho[:, :, None] * np.eye(m.n), D).max())
        # linear, at zero error (the sampled-data check's loop): K, the cascade's fast root (of x^2 + (2 lambda' + omega) x
        # + lambda' omega, below omega + 2 lambda') and diag(rho) / eps within TOTAL_REACH (lambda_max is subadditive)
        linear = top / max(total - float(reach) - 2.0 * placed * float(dt), budget)
        # inside the layer, the floor a + 2 lambda' b on top, within NONLINEAR_REACH
        inside = top / max(nonlinear - float(reach) - float(dt) * (a + 2.0 * placed * (1.0 + b)), budget)
        return rho, max(linear, inside, 1e-9)  # a law whose bounds vanish along the motion still needs a width > 0

    first = _gains(m, K, placed, dt, None, payload_range, Ptheta, "alternative")
    built = make_law(law, m, first, trajectory, zeta)
    limit = min(slowest / 3.0, cap(built))  # above slowest / 3 the cascade's slow root no longer follows lambda'
    rho, layer = layer_for(built, max(placed, limit))  # the width at the largest lambda' allowed
    s = built.simplified
    phi = m.phi(q)
    miss = 0.0
    for c in payload_range:
        Kc = s.model.K + (c - 1.0) * s.model.K_last  # the plant's coefficients, as bounds.payload_scaled_K
        for k in range(len(t)):
            model = (built.regressor(q[k], qd[k], qdd[k], qd[k]) @ built.initial_state() if law == "adaptive" else
                     built.model_terms(q[k], qd[k], qdd[k], qd[k]))
            d = built._U(qd[k], qd[k], qdd[k]) @ (Kc @ phi[k]) + m.B @ qd[k] - model
            # inside the layer the robust term adds diag(rho) / eps to K: q_e = (lambda' (K + 2 diag(rho) / eps))^-1 d
            miss = max(miss, float(np.abs(np.linalg.solve(K + 2.0 * np.diag(rho[k]) / layer, d)).max()))
    tracking = TRACK_MARGIN * miss / TRACK_TARGET
    placed = min(max(placed, tracking), max(placed, limit))
    if law == "adaptive":
        # Eq. 49 integrates Psi^T s: its torque Psi P_theta^-1 Psi^T int s acts like P_qq on q_e = int(s - P_12 q_e), so
        # P_theta = p I with Psi P_theta^-1 Psi^T <= P_qq along the motion keeps it within the slow cascade's stiffness
        # Psi on the reference and on the way back from the initial error (q_e = +-INITIAL_ERROR, qd_e = -P_12 q_e on the slow
        # mode's line s = 0: v = qd_r - P_12 q_e, a = qdd_r - P_12 qd_e), where a P_12^2 q_e swells the D columns
        P12 = 2.0 * placed
        errors = (np.zeros(m.n), np.full(m.n, INITIAL_ERROR), np.full(m.n, -INITIAL_ERROR))
        psi = np.array([built.regressor(q[k] + e, qd[k] - P12 * e, qdd[k] + P12 * P12 * e, qd[k] - P12 * e)
                        for k in range(len(t)) for e in errors])
        Pqq = placed * K
        Ptheta = float(_gmax(psi @ np.swapaxes(psi, 1, 2), np.broadcast_to(Pqq, psi.shape[:1] + Pqq.shape)).max())
    # the bounds (Eq. 44 over E_q) depend on P_qq, Omega (and P_theta): the law is rebuilt on the final ones, its layer with
    # it. The simplification does not (it is the model's, zeta's and the motion's), so it is reused; gains equal to the
    # first ones (lambda' and P_theta unchanged, as on puma560 and ur5 at 2 ms) give the first law itself
    # with integral action the bounds are taken over the tube the shift widens (control.integral): a law of its own
    ki = integral_rate(placed, dt) if integral else 0.0
    again = _gains(m, K, placed, dt, None, payload_range, Ptheta, "alternative", ki)
    same = ki == 0.0 and all(np.array_equal(getattr(again, f), getattr(first, f)) for f in ("W", "Pqq", "Omega")) and \
        np.array_equal(np.asarray(again.ptheta_spec), np.asarray(first.ptheta_spec))
    final = built if same else with_gains(built, again, trajectory)
    rho, layer = layer_for(final, placed)
    g = _gains(m, K, placed, dt, layer, payload_range, Ptheta, "alternative", ki)
    return Design(g, float(settle), lam, placed, omega, Dbar, (lo, hi), law, tracking, layer / (2.0 * placed),
                  floor(final) != (0.0, 0.0), sensing, scale, ki)
