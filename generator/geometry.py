"""Homogeneous transforms for the constant part of a joint (numpy, 4x4)."""
from __future__ import annotations

import numpy as np


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def transform(rotation: np.ndarray | None = None, translation=None) -> np.ndarray:
    """4x4 homogeneous transform from a (3,3) rotation and a (3,) translation."""
    t = np.eye(4)
    if rotation is not None:
        t[:3, :3] = rotation
    if translation is not None:
        t[:3, 3] = translation
    return t


def rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF convention: fixed-axis roll about x, then pitch about y, then yaw about z."""
    return rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)


def dh_standard(a: float, alpha: float, d: float, theta: float) -> np.ndarray:
    """Rz(theta) Tz(d) Tx(a) Rx(alpha): frame i in frame i-1 (Denavit-Hartenberg)."""
    return transform(rot_z(theta)) @ transform(None, [a, 0.0, d]) @ transform(rot_x(alpha))


def dh_modified(a: float, alpha: float, d: float, theta: float) -> np.ndarray:
    """Rx(alpha) Tx(a) Rz(theta) Tz(d): frame i in frame i-1 (Craig's modified DH)."""
    return transform(rot_x(alpha), [a, 0.0, 0.0]) @ transform(rot_z(theta), [0.0, 0.0, d])
