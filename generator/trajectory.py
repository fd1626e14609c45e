"""Reference trajectories q(t), qd(t), qdd(t): file formats, validation and limit checks.

Three formats (docs/trajectory-format.md):

* TOML ``kind = "quintic"``: waypoints joined by rest-to-rest quintic segments;
* TOML ``kind = "fourier"``: the finite Fourier series excitation trajectory of Swevers et al.;
* CSV ``t,q1..qn,qd1..qdn,qdd1..qddn``: a piecewise quintic Hermite spline through the samples.

The quintic kind is the piecewise quintic Hermite spline with qd = qdd = 0 at every
waypoint, so it shares the CSV evaluator.  Units: s, rad (m for prismatic joints),
rad/s, rad/s^2.
"""
from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field, fields
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

import numpy as np
from numpy.typing import ArrayLike

from . import limits, validate
from .errors import InputError

if TYPE_CHECKING:
    from .robot import Robot

__all__ = ["Trajectory", "load_trajectory", "shipped_trajectories", "default_trajectory"]

KINDS = ("quintic", "fourier")
_PACKAGE = "generator.trajectories"
_MIN_POINTS = 10_000  # the limit check samples at least this many points ...
_MAX_STEP = 1e-3  # ... and at least one every millisecond (s)
_CHUNK = 20_000  # points evaluated at once by the limit check
_SLACK = 1e-9  # relative rounding slack on the limits (a waypoint exactly on a limit is allowed)
_MAX_HARMONICS = 100  # Fourier harmonics: Fourier.sup holds 20001 x n x K values (112 MB for 7 joints at 100)
_CHECKED = "limit-check points, one per 1 ms,"

Samples = tuple[np.ndarray, np.ndarray, np.ndarray]


def _frozen(a: ArrayLike) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


# --------------------------------------------------------------------------- evaluators
# Each takes t of shape (N,) (inside [0, tf]) and returns q, qd, qdd of shape (N, n).


