"""The gain set shared by every law: W, P_qq, Omega, P_12 = P_qq^-1 Omega, P_theta (Eqs. 12, 16, 25).

A gains file is TOML with the keys `W`, `Pqq`, `Omega`, `Ptheta` (each a number
meaning that number times I, a list meaning the diagonal, or a list of rows)
and optionally `dt` (the control sampling period T_s in s), `boundary_layer`
(the width eps of the saturation that replaces sign in Eq. 35),
`payload_range` ([low, high] scales of the last link's mass for Eq. 44) and `dc1`
(the robust laws' Delta C_1 term: "k", the paper's k I, or "alternative", the form
below Eq. 40; a gain design chooses it with the boundary layer, so it travels with them),
`integral` (k_i in 1/s, the integral action of `control.integral`; 0, the paper's laws, turns it off) and
`integral_limit` (rad, the most the integral may shift the reference by, its anti-windup clamp).
Missing keys take the paper's values: W = 40I, P_qq = 4I, Omega = I, P_theta = I, no integral action.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from .. import validate
from ..errors import InputError

KEYS = {"W", "Pqq", "Omega", "Ptheta", "dt", "boundary_layer", "payload_range", "dc1", "integral", "integral_limit"}
DC1_FORMS = ("k", "alternative")
MAX_GAIN = 1e12  # |entry| of W, Pqq, Omega, Ptheta: K = W + Pqq Omega^-1 Pqq and the torques stay far from overflow
# rad: the integral's clamp unless told, |k_i z| per joint. The disturbances it is for (payload, friction, ripple)
# leave errors of a few mrad on a designed loop; 0.05 rad covers ten times that and bounds the windup from the
# 0.2 rad initial errors to a quarter of them (the tube of the robust laws' bounds grows by it: `control.integral`)
INTEGRAL_LIMIT = 0.05
MAX_PERIOD = 1.0  # s: the sampled-data check integrates the plant over one period in 1 ms steps, 4n times at 41 instants


def _matrix(value, n: int, source: str, field: str) -> np.ndarray:
    if isinstance(value, np.ndarray):  # gains rebuilt from validated ones (the CLI's --dt, --boundary-layer)
        value = value.tolist()
    elif isinstance(value, tuple):
        value = list(value)
    a = validate.square(source, value, field, n)
    if np.abs(a).max() > MAX_GAIN:
        raise InputError(source, field, value, f"entries of magnitude at most {MAX_GAIN:g}")
    if np.abs(a - a.T).max() > 1e-12 * max(1.0, np.abs(a).max()) or np.linalg.eigvalsh(0.5 * (a + a.T)).min() <= 0:
        raise InputError(source, field, value, "a symmetric positive definite matrix")
    return 0.5 * (a + a.T)


@dataclass(frozen=True)
class Gains:
    """Validated gains for an n-joint arm (matrices (n, n); P_theta as given, sized by each adaptive law)."""

    W: np.ndarray
    Pqq: np.ndarray
    Omega: np.ndarray
    ptheta_spec: object = 1.0
    dt: float = 0.01  # s, the control sampling period T_s
    boundary_layer: float | None = None  # eps of the saturation replacing sign (None: sign, Eq. 35)
    payload_range: tuple[float, float] = (0.8, 1.2)
    source: str = "defaults"
    dc1: str = "k"  # the robust laws' Delta C_1 form (SimplifiedLaw), unless a law is built with its own
    integral: float = 0.0  # 1/s, k_i of the integral action (`control.integral`); 0: none, the paper's laws
    integral_limit: float = INTEGRAL_LIMIT  # rad, the clamp of the integral's shift of the reference

    @property
    def n(self) -> int:
        return self.W.shape[0]

    # Solved once per Gains (the fields never change) and read-only: a law's step reads P_12 twice, and
    # solving it again each step was a tenth of a simulated loop's time.
    @cached_property
    def P12(self) -> np.ndarray:
        """P_12 = P_qq^-1 Omega (Eq. 12), (n, n), read-only."""
        return _frozen(np.linalg.solve(self.Pqq, self.Omega))

    @cached_property
    def feedback(self) -> np.ndarray:
        """The feedback matrix K = W + P_qq Omega^-1 P_qq of Eq. 16 (named so: K is the basis coefficients' matrix here),
        (n, n), read-only."""
        return _frozen(self.W + self.Pqq @ np.linalg.solve(self.Omega, self.Pqq))

    def Ptheta(self, size: int) -> np.ndarray:
        """P_theta (size, size) for a law with `size` parameters."""
        return _matrix(self.ptheta_spec, size, self.source, "Ptheta")


def make_gains(n: int, W=40.0, Pqq=4.0, Omega=1.0, Ptheta=1.0, dt: float = 0.01, boundary_layer: float | None = None,
               payload_range=(0.8, 1.2), source: str = "gains", dc1: str = "k", integral: float = 0.0,
               integral_limit: float = INTEGRAL_LIMIT) -> Gains:
    """Gains for n joints, validated: W, P_qq, Omega, P_theta symmetric positive definite, P_12 >= 0 entrywise,
    0 <= k_i T_s < 1 (the integral's forward-Euler update stays a stable first-order filter), the clamp > 0."""
    period = check_period(dt, source)
    g = Gains(_matrix(W, n, source, "W"), _matrix(Pqq, n, source, "Pqq"), _matrix(Omega, n, source, "Omega"), Ptheta,
              period, None if boundary_layer is None else _positive(boundary_layer, source, "boundary_layer"),
              _payload(payload_range, source), source, _dc1(dc1, source), *_integral(integral, integral_limit, period, source))
    # P_theta's size is each adaptive law's parameter count (Gains.Ptheta); its values are checked now
    spec = Ptheta.tolist() if isinstance(Ptheta, np.ndarray) else list(Ptheta) if isinstance(Ptheta, tuple) else Ptheta
    _matrix(spec, len(spec) if isinstance(spec, list) and spec else 1, source, "Ptheta")
    with np.errstate(all="ignore"):  # an overflow here is the error below, not a warning
        finite = np.all(np.isfinite(g.feedback)) and np.all(np.isfinite(g.P12))
    if not finite:
        raise InputError(source, "Omega", Omega, "gains whose K = W + Pqq Omega^-1 Pqq and Pqq^-1 Omega are finite")
    if np.any(g.P12 < -1e-12 * np.abs(g.P12).max()):
        raise InputError(source, "Omega", Omega, f"P_12 = Pqq^-1 Omega with nonnegative entries (got {np.round(g.P12, 6).tolist()})")
    return g


def load_gains(path: str | Path, n: int) -> Gains:
    """Gains from a TOML file (see the module docstring) for an n-joint arm."""
    p = Path(path)
    source = str(p)
    doc = validate.load_toml(validate.read_bytes(p, source, "gains file"), source)
    unknown = sorted(set(doc) - KEYS)
    if unknown:
        raise InputError(source, unknown[0], doc[unknown[0]], f"one of {', '.join(sorted(KEYS))}")
    kw = {k: doc[k] for k in sorted(KEYS) if k in doc}
    return make_gains(n, source=source, **kw)


def _frozen(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


def _positive(value, source: str, field: str) -> float:
    return validate.number(source, value, field, positive=True)


def check_period(value, source: str, field: str = "dt") -> float:
    """The sampling period T_s: at least validate.MIN_STEP, at most MAX_PERIOD."""
    return validate.number(source, value, field, low=validate.MIN_STEP, high=MAX_PERIOD,
                           expected=f"a sampling period in [{validate.MIN_STEP:g}, {MAX_PERIOD:g}] s (the sampled-data "
                           f"check integrates the plant over one period in 1 ms steps)")


def _integral(ki, limit, period: float, source: str) -> tuple[float, float]:
    """k_i (1/s) and its clamp (rad), validated against the (validated) sampling period."""
    ki = validate.number(source, ki, "integral", low=0.0, expected=f"k_i in 1/s, 0 <= k_i < 1 / T_s = {1.0 / period:g}")
    if ki * period >= 1.0:
        raise InputError(source, "integral", ki, f"k_i in 1/s with k_i T_s < 1 (T_s = {period:g} s: below {1.0 / period:g})")
    return ki, validate.number(source, limit, "integral_limit", positive=True)


def with_period(g: Gains, dt: float, source: str | None = None) -> Gains:
    """g at the sampling period dt (s), every other field kept (validated again: k_i T_s < 1 at the new period)."""
    return make_gains(g.n, g.W, g.Pqq, g.Omega, g.ptheta_spec, dt, g.boundary_layer, g.payload_range,
                      g.source if source is None else source, g.dc1, g.integral, g.integral_limit)


def _dc1(value, source: str) -> str:
    if value not in DC1_FORMS:
        raise InputError(source, "dc1", value, "k (the paper's k I) or alternative (the form below Eq. 40)")
    return value


def _payload(value, source: str) -> tuple[float, float]:
    expected = "[low, high] with 0 < low <= 1 <= high"
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise InputError(source, "payload_range", value, expected)
    low, high = (validate.number(source, v, f"payload_range[{k}]", expected=expected) for k, v in enumerate(value))
    if not 0 < low <= 1 <= high:
        raise InputError(source, "payload_range", value, expected)
    return low, high
