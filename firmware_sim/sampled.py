"""The sampled-data check: is the continuous-time design stable when run at T_s?

Along the trajectory (at `points` instants, the reference frozen over one
sample) the closed loop is linearised at zero tracking error:
- continuous: A = d/dx [plant xdot(x, law(x))] — its eigenvalues give the slow
  and fast modes of the continuous loop;
- sampled: J = d/dx_k of x_{k+1} = plant advanced over T_s with law(x_k) held —
  its spectral radius decides stability of the sampled loop (> 1: unstable).
Derivatives are central differences of the real plant and law (step 1e-6),
so the check applies to any controller callable, the generated C included.
The sign terms of Eq. 35 are left out (they are not linear; a boundary layer's
saturation is kept), and adaptive estimates are frozen at their initial value. A law's
`dynamic_state` leading entries of its state (the integral's reference shift, `control.integral`)
are part of the linearised state instead: the loop's x grows by them, their update is the
law's own (the step's), and the continuous loop takes their rate as (update - w) / T_s.

With a measurement chain (`sensing`, `generator.control.sensing.Sensing`: a computation delay
and the velocity from the encoder's backward difference, raw or through the first-order
filter, as `realistic.simulate` runs them) the sampled map's state grows by the last reading,
the filter's output and the commands not yet applied, and J is the Jacobian of that map (the
encoder's quantization and noise are not linear and are left out).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from generator.control.sensing import Sensing, split

from .loop import reference
from .plant import Plant, plant_step

EPS = 1e-6


@dataclass(frozen=True)
class SampledCheck:
    Ts: float  # s
    spectral_radius: float  # worst over the trajectory of max |eig(J)|
    slow: float  # 1/s, the largest real part of the continuous eigenvalues (worst over the trajectory)
    fast: float  # 1/s, the most negative real part
    worst_time: float  # s, where the spectral radius is largest

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1.0

    def summary(self) -> str:
        verdict = "stable" if self.stable else "UNSTABLE"
        return (f"sampled-data check at T_s = {self.Ts * 1e3:g} ms: spectral radius {self.spectral_radius:.4f} "
                f"(worst at t = {self.worst_time:.2f} s) -> predicted {verdict}; continuous loop: slow mode "
                f"{self.slow:.4g} 1/s, fast mode {self.fast:.4g} 1/s")


def _jacobian(f, x: np.ndarray) -> np.ndarray:
    cols = []
    for i in range(len(x)):
        d = np.zeros_like(x)
        d[i] = EPS
        cols.append((f(x + d) - f(x - d)) / (2 * EPS))
    return np.stack(cols, axis=1)


def _jacobians(plant: Plant, control, x: np.ndarray, h: float, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """The Jacobians of the continuous loop and of the sampled map at x, by `_jacobian`'s central differences, with the
    law evaluated once per perturbed state for both (what the two separate differences computed twice)."""
    ca, cj = [], []
    for i in range(len(x)):
        d = np.zeros_like(x)
        d[i] = EPS
        up, dn = x + d, x - d
        u_up, u_dn = control(up), control(dn)
        ca.append((plant.derivative(up, u_up) - plant.derivative(dn, u_dn)) / (2 * EPS))
        cj.append((plant.advance(up, u_up, h, steps) - plant.advance(dn, u_dn, h, steps)) / (2 * EPS))
    return np.stack(ca, axis=1), np.stack(cj, axis=1)


def _chain(sensing: Sensing, Ts: float) -> tuple[int, float, float]:
    """(commands held, the delay's part of a sample to apply the oldest one for (s), the filter's a)."""
    s = sensing.at(Ts)
    whole, rest = split(s.delay, Ts)
    return whole + (1 if rest > 0 else 0), rest, s.pole(Ts)


def check(plant: Plant, law, trajectory, Ts: float, h: float | None = None, points: int = 41,
          sensing: Sensing | None = None) -> SampledCheck:
    """Linearise the loop of `law` (with .step(state, ..., smooth=True) and .initial_state()) at `points` instants;
    with `sensing`, the loop through that measurement chain (module docstring)."""
    n = plant.n
    h = plant_step(Ts) if h is None else h
    steps = int(round(Ts / h))
    state = law.initial_state()
    k = int(getattr(law, "dynamic_state", 0))  # the law's state entries that are linearised, not frozen
    chain = None if sensing is None else (sensing.at(Ts), *_chain(sensing, Ts))
    worst, worst_t, slow, fast = 0.0, 0.0, -np.inf, np.inf
    for t in np.linspace(0.0, float(trajectory.tf), points):
        qr, qdr, qddr = reference(trajectory, t)
        xr = np.concatenate([qr, qdr])

        def evaluate(q: np.ndarray, qd: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            """The torque and the updated dynamic state (k,) from the law's state with w in its first k entries."""
            st = state.copy()
            st[:k] = w
            return law.step(st, q, qd, qr, qdr, qddr, smooth=True), st[:k].copy()

        def control(x: np.ndarray) -> np.ndarray:
            return evaluate(x[:n], x[n:2 * n], x[2 * n:])[0]

        if k:  # x = (q, qd, w): the plant's state and the law's
            def flow(x: np.ndarray) -> np.ndarray:
                tau, w2 = evaluate(x[:n], x[n:2 * n], x[2 * n:])
                return np.concatenate([plant.derivative(x[:2 * n], tau), (w2 - x[2 * n:]) / Ts])

            def sample(x: np.ndarray) -> np.ndarray:
                tau, w2 = evaluate(x[:n], x[n:2 * n], x[2 * n:])
                return np.concatenate([plant.advance(x[:2 * n], tau, h, steps), w2])

            xk = np.concatenate([xr, np.zeros(k)])
            A = _jacobian(flow, xk)
            J = _jacobian(sample, xk) if chain is None else _jacobian(
                _sensed_map(plant, law, state, chain, (qr, qdr, qddr), Ts, h, k),
                np.concatenate([_sensed_point(chain, xr, control(xk), n, Ts), np.zeros(k)]))
        elif chain is None:  # one law evaluation per perturbed state serves both Jacobians
            A, J = _jacobians(plant, control, xr, h, steps)
        else:
            A = _jacobian(lambda x: plant.derivative(x, control(x)), xr)
            J = _jacobian(_sensed_map(plant, law, state, chain, (qr, qdr, qddr), Ts, h), _sensed_point(chain, xr, control(xr), n, Ts))
        ev = np.linalg.eigvals(A).real
        slow, fast = max(slow, ev.max()), min(fast, ev.min())
        rho = float(np.abs(np.linalg.eigvals(J)).max())
        if rho > worst:
            worst, worst_t = rho, float(t)
    return SampledCheck(float(Ts), worst, float(slow), float(fast), worst_t)