@dataclass(frozen=True, eq=False)
class _Hermite:
    """Piecewise quintic Hermite spline: matches q, qd, qdd at every knot, hence C2.

    knots (M+1,) s.  On [t_i, t_i+1], with h = t_i+1 - t_i and s = (t - t_i) / h in [0, 1],
    q = sum_k coef[i, k] s^k; coef is (M, 6, n).
    """

    knots: np.ndarray
    coef: np.ndarray

    @staticmethod
    def build(knots: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> "_Hermite":
        """knots (M+1,); q, qd, qdd (M+1, n): the values the spline takes at the knots."""
        h = np.diff(knots)[:, None]
        d = q[1:] - q[:-1]
        v0, v1 = qd[:-1] * h, qd[1:] * h  # derivatives with respect to s
        a0, a1 = qdd[:-1] * h**2, qdd[1:] * h**2
        coef = np.stack(
            [
                q[:-1],
                v0,
                a0 / 2,
                10 * d - 6 * v0 - 4 * v1 - (3 * a0 - a1) / 2,
                -15 * d + 8 * v0 + 7 * v1 + (3 * a0 - 2 * a1) / 2,
                6 * d - 3 * v0 - 3 * v1 - (a0 - a1) / 2,
            ],
            axis=1,
        )
        return _Hermite(_frozen(knots), _frozen(coef))

    def __call__(self, t: np.ndarray) -> Samples:
        # A time on a knot uses the segment that starts there (s = 0: the sample itself).
        i = np.clip(np.searchsorted(self.knots, t, side="right") - 1, 0, len(self.knots) - 2)
        h = (self.knots[i + 1] - self.knots[i])[:, None]
        s = (t - self.knots[i])[:, None] / h
        c = self.coef[i]  # (N, 6, n)
        q, dq, ddq = c[:, 5], 5 * c[:, 5], 20 * c[:, 5]  # Horner for p, p', p''
        for k in (4, 3, 2, 1, 0):
            q = q * s + c[:, k]
            if k >= 1:
                dq = dq * s + k * c[:, k]
            if k >= 2:
                ddq = ddq * s + k * (k - 1) * c[:, k]
        return q, dq / h, ddq / h**2

    def sup(self, order: int) -> np.ndarray:
        """(n,) an upper bound of max_t |d^order q_j / dt^order| over the whole spline (order 0..5)."""
        c = self.coef  # (M, 6, n), powers of s
        for _ in range(order):
            c = c[:, 1:] * np.arange(1, c.shape[1])[None, :, None]
        if not c.shape[1]:
            return np.zeros(c.shape[2])
        h = np.diff(self.knots)[:, None]
        return (_bernstein_sup(c) / h**order).max(axis=0) * (1.0 + _ROUND)


# Relative rounding allowance of the polynomial bounds: the shift and the Bernstein sums
# below have at most ~40 terms of magnitude at most the result's, each rounded once.
_ROUND = 1e-12
_SPLIT = 16  # sub-intervals per piece for the Bernstein bound: its overestimate falls as 1/_SPLIT^2


def _bernstein_sup(c: np.ndarray) -> np.ndarray:
    """(M, n) upper bounds of max over s in [0, 1] of |sum_k c[i, k, j] s^k| for c (M, d + 1, n).

    On each of _SPLIT sub-intervals [a, a + w] the polynomial is re-expanded in u in [0, 1]
    (g_k = w^k p^(k)(a) / k!) and written in the Bernstein basis of degree d, whose
    coefficients b_i = sum_(k <= i) C(i, k) / C(d, k) g_k enclose it: min b <= p <= max b
    (the convex-hull property).
    """
    d = c.shape[1] - 1
    w = 1.0 / _SPLIT
    out = np.zeros((c.shape[0], c.shape[2]))
    comb = np.array([[math.comb(j, k) for j in range(d + 1)] for k in range(d + 1)], dtype=float)
    to_bern = np.array([[math.comb(i, k) / math.comb(d, k) if k <= i else 0.0 for k in range(d + 1)] for i in range(d + 1)])
    for piece in range(_SPLIT):
        a = piece * w
        # T[k, j] = C(j, k) a^(j - k) w^k: the coefficients of p(a + w u) in powers of u
        T = np.array([[comb[k, j] * a ** (j - k) * w**k if j >= k else 0.0 for j in range(d + 1)] for k in range(d + 1)])
        b = np.einsum("ik,kj,mjn->min", to_bern, T, c)
        out = np.maximum(out, np.abs(b).max(axis=1))
    return out


@dataclass(frozen=True, eq=False)
class _Fourier:
    """q_j = q0_j + sum_k a_jk/(omega k) sin(omega k t) - b_jk/(omega k) cos(omega k t)."""

    omega: float  # rad/s
    q0: np.ndarray  # (n,)
    a: np.ndarray  # (n, K)
    b: np.ndarray  # (n, K)

    @cached_property
    def _tables(self) -> tuple[np.ndarray, ...]:
        # what every call multiplies by, made once: a closed loop samples the reference once per step, and
        # remaking these was a third of each sample's time; the same arrays (views alike), so the same products
        w = self.omega * np.arange(1, self.a.shape[1] + 1)  # (K,) rad/s
        return w, (self.a / w).T, (self.b / w).T, self.a.T, self.b.T, (self.a * w).T, (self.b * w).T

    def __call__(self, t: np.ndarray) -> Samples:
        w, a_w, b_w, a, b, aw, bw = self._tables
        x = t[:, None] * w
        s, c = np.sin(x), np.cos(x)  # (N, K)
        q = self.q0 + s @ a_w - c @ b_w
        qd = c @ a + s @ b
        qdd = -s @ aw + c @ bw
        return q, qd, qdd

    def sup(self, order: int, tf: float = 0.0, samples: int = 20001) -> np.ndarray:
        """(n,) an upper bound of max over [0, tf] of |d^order q_j / dt^order|.

        The smaller of two bounds: every harmonic at its amplitude, and the largest of
        `samples` equispaced values plus half their spacing times the first bound of
        the next derivative (no point is farther than that from a sample).
        """
        w = self.omega * np.arange(1, self.a.shape[1] + 1)  # (K,)
        R, beta = np.hypot(self.a, self.b), np.arctan2(self.b, self.a)  # q = q0 + sum R / w sin(w t - beta)

        def amplitude(r: int) -> np.ndarray:
            return (R * w ** (r - 1.0)).sum(axis=1) + (np.abs(self.q0) if r == 0 else 0.0)

        t = np.linspace(0.0, tf, samples)
        x = np.einsum("tnk,nk->tn", np.sin(t[:, None, None] * w - beta[None] + order * np.pi / 2), R * w ** (order - 1.0))
        if order == 0:
            x = x + self.q0
        # the sampled values carry a rounding error below _ROUND of the amplitude sum
        sampled = np.abs(x).max(axis=0) + 0.5 * (tf / (samples - 1)) * amplitude(order + 1) + _ROUND * amplitude(order)
        return np.minimum(amplitude(order), sampled) * (1.0 + _ROUND)


# --------------------------------------------------------------------------- the trajectory


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A validated reference trajectory on [0, tf]. Immutable.

    Positions in rad (m for prismatic joints), velocities in rad/s, accelerations in rad/s^2.
    """

    name: str  # shipped name, or the file's stem
    source: str  # where it was read from (shown in error messages)
    kind: str  # "quintic" | "fourier" | "csv"
    n: int  # number of joints
    tf: float  # duration, s
    description: str
    robot_name: str | None  # the file's `robot` field: which robot it was written for
    breakpoints: np.ndarray  # (M+1,) s: waypoints / CSV samples where pieces join; [0, tf] for fourier
    _curve: Callable[[np.ndarray], Samples] = field(repr=False)

    def sample(self, t: float | ArrayLike) -> Samples:
        """q, qd, qdd at time(s) t (s).

        t a scalar gives three (n,) arrays; t of shape (N,) gives three (N, n) arrays.
        Raises ValueError for a time outside [0, tf].
        """
        ts = np.asarray(t, dtype=float)
        if ts.ndim > 1:
            raise ValueError(f"trajectory {self.name}: t must be a scalar or a 1-D array of times, not shape {ts.shape}")
        flat = np.atleast_1d(ts)
        outside = ~((flat >= 0.0) & (flat <= self.tf))
        if outside.any():
            bad = float(flat[np.argmax(outside)])
            raise ValueError(f"trajectory {self.name}: t = {bad!r} s is outside [0, tf] = [0, {self.tf!r}] s")
        q, qd, qdd = self._curve(flat)
        return (q[0], qd[0], qdd[0]) if ts.ndim == 0 else (q, qd, qdd)

    @property
    def curve(self):
        """The evaluator itself (its segment or harmonic tables), for code that must compute the same numbers."""
        return self._curve

    @cached_property
    def digest(self) -> bytes:
        """A hash of the curve this trajectory follows (its kind, tf and the evaluator's numbers), not of its names."""
        h = hashlib.sha256(f"{self.kind}|{self.n}|{self.tf!r}|{type(self._curve).__name__}".encode())
        for f in fields(self._curve):
            a = np.asarray(getattr(self._curve, f.name), dtype=float)
            h.update(f"|{f.name}{a.shape}".encode())
            h.update(np.ascontiguousarray(a).tobytes())
        return h.digest()

    def sup(self, order: int) -> np.ndarray:
        """(n,) a proved upper bound of max over [0, tf] of |d^order q_j / dt^order| (order 0..4).

        Units rad/s^order (m/s^order for prismatic joints). The maximum-error bounds
        (`generator.search`) take the remainder between their samples from these.
        """
        if order not in (0, 1, 2, 3, 4):
            raise ValueError(f"trajectory {self.name}: sup(order = {order!r}): expected 0, 1, 2, 3 or 4")
        # made once per order (a Fourier curve's takes 20001 samples; the ζ sweep's searches ask 196 times), and
        # a copy returned, so that no caller changes another's
        got = self._sups.get(order)
        if got is None:
            got = self._sups[order] = (self._curve.sup(order, self.tf) if isinstance(self._curve, _Fourier)
                                       else self._curve.sup(order))
        return np.array(got, copy=True)

    @cached_property
    def _sups(self) -> dict[int, np.ndarray]:
        return {}

    def check(self, robot: "Robot") -> None:
        """Raise InputError unless this trajectory fits `robot`: its joint count, and its
        position, velocity and acceleration limits at every one of at least 10^4 points
        (at least one per ms) plus the breakpoints.  The first violation in time is reported."""
        if robot.n != self.n:
            raise InputError(self.source, "joint count", self.n, f"{robot.n}, the joints of robot {robot.name}")
        lim = robot.position_limits
        span = lim[:, 1] - lim[:, 0]
        lo, hi = lim[:, 0] - _SLACK * span, lim[:, 1] + _SLACK * span
        vmax, amax = robot.velocity_limits * (1 + _SLACK), robot.acceleration_limits * (1 + _SLACK)
        count = max(_MIN_POINTS, math.ceil(self.tf / _MAX_STEP) + 1)
        times = np.union1d(np.linspace(0.0, self.tf, count), self.breakpoints)
        for start in range(0, len(times), _CHUNK):
            t = times[start : start + _CHUNK]
            q, qd, qdd = self._curve(t)
            bad = (~(q >= lo) | ~(q <= hi), ~(np.abs(qd) <= vmax), ~(np.abs(qdd) <= amax))  # nan or inf fails too
            rows = np.flatnonzero(np.any(bad[0] | bad[1] | bad[2], axis=1))
            if rows.size:
                r = rows[0]
                for what, b, x in zip(("position", "velocity", "acceleration"), bad, (q, qd, qdd)):
                    if b[r].any():
                        j = int(np.argmax(b[r]))
                        raise self._limit_error(robot, what, j, float(t[r]), float(x[r, j]))

    def _limit_error(self, robot: "Robot", what: str, j: int, t: float, value: float) -> InputError:
        unit = "rad" if robot.revolute[j] else "m"
        where = f"joints[{j + 1}].limits.{what}"
        if what == "position":
            lo, hi = robot.position_limits[j]
            expected = f"within [{lo:.4g}, {hi:.4g}] {unit} ({where})"
        elif what == "velocity":
            expected = f"within +-{robot.velocity_limits[j]:.4g} {unit}/s ({where})"
        else:
            expected = f"within +-{robot.acceleration_limits[j]:.4g} {unit}/s^2 ({where})"
        shown = f"{t:.4f}".rstrip("0").rstrip(".")  # to 0.1 ms: finer than the sampling
        field_ = f"{robot.joint_names[j]} (joints[{j + 1}]) {what} at t = {shown} s"
        return InputError(self.source, field_, value, expected)


# --------------------------------------------------------------------------- loading


def shipped_trajectories() -> list[str]:
    """Names of the trajectories shipped with zetagen."""
    return sorted(p.name[:-5] for p in resources.files(_PACKAGE).iterdir() if p.name.endswith(".toml"))


def default_trajectory(robot_name: str) -> str:
    """The name of the shipped default trajectory of a shipped robot ("<robot>_default")."""
    name = f"{robot_name}_default"
    shipped = shipped_trajectories()
    if name not in shipped:
        have = ", ".join(s[: -len("_default")] for s in shipped if s.endswith("_default"))
        raise InputError(str(robot_name), "robot", robot_name, f"a robot with a shipped default trajectory ({have})")
    return name


def load_trajectory(name_or_path: str | Path, robot: "Robot | None" = None) -> Trajectory:
    """Load a shipped trajectory by name (see `shipped_trajectories()`) or a .toml / .csv file.

    If `robot` is given, also `Trajectory.check(robot)` (joint count and limits).
    Raises `InputError` (one line: file, field, value, expected) on any bad input.
    """
    text = str(name_or_path)
    if text in shipped_trajectories():
        data = (resources.files(_PACKAGE) / f"{text}.toml").read_bytes()
        traj = parse_trajectory(data, f"{text}.toml (shipped)", text, "toml")
    else:
        path = Path(text)
        if path.suffix.lower() not in (".toml", ".csv") or not path.is_file():
            names = ", ".join(shipped_trajectories())
            raise InputError(text, "trajectory", text, f"a path to a .toml or .csv trajectory file or a shipped name ({names})")
        data = validate.read_bytes(path, str(path), "trajectory file")
        traj = parse_trajectory(data, str(path), path.stem, path.suffix.lower()[1:])
    if robot is not None:
        traj.check(robot)
    return traj


def parse_trajectory(data: bytes, source: str, name: str, fmt: str) -> Trajectory:
    """Parse and validate the bytes of a trajectory file; fmt is "toml" or "csv"."""
    text = validate.decode(data, source)
    return _csv(text, source, name) if fmt == "csv" else _toml(text, source, name)


# ---- small typed readers; each names the field it reads


def _number(src: str, value: Any, f: str, positive: bool = False) -> float:
    return validate.number(src, value, f, positive=positive)


def _vector(src: str, value: Any, f: str, size: int, what: str = "numbers") -> np.ndarray:
    return validate.vector(src, value, f, size, what)


def _rows(src: str, value: Any, f: str, rows: int | None, what: str, cols: int | None = None) -> np.ndarray:
    """A list of `rows` lists of `cols` numbers each; None takes the size from the data."""
    if not isinstance(value, list) or not value or (rows is not None and len(value) != rows):
        raise InputError(src, f, value, f"a list of {rows if rows is not None else 'one or more'} {what}")
    first = value[0]
    if cols is None:
        if not isinstance(first, list) or not first:
            raise InputError(src, f"{f}[0]", first, "a non-empty list of numbers")
        cols = len(first)
    return np.array([_vector(src, row, f"{f}[{i}]", cols) for i, row in enumerate(value)])


def _toml(text: str, src: str, name: str) -> Trajectory:
    doc = validate.load_toml(text, src)
    if "kind" not in doc:
        raise InputError(src, "kind", "(missing)", 'this required field: "quintic" or "fourier"')
    kind = doc["kind"]
    if kind not in KINDS:
        raise InputError(src, "kind", kind, '"quintic" or "fourier" (sampled data goes in a .csv file)')
    required = {"quintic": {"waypoints", "durations"}, "fourier": {"q0", "a", "b", "tf"}}[kind]
    allowed = required | {"kind", "robot", "description"} | ({"omega", "period"} if kind == "fourier" else set())
    for key in doc:
        if key not in allowed:
            raise InputError(src, key, doc[key], f"no such field for kind = {kind!r}; allowed: {', '.join(sorted(allowed))}")
    for key in sorted(required):
        if key not in doc:
            raise InputError(src, key, "(missing)", f"this required field of kind = {kind!r}")
    description = doc.get("description", "")
    if not isinstance(description, str):
        raise InputError(src, "description", description, "a string")
    robot = doc.get("robot")
    if robot is not None and (not isinstance(robot, str) or not robot):
        raise InputError(src, "robot", robot, "the name of the robot this trajectory is for")

    if kind == "quintic":
        wp = _rows(src, doc["waypoints"], "waypoints", None, "waypoints, each a list of n joint positions (rad or m)")
        if len(wp) < 2:
            raise InputError(src, "waypoints", doc["waypoints"], "at least 2 waypoints")
        what = f"durations (s), one per segment between the {len(wp)} waypoints"
        dur = _vector(src, doc["durations"], "durations", len(wp) - 1, what)
        for i, d in enumerate(dur):
            validate.step(src, float(d), f"durations[{i}]", "a duration")
        knots = np.concatenate([[0.0], np.cumsum(dur)])
        limits.check_samples(float(knots[-1]), _MAX_STEP, src, "durations", f"{float(knots[-1]):g} s in all", _CHECKED)
        zero = np.zeros_like(wp)
        with np.errstate(all="ignore"):  # an overflow is the error _finite raises
            curve: Callable[[np.ndarray], Samples] = _Hermite.build(knots, wp, zero, zero)
        n, tf, breaks = wp.shape[1], float(knots[-1]), knots
    else:
        if ("omega" in doc) == ("period" in doc):
            shown = [doc["omega"], doc["period"]] if "omega" in doc else "(missing)"
            raise InputError(src, "omega/period", shown, "exactly one of omega (base angular frequency, rad/s) or period (s)")
        if "omega" in doc:
            omega = _number(src, doc["omega"], "omega", positive=True)
        else:
            omega = 2 * math.pi / validate.step(src, doc["period"], "period", "a period")
        q0 = doc["q0"]
        if not isinstance(q0, list) or not q0:
            raise InputError(src, "q0", q0, "a non-empty list of n joint offsets (rad or m)")
        n = len(q0)
        q0v = _vector(src, q0, "q0", n)
        a = _rows(src, doc["a"], "a", n, "rows (one per joint) of K harmonic coefficients (rad/s)")
        b = _rows(src, doc["b"], "b", n, "rows (one per joint) of K harmonic coefficients (rad/s)", a.shape[1])
        if a.shape[1] > _MAX_HARMONICS:
            raise InputError(src, "a[0]", f"{a.shape[1]} harmonics", f"at most {_MAX_HARMONICS} harmonics per joint")
        # the limit check samples every 1 ms: the highest harmonic must have two samples per period
        nyquist = math.pi / _MAX_STEP
        if not omega * a.shape[1] <= nyquist:
            field_ = "omega" if "omega" in doc else "period"
            raise InputError(src, field_, doc[field_], f"a highest harmonic omega K = {omega * a.shape[1]:.4g} rad/s at most "
                             f"{nyquist:.4g} rad/s (the limit check samples every {_MAX_STEP * 1e3:g} ms, K = {a.shape[1]})")
        tf = validate.step(src, doc["tf"], "tf", "a duration")
        limits.check_samples(tf, _MAX_STEP, src, "tf", doc["tf"], _CHECKED)
        curve, breaks = _Fourier(omega, _frozen(q0v), _frozen(a), _frozen(b)), np.array([0.0, tf])
    _finite(curve, src, "waypoints" if kind == "quintic" else "a")
    return Trajectory(name, src, kind, n, tf, description, robot, _frozen(breaks), curve)


def _finite(curve, src: str, field_: str) -> None:
    """Raise unless q, qd and qdd stay finite doubles everywhere (finite inputs can overflow: 1e300 rad in 1 s)."""
    with np.errstate(all="ignore"):
        if isinstance(curve, _Fourier):
            w = curve.omega * np.arange(1, curve.a.shape[1] + 1)
            R = np.hypot(curve.a, curve.b)
            sups = [(R * w ** (r - 1.0)).sum(axis=1) + (np.abs(curve.q0) if r == 0 else 0.0) for r in (0, 1, 2)]
        else:
            sups = [curve.sup(r) for r in (0, 1, 2)] if np.all(np.isfinite(curve.coef)) else [np.array([np.inf])]
    if not all(np.all(np.isfinite(x)) for x in sups):
        raise InputError(src, field_, "(values that overflow)", "a trajectory whose q, qd and qdd are finite doubles")


def _csv(text: str, src: str, name: str) -> Trajectory:
    lines = text.splitlines()
    head = lines[0].strip() if lines else ""
    cells = head.split(",")
    n = max(1, (len(cells) - 1) // 3)
    cols = ["t"] + [f"{p}{j}" for p in ("q", "qd", "qdd") for j in range(1, n + 1)]
    if cells != cols:
        want = ",".join(cols) if (len(cells) - 1) % 3 == 0 else "t,q1,..,qn,qd1,..,qdn,qdd1,..,qddn"
        raise InputError(src, "header (line 1)", head, f"exactly {want}")
    rows, where = [], []
    for k, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue  # blank lines are ignored
        parts = line.split(",")
        if len(parts) != len(cols):
            raise InputError(src, f"line {k}", line.strip(), f"{len(cols)} comma-separated numbers ({','.join(cols)})")
        row = []
        for col, cell in zip(cols, parts):
            try:
                x = float(cell)
            except ValueError:
                raise InputError(src, f"line {k}, {col}", cell.strip(), "a number") from None
            row.append(validate.number(src, x, f"line {k}, {col}"))
        rows.append(row)
        where.append(k)
    if len(rows) < 2:
        raise InputError(src, "samples", len(rows), "at least 2 sample rows after the header")
    data = np.array(rows)
    t = data[:, 0]
    if t[0] != 0.0:
        raise InputError(src, f"line {where[0]}, t", float(t[0]), "0 (the first sample is at t = 0 s)")
    for i in range(1, len(t)):
        if not t[i] - t[i - 1] >= validate.MIN_STEP:  # a subnormal step gives qdd / h^2 = inf, then nan
            raise InputError(src, f"line {where[i]}, t", float(t[i]),
                             f"a time at least {validate.MIN_STEP:g} s after {float(t[i - 1])!r} s (strictly increasing)")
    limits.check_samples(float(t[-1]), _MAX_STEP, src, f"line {where[-1]}, t", float(t[-1]), _CHECKED)
    q, qd, qdd = data[:, 1 : 1 + n], data[:, 1 + n : 1 + 2 * n], data[:, 1 + 2 * n :]
    with np.errstate(all="ignore"):  # an overflow is the error _finite raises
        curve = _Hermite.build(t, q, qd, qdd)
    _finite(curve, src, "samples")
    return Trajectory(name, src, "csv", n, float(t[-1]), "", None, _frozen(t), curve)
