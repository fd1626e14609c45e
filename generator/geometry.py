"""Homogeneous transforms for the constant part of a joint (numpy, 4x4), computed exactly.

A joint's constant transform (DH or modified-DH alpha, a, d, theta; a placement's
xyz and rpy) is built in SymPy: an angle within `SNAP` of a multiple of pi/2 is
that multiple exactly (k pi/2), so its cosine and sine are the integers 0 and
+-1, not cos(pi/2) = 6.1e-17 in floating point; every other number is the exact
decimal its double prints as (what the file wrote). The products are exact
rational arithmetic, rounded once to the nearest double at the end. A rotation made only of such angles is then a
signed permutation with entries exactly 0 and +-1, and a product with it moves
each translation component unchanged, so the symbolic model built on these
constants (`dynamics`, `recursive`) holds exact zeros and ones, and CasADi's
simplification drops the multiplications by them instead of emitting 6.1e-17 * x.

SymPy runs only here, when a robot is read (a few 4x4 products per joint); the
model's evaluations never see it.
"""
from __future__ import annotations

import math

import numpy as np

# rad: an angle this close to a multiple of pi/2 is that multiple (docs/robot-format.md, "Exact angles"). It catches
# every printing of 90 deg with 10 or more significant digits (1.570796327 is 2.1e-10 away, the UR description's
# 1.57079632679 4.9e-12, pi/2 in double 6e-17, degrees converted) and moves the frame by at most 1e-9 rad (1 nm at
# 1 m, four orders below any arm's repeatability). A calibrated or designed angle is not that close to 90 deg by
# accident: calibration resolves some 1e-5 rad. Shorter printings (1.5708, 3.7e-6 away) say a different angle and
# are kept as written.
SNAP = 1e-9


def _sympy():
    import sympy  # here, not at the top: its import costs about a second, and only reading a robot needs it

    return sympy


def snap_angle(a: float) -> tuple[int, bool]:
    """(k, True) if angle a (rad) is within SNAP of k pi/2, else (0, False)."""
    k = round(a / (math.pi / 2))
    return (k, True) if abs(a - k * (math.pi / 2)) <= SNAP else (0, False)


def _exact(x: float):
    """The double x as the decimal it prints as (its shortest round-trip digits, what a file writes), as an exact
    SymPy rational: 0.3 - 0.1 - 0.2 is then 0, where the doubles' own values leave 2.8e-17. It rounds back to x.
    A non-finite x (an overflowed product upstream) stays non-finite, for the caller's check to name it."""
    sp = _sympy()
    x = float(x)
    if not math.isfinite(x):
        return sp.nan if math.isnan(x) else (sp.oo if x > 0 else -sp.oo)
    return sp.Rational(repr(x))


def _cos_sin(a: float):
    """cos a and sin a as SymPy numbers: exactly 0 / +-1 at a snapped multiple of pi/2, else libm's doubles."""
    sp = _sympy()
    k, snapped = snap_angle(a)
    if snapped:
        angle = sp.Rational(k, 2) * sp.pi
        return sp.cos(angle), sp.sin(angle)  # SymPy evaluates these to the integers 0, 1, -1
    return _exact(math.cos(a)), _exact(math.sin(a))


