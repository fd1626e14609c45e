"""The plant: the exact model of Eq. 11 as an ODE, integrated with fixed-step RK4."""
from __future__ import annotations

from typing import Callable

import numpy as np

from generator.model import ExactModel


def rk4_step(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, h: float) -> np.ndarray:
    """One classical fourth-order Runge-Kutta step of xdot = f(x)."""
    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


class Plant:
    """State x = [q, qd] (2n,); `step(x, tau, h)` holds tau constant over the step (zero-order hold)."""

    def __init__(self, model: ExactModel) -> None:
        self.model = model
        self.n = model.n

    def derivative(self, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        q, qd = x[: self.n], x[self.n :]
        return np.concatenate([qd, self.model.forward_dynamics(q, qd, tau)])

    def step(self, x: np.ndarray, tau: np.ndarray, h: float) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        tau = np.asarray(tau, dtype=float)
        if x.shape != (2 * self.n,) or tau.shape != (self.n,):
            raise ValueError(f"Plant.step: x has shape {x.shape}, tau {tau.shape}; expected ({2 * self.n},) and ({self.n},)")
        return rk4_step(lambda s: self.derivative(s, tau), x, h)
