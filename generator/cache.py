"""On-disk cache of basis decompositions, keyed by the robot file's hash and the generator version.

The cache lives in $ZETAGEN_CACHE_DIR, else $XDG_CACHE_HOME/zetagen, else
~/.cache/zetagen. A file that cannot be read is ignored (and rebuilt); a
write goes to a temporary file first, so an interrupted run leaves nothing
half-written.
"""
from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

import numpy as np

from . import __version__
from .basis import Decomposition, Term
from .robot import Robot

FORMAT = 2  # bump when the stored layout or the decomposition's meaning changes


def directory() -> Path:
    env = os.environ.get("ZETAGEN_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "zetagen"


def _code_digest() -> str:
    # The modules the decomposition depends on: an edited checkout never reads a stale cache.
    h = hashlib.sha256()
    for name in ("robot.py", "geometry.py", "dynamics.py", "basis.py"):
        h.update((Path(__file__).parent / name).read_bytes())
    return h.hexdigest()


def key(robot: Robot) -> str:
    """sha256 of the robot file, the generator version (and its code) and the cache format."""
    return hashlib.sha256(f"{robot.digest}|{__version__}|{_code_digest()}|{FORMAT}".encode()).hexdigest()[:32]


def path(robot: Robot) -> Path:
    return directory() / f"{robot.name}-{key(robot)}.npz"


def load(robot: Robot) -> Decomposition | None:
    p = path(robot)
    if not p.is_file():
        return None
    try:
        with np.load(p, allow_pickle=False) as z:
            terms = tuple(
                Term(tuple(int(x) for x in pw), tuple(int(x) for x in fr), str(tr))
                for pw, fr, tr in zip(z["powers"], z["freq"], z["trig"])
            )
            kinds = [str(k) for k in z["kinds"]]
            idx = z["index"]
            indices = tuple((k, tuple(int(x) for x in row[: {"d": 2, "h": 3, "g": 1}[k]])) for k, row in zip(kinds, idx))
            return Decomposition(
                terms=terms,
                coefficients=tuple(str(c) for c in z["coefficients"]),
                indices=indices,
                K=z["K"],
                K_last=z["K_last"],
            )
    except (OSError, KeyError, ValueError):
        return None


def store(robot: Robot, dec: Decomposition) -> None:
    target = path(robot)
    tmp = None
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        index = np.full((len(dec.indices), 3), -1, dtype=np.int64)
        for row, (_, ijk) in enumerate(dec.indices):
            index[row, : len(ijk)] = ijk
        fd, tmp = tempfile.mkstemp(dir=target.parent, suffix=".tmp")
        with os.fdopen(fd, "wb") as fh:
            np.savez(
                fh,
                powers=np.array([t.powers for t in dec.terms], dtype=np.int64),
                freq=np.array([t.freq for t in dec.terms], dtype=np.int64),
                trig=np.array([t.trig for t in dec.terms]),
                coefficients=np.array(dec.coefficients),
                kinds=np.array([k for k, _ in dec.indices]),
                index=index,
                K=dec.K,
                K_last=dec.K_last,
            )
        os.replace(tmp, target)
    except OSError:
        # A read-only or full disk only costs the next run its warm start.
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