def _rx(a: float):
    sp = _sympy()
    c, s = _cos_sin(a)
    return sp.Matrix([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a: float):
    sp = _sympy()
    c, s = _cos_sin(a)
    return sp.Matrix([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a: float):
    sp = _sympy()
    c, s = _cos_sin(a)
    return sp.Matrix([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _homogeneous(rotation=None, translation=None):
    """4x4 SymPy transform from a SymPy (3, 3) rotation and a (3,) translation of doubles."""
    sp = _sympy()
    t = sp.eye(4)
    if rotation is not None:
        t[:3, :3] = rotation
    if translation is not None:
        for i, x in enumerate(translation):
            t[i, 3] = _exact(x)
    return t


def _of(m: np.ndarray):
    """A numpy matrix as SymPy, each double as its decimal (`_exact`)."""
    return _sympy().Matrix([[_exact(x) for x in row] for row in np.asarray(m, dtype=float)])


def _numeric(m) -> np.ndarray:
    """A SymPy matrix of exact numbers rounded once to the nearest doubles."""
    return np.array([[float(x) for x in row] for row in m.tolist()], dtype=float)


def exact(m: np.ndarray):
    """A numpy matrix (r, c) or vector (r,) as a SymPy Matrix of exact rationals, each the decimal its double
    prints as (a vector as a column), for exact arithmetic on constants (`recursive.base_bodies`); `rounded`
    goes back, to the same doubles if nothing was computed."""
    m = np.asarray(m, dtype=float)
    return _of(m.reshape(-1, 1) if m.ndim == 1 else m)


def rounded(m) -> np.ndarray:
    """A SymPy Matrix of exact numbers (`exact`) as doubles, each rounded once to the nearest."""
    return _numeric(m)


def rot_x(a: float) -> np.ndarray:
    """(3, 3) rotation by a rad about x (exact at multiples of pi/2)."""
    return _numeric(_rx(a))


def rot_y(a: float) -> np.ndarray:
    """(3, 3) rotation by a rad about y (exact at multiples of pi/2)."""
    return _numeric(_ry(a))


def rot_z(a: float) -> np.ndarray:
    """(3, 3) rotation by a rad about z (exact at multiples of pi/2)."""
    return _numeric(_rz(a))


def transform(rotation: np.ndarray | None = None, translation=None) -> np.ndarray:
    """4x4 homogeneous transform from a (3,3) rotation and a (3,) translation (m)."""
    t = np.eye(4)
    if rotation is not None:
        t[:3, :3] = rotation
    if translation is not None:
        t[:3, 3] = translation
    return t


def compose(*transforms: np.ndarray) -> np.ndarray:
    """The product of (4, 4) transforms, each entry taken as the decimal it prints as, rounded once: a fixed
    joint's 0.3 m and the next ones' -0.1 m and -0.2 m give -2.8e-17 in floating point, exactly 0 here."""
    sp = _sympy()
    out = sp.eye(4)
    for t in transforms:
        out = out * _of(t)
    return _numeric(out)


def inverse(t: np.ndarray) -> np.ndarray:
    """(4, 4) inverse of a rigid transform, [R^T, -R^T p]: exact for the signed permutations of snapped angles
    (a general LU inverse may leave rounding residues)."""
    r, p = np.asarray(t[:3, :3], dtype=float), np.asarray(t[:3, 3], dtype=float)
    return _numeric(_homogeneous(_of(r).T, None) * _homogeneous(None, -p))


def rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """(3, 3) URDF convention: fixed-axis roll about x, then pitch about y, then yaw about z (rad)."""
    return _numeric(_rz(yaw) * _ry(pitch) * _rx(roll))


def placement(xyz, roll: float, pitch: float, yaw: float) -> np.ndarray:
    """(4, 4) URDF origin: translation xyz (m) and rotation rpy (rad), in one exact product."""
    return _numeric(_homogeneous(_rz(yaw) * _ry(pitch) * _rx(roll), xyz))


def dh_standard(a: float, alpha: float, d: float, theta: float) -> np.ndarray:
    """Rz(theta) Tz(d) Tx(a) Rx(alpha): frame i in frame i-1 (Denavit-Hartenberg); lengths m, angles rad."""
    return _numeric(_homogeneous(_rz(theta)) * _homogeneous(None, [a, 0.0, d]) * _homogeneous(_rx(alpha)))


def dh_modified(a: float, alpha: float, d: float, theta: float) -> np.ndarray:
    """Rx(alpha) Tx(a) Rz(theta) Tz(d): frame i in frame i-1 (Craig's modified DH); lengths m, angles rad."""
    return _numeric(_homogeneous(_rx(alpha), [a, 0.0, 0.0]) * _homogeneous(_rz(theta), [0.0, 0.0, d]))


def unit_axis(axis: np.ndarray) -> np.ndarray:
    """(3,) the direction of a nonzero axis, with components that tilt it by at most SNAP rad from the others' plane
    set to exactly 0 first: [1e-12, 0, 1] is z, whose unit vector is then exactly [0, 0, 1]."""
    axis = np.asarray(axis, dtype=float)
    big = np.abs(axis).max()
    unit = axis / big  # scaled first: |[1e300, 1e300, 0]| overflows to inf
    unit = np.where(np.abs(unit) <= SNAP, 0.0, unit)  # |c| / |axis| <= SNAP is a tilt of at most SNAP rad
    return unit / np.linalg.norm(unit)
