"""The plant: the exact model of Eq. 11 as an ODE, integrated with fixed-step RK4.

The vector field is the recursive Newton-Euler form of the same arm
(`generator.recursive`, equal to the Lagrange-Euler model to rounding), because
it is some twenty times cheaper to evaluate; a whole zero-order-hold interval
of RK4 steps is one compiled CasADi call.
"""
from __future__ import annotations

from collections import OrderedDict
from typing import Callable

import casadi as ca
import numpy as np

from generator import cache
from generator.model import ExactModel
from generator.recursive import forward_dynamics


# s: the plant's RK4 step is the largest whole fraction of T_s not above this (a ZOH interval is a whole number
# of steps); the closed-loop checks, the sweeps and the benchmarks all integrate with it
PLANT_STEP = 0.001


# The CasADi functions of the plants made in this process, by what they are functions of (the robot's content, B and
# the payload scale; a plant with an actuation is never shared): a run, a sampled-data check and verify's loops each
# make a Plant, and building the recursion symbolically is 0.13 s CPU on a six-joint arm, far more than a short run.
PLANTS = 16
_BUILT: OrderedDict = OrderedDict()


def plant_step(Ts: float, finest: float = PLANT_STEP) -> float:
    """The plant step h for the sampling period Ts (s): Ts split into round(Ts / finest) (at least 1) equal steps."""
    return Ts / max(1, int(round(Ts / finest)))


def checked_state(plant: str, n: int, x, tau) -> tuple[np.ndarray, np.ndarray]:
    """x (2n,) and tau (n,) as float arrays; a ValueError naming `plant` for a wrong shape or a non-finite entry."""
    x = np.asarray(x, dtype=float)
    tau = np.asarray(tau, dtype=float)
    if x.shape != (2 * n,) or tau.shape != (n,):
        raise ValueError(f"{plant}: x has shape {x.shape}, tau {tau.shape}; expected ({2 * n},) and ({n},)")
    if not (np.isfinite(x).all() and np.isfinite(tau).all()):
        raise ValueError(f"{plant}: x = {x.tolist()} or tau = {tau.tolist()} is not finite")
    return x, tau


def rk4_step(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, h: float) -> np.ndarray:
    """One classical fourth-order Runge-Kutta step of xdot = f(x)."""
    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def _functions(model: ExactModel, payload_scale: float, actuation) -> tuple:
    """The forward dynamics, xdot, one RK4 step and the (empty) table of ZOH intervals by steps, as CasADi functions."""
    n = model.n
    f = forward_dynamics(model.robot, model.B)
    x, tau, h = ca.SX.sym("x", 2 * n), ca.SX.sym("tau", n), ca.SX.sym("h")
    s = ca.DM(payload_scale)
    applied = (lambda z: tau) if actuation is None else (lambda z: actuation(z, tau))
    xdot = ca.Function("xdot", [x, tau], [f(x, applied(x), s)])
    step = ca.Function("rk4", [x, tau, h], [rk4_step(lambda z: f(z, applied(z), s), x, h)])
    return f, xdot, step, {}


class Plant:
    """The arm with state x = [q, qd] (2n,), its last link (with payload) at `payload_scale` times its nominal mass.

    `step(x, tau, h)` is one RK4 step with tau held; `advance(x, tau, h, steps)`
    runs `steps` of them (one zero-order-hold interval) in one call. `actuation(x, tau)`,
    when given, maps the commanded torque (SX, (n,)) to what the joints get, as a CasADi
    expression of the state too (the realistic loop's unmodelled Coulomb friction and
    torque ripple, `firmware_sim.realistic`); None: the joints get tau.
    """

    def __init__(self, model: ExactModel, payload_scale: float = 1.0,
                 actuation: Callable[[ca.SX, ca.SX], ca.SX] | None = None) -> None:
        if not np.isfinite(payload_scale) or payload_scale <= 0:
            raise ValueError(f"Plant: payload_scale = {payload_scale!r}: expected a positive number")
        self.model = model
        self.n = model.n
        self.payload_scale = float(payload_scale)
        key = None if actuation is not None else (cache.key(model.robot), model.B.tobytes(), self.payload_scale)
        built = _BUILT.get(key) if key is not None else None
        if built is None:
            built = _functions(model, self.payload_scale, actuation)
            if key is not None and PLANTS > 0:
                _BUILT[key] = built
                while len(_BUILT) > PLANTS:
                    _BUILT.popitem(last=False)
        elif key is not None:
            _BUILT.move_to_end(key)
        self._f, self._xdot, self._step, self._advance = built

    def derivative(self, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """xdot = [qd, qdd] (2n,)."""
        return np.asarray(self._xdot(x, tau)).ravel()

    def _check(self, x, tau) -> tuple[np.ndarray, np.ndarray]:
        return checked_state("Plant", self.n, x, tau)

    def step(self, x: np.ndarray, tau: np.ndarray, h: float) -> np.ndarray:
        x, tau = self._check(x, tau)
        return np.asarray(self._step(x, tau, h)).ravel()

    def advance(self, x: np.ndarray, tau: np.ndarray, h: float, steps: int) -> np.ndarray:
        """`steps` RK4 steps of size h (s) with tau held (zero-order hold); returns the final state (2n,)."""
        x, tau = self._check(x, tau)
        f = self._advance.get(steps)
        if f is None:
            xs, ts, hs = ca.SX.sym("x", 2 * self.n), ca.SX.sym("tau", self.n), ca.SX.sym("h")
            acc = self._step.mapaccum("advance", steps, [0], [0])
            f = self._advance[steps] = ca.Function("advance", [xs, ts, hs], [acc(xs, ts, hs)[:, -1]])
        return np.asarray(f(x, tau, h)).ravel()
