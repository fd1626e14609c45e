"""The validators every reader shares: robot TOML, URDF, trajectories (TOML and CSV), gains, the command line.

Each takes the `source` (the file, or "command line") and the `field` it reads and raises
`InputError` (one line: file, field, value, expected) on anything else than what it promises,
so that the same value is judged the same way whichever file it came from:

* a number is an int or a float, never a string or a boolean (TOML's `true` is not 1), finite
  (no nan or inf), and an int must fit a double (a 401-digit mass is not 1e400);
* a time step is such a number and at least `MIN_STEP` (no subnormal or sub-nanosecond steps,
  whose reciprocal squares overflow to inf in the splines' second derivatives);
* a TOML document is UTF-8 text, parses, and nests at most `MAX_DEPTH` arrays or tables deep
  (tomllib, repr and numpy recurse once per level; Python's stack does not go much deeper).
"""
from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError

__all__ = ["MIN_STEP", "MAX_DEPTH", "number", "step", "vector", "square", "read_bytes", "decode", "load_toml"]

MIN_STEP = 1e-9  # s: the shortest time step or duration read (1 GHz; any controller samples far slower)
MAX_DEPTH = 32  # arrays/tables in arrays/tables: the formats need 3; Python's recursion limit is ~1000 frames


def number(source: str, value: Any, field: str, *, low: float | None = None, high: float | None = None,
           positive: bool = False, nonnegative: bool = False, expected: str | None = None) -> float:
    """`value` as a finite float; optionally > 0, >= 0, or in [low, high]. `expected` overrides the range wording."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputError(source, field, value, expected or "a number")
    try:
        x = float(value)
    except OverflowError:  # an int beyond the double range: 1e400 is not a number we can compute with
        raise InputError(source, field, value, f"a number of magnitude below {np.finfo(float).max:.3g}") from None
    if not math.isfinite(x):
        raise InputError(source, field, value, expected or "a finite number")
    if positive and not x > 0:
        raise InputError(source, field, value, expected or "a positive number")
    if nonnegative and not x >= 0:
        raise InputError(source, field, value, expected or "a number >= 0")
    if (low is not None and x < low) or (high is not None and x > high):
        raise InputError(source, field, value, expected or f"a number in [{low:g}, {high:g}]")
    return x


def step(source: str, value: Any, field: str, what: str = "a time step") -> float:
    """A positive duration in s of at least MIN_STEP (see the module docstring)."""
    return number(source, value, field, low=MIN_STEP, expected=f"{what} of at least {MIN_STEP:g} s")


def vector(source: str, value: Any, field: str, size: int | None = None, what: str = "numbers", **rules) -> np.ndarray:
    """A list of `size` numbers (any non-empty length if None), each checked by `number(**rules)` as field[k]."""
    if not isinstance(value, list) or (size is not None and len(value) != size) or (size is None and not value):
        raise InputError(source, field, value, f"a list of {size if size is not None else 'one or more'} {what}")
    return np.array([number(source, v, f"{field}[{k}]", **rules) for k, v in enumerate(value)], dtype=float)


def square(source: str, value: Any, field: str, n: int) -> np.ndarray:
    """An (n, n) matrix: a number (times I), a list of n numbers (the diagonal) or n rows of n numbers."""
    shape = f"a number, {n} diagonal entries or {n} rows of {n} numbers"
    if not isinstance(value, list):
        return number(source, value, field, expected=shape) * np.eye(n)
    if len(value) == n and not any(isinstance(v, list) for v in value):
        return np.diag(vector(source, value, field, n, expected=shape))
    if len(value) != n or not all(isinstance(r, list) for r in value):
        raise InputError(source, field, value, shape)
    return np.array([vector(source, r, f"{field}[{k}]", n, expected=shape) for k, r in enumerate(value)])


def read_bytes(path: str | Path, source: str, what: str) -> bytes:
    """The bytes of a file; a missing, unreadable or directory path is an InputError naming it."""
    try:
        return Path(path).read_bytes()
    except OSError as e:
        raise InputError(source, "(file)", str(path), f"a readable {what} ({e.strerror or type(e).__name__})") from None


def decode(data: bytes, source: str) -> str:
    """UTF-8 text (a byte-order mark is dropped)."""
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise InputError(source, "(file)", f"byte {e.start}", "UTF-8 text") from None


def load_toml(data: bytes | str, source: str) -> dict:
    """A TOML document as a dict, nesting at most MAX_DEPTH deep (see the module docstring)."""
    text = decode(data, source) if isinstance(data, bytes) else data
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError(source, "(syntax)", str(e), "valid TOML") from None
    except RecursionError:
        raise InputError(source, "(syntax)", "(arrays or tables nested too deeply)", f"at most {MAX_DEPTH} levels") from None
    except ValueError as e:  # Python's int-string limit: an integer of more than 4300 digits
        raise InputError(source, "(syntax)", str(e).split(";")[0], "numbers of at most 4300 digits") from None
    _depth(doc, source)
    return doc


def _depth(doc: Any, source: str) -> None:
    """Raise unless `doc` nests at most MAX_DEPTH lists/dicts deep (iteratively: no recursion to exhaust)."""
    stack = [(doc, 0, "")]
    while stack:
        node, depth, where = stack.pop()
        if depth > MAX_DEPTH:
            raise InputError(source, where or "(document)", "(nested too deeply)", f"at most {MAX_DEPTH} levels of arrays or tables")
        if isinstance(node, dict):
            stack.extend((v, depth + 1, f"{where}.{k}" if where else str(k)) for k, v in node.items())
        elif isinstance(node, list):
            stack.extend((v, depth + 1, f"{where}[{i}]") for i, v in enumerate(node))