def _sensed_point(chain, xr: np.ndarray, tau: np.ndarray, n: int, Ts: float) -> np.ndarray:
    """The operating point of the sensed map: on the reference, the last reading one sample back along qd_r, the
    filter settled at qd_r, the commands in flight the law's torque there."""
    s, held, _, _ = chain
    prev, y = (xr[:n] - Ts * xr[n:], xr[n:]) if s.velocity != "exact" else (np.zeros(n), np.zeros(n))
    return np.concatenate([xr, prev, y, np.tile(tau, held)])


def _sensed_map(plant: Plant, law, state, chain, ref, Ts: float, h: float, k: int = 0):
    """z_k -> z_k+1 for z = (q, qd, last reading, filter output, commands in flight oldest first, and the law's k
    dynamic state entries), as `realistic.simulate` steps: the law reads (q, the filtered difference), its command
    joins the queue, and over [t_k, t_k+1) the oldest command acts for the delay's rest of a sample, the next one
    for the remainder."""
    s, held, rest, a = chain
    n = plant.n
    qr, qdr, qddr = ref

    def advance(x: np.ndarray, tau: np.ndarray, span: float) -> np.ndarray:
        k = max(1, int(np.ceil(span / h - 1e-9)))
        return plant.advance(x, tau, span / k, k)

    def f(z: np.ndarray) -> np.ndarray:
        x, prev, y = z[:2 * n], z[2 * n:3 * n], z[3 * n:4 * n]
        q = x[:n]
        if s.velocity == "exact":
            qd_m, prev2, y2 = x[n:], np.zeros(n), np.zeros(n)
        else:
            y2 = a * y + (1.0 - a) * (q - prev) / Ts
            qd_m, prev2 = y2, q
        st = state.copy()
        if k:
            st[:k] = z[len(z) - k:]
        tau = law.step(st, q, qd_m, qr, qdr, qddr, smooth=True)
        queue = [z[(4 + i) * n:(5 + i) * n] for i in range(held)] + [tau]
        if rest > 0:
            x = advance(advance(x, queue[0], rest), queue[1], Ts - rest)
        else:
            x = advance(x, queue[0], Ts)
        return np.concatenate([x, prev2, y2, *queue[1:], st[:k]])

    return f


def stability_limit(plant: Plant, law, trajectory, lo: float = 0.0005, hi: float = 0.05, points: int = 21, tol: float = 0.02) -> float:
    """The largest T_s (s) the check predicts stable, by bisection to a relative `tol` (hi if all of [lo, hi] is)."""
    if check(plant, law, trajectory, hi, points=points).stable:
        return hi
    if not check(plant, law, trajectory, lo, points=points).stable:
        return 0.0
    while hi - lo > tol * lo:
        mid = 0.5 * (lo + hi)
        if check(plant, law, trajectory, mid, h=mid / 10, points=points).stable:
            lo = mid
        else:
            hi = mid
    return lo
