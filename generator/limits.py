"""Work estimated before it starts, against limits a user can raise.

Two inputs decide how much a run costs, and both are checked before anything is built:

* **Samples.** A trajectory of duration t_f is checked against the joint limits at one point
  per `trajectory._MAX_STEP` (1 ms), and a closed-loop run takes one controller step per
  sampling period T_s, each a CasADi plant integration with Python around it. Both counts
  must stay within `max_samples()`: $ZETAGEN_MAX_SAMPLES, default 10^7 (a 10^4 s trajectory at
  1 ms; the closed loop's arrays are then 6 n doubles per step, 480 MB for six joints).
* **Joints.** The exact model's basis decomposition samples D(q) on a grid of 5 points per
  revolute joint after the first (3 per prismatic one) and keeps a series of up to that many
  basis functions for each of the r = n(n+1)/2 + n^2(n+1)/2 + n coefficients, so its memory
  grows as r x 5^(n-1). `model_memory` estimates it as FIXED + BYTES_PER_ENTRY x r x grid
  (benchmarks/joint_memory.py measures p, the time and the peak memory for n = 2..8 against
  it, docs/cli.md); `exact_model` refuses a robot whose estimate exceeds `max_memory()`: $ZETAGEN_MAX_MEMORY
  (bytes), default half the machine's physical memory.
"""
from __future__ import annotations

import math
import os

from .errors import InputError

__all__ = ["max_samples", "max_memory", "check_samples", "model_memory", "check_model"]

DEFAULT_MAX_SAMPLES = 10**7
# Bytes per (coefficient, grid point): the peak Python allocation of generic arms' decompositions
# (tracemalloc, tests/test_inputs.py) is 159, 106 and 85 B per r x grid for n = 4, 5, 6, falling towards
# the dicts of Term -> (2,) arrays and K, K_last as (r, p) doubles; 128 plus FIXED covers every n from 2.
BYTES_PER_ENTRY = 128
FIXED = 16 * 2**20  # the symbolic model and CasADi functions of a small arm (1 MiB traced at n = 4)


def _env(name: str, default: float) -> float:
    text = os.environ.get(name)
    if text is None or not text.strip():
        return default
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (value > 0 and math.isfinite(value)):
        raise InputError(f"${name}", name, text, "a positive number (unset it for the default)")
    return value


def max_samples() -> int:
    """The most samples a trajectory or a closed-loop run may imply ($ZETAGEN_MAX_SAMPLES, default 10^7)."""
    return int(_env("ZETAGEN_MAX_SAMPLES", DEFAULT_MAX_SAMPLES))


def max_memory() -> float:
    """Bytes the exact model's decomposition may be estimated to take ($ZETAGEN_MAX_MEMORY, default half of RAM)."""
    try:
        ram = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        ram = 8 * 2**30
    return _env("ZETAGEN_MAX_MEMORY", ram / 2)


def check_samples(duration: float, step: float, source: str, field: str, value, what: str) -> int:
    """The sample count duration / step (+1), or an InputError when it exceeds max_samples().

    `what` says what the samples are ("limit-check points, one per 1 ms", "controller steps at T_s").
    """
    count = math.ceil(duration / step) + 1 if duration / step < 1e300 else math.inf
    limit = max_samples()
    if count > limit:
        raise InputError(source, field, value, f"at most {limit:.3g} {what} ({count:.3g} here, {duration:g} s / {step:g} s); "
                         f"set ZETAGEN_MAX_SAMPLES to allow more")
    return int(count)


def _grid(revolute) -> int:
    # the first joint does not enter D (Eq. 1's D(q) does not depend on q_1): one point
    return math.prod((5 if r else 3) for r in list(revolute)[1:])


def _coefficients(n: int) -> int:
    # d_ij (i <= j), h_ijk (j <= k), g_i
    return n * (n + 1) // 2 + n * n * (n + 1) // 2 + n


def model_memory(robot) -> float:
    """Estimated peak bytes of the basis decomposition of `robot` (see the module docstring)."""
    return float(FIXED + BYTES_PER_ENTRY * _coefficients(robot.n) * _grid(robot.revolute))


def check_model(robot) -> None:
    """Raise InputError when the decomposition of `robot` is estimated to need more than max_memory()."""
    need, limit = model_memory(robot), max_memory()
    if need > limit:
        raise InputError(robot.source, "joints", f"{robot.n} joints", f"a robot whose exact model fits in {limit / 2**30:.3g} GiB: "
                         f"its basis decomposition is estimated at {need / 2**30:.3g} GiB (a grid of 5 points per revolute "
                         f"joint after the first, 3 per prismatic one, times {_coefficients(robot.n)} "
                         f"coefficients); set ZETAGEN_MAX_MEMORY (bytes) to allow more")
