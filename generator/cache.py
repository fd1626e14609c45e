"""On-disk cache of basis decompositions; an entry is used only if its key and its own checksum match.

The cache lives in $ZETAGEN_CACHE_DIR, else $XDG_CACHE_HOME/zetagen, else
~/.cache/zetagen. An entry is one .npz file named by the robot and `key(robot)`,
a hash of everything the decomposition depends on: the robot file's bytes and
the Robot's values, zetagen's version, the source of every module the build
runs through (`sources()`, found by following the imports of generator/model.py),
the numpy and CasADi versions and the cache's format. The file carries that key
and a sha256 over its own arrays (names, dtypes, shapes and bytes), and `load`
checks both, and the arrays' layout against the robot, before using it. An entry
that is missing arrays, damaged, stale, of the wrong layout or unreadable is
reported on one line to stderr and not used; the caller rebuilds it and `store`
replaces the file atomically. A checksum catches damage, not a deliberate edit
(whoever changes K can recompute it): `zetagen verify` therefore builds its
model afresh and only compares the entry with it (`compare`).

Writes go to a temporary file in the same directory and are renamed over the
entry, so an interrupted run leaves nothing half-written, and any number of
processes may build and store the same entry at once: each rename is atomic and
every writer writes the same valid file.
"""
from __future__ import annotations

import ast
import dataclasses
import functools
import hashlib
import os
import shutil
import stat
import sys
import tempfile
import time
from pathlib import Path
from typing import Iterator

import casadi
import numpy as np

from .version import __version__
from .basis import Decomposition, Term
from .robot import Robot

FORMAT = 3  # bump when the stored layout or the decomposition's meaning changes
ARRAYS = ("powers", "freq", "trig", "coefficients", "kinds", "index", "K", "K_last")  # the decomposition, in file order
ROOT = "model.py"  # ExactModel builds the decomposition (and decides its inputs); its imports reach the rest
_ARITY = {"d": 2, "h": 3, "g": 1}  # indices per coefficient kind: d_ij, h_ijk, g_i
ABANDONED = 3600.0  # s; writing the largest entry (the Panda's, 45 MB) takes seconds
_KIND = {"i": "integers", "U": "strings", "f": "float64"}  # numpy dtype kinds, as _layout's messages say them


def directory() -> Path:
    env = os.environ.get("ZETAGEN_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "zetagen"


def _module_file(package: Path, dotted: str) -> str | None:
    """The file (relative to the package) of generator module `dotted` ("basis", "control.factory"), or None."""
    base = package.joinpath(*dotted.split("."))
    for f in (base.with_suffix(".py"), base / "__init__.py"):
        if f.is_file():
            return f.relative_to(package).as_posix()
    return None


def _imports(name: str, package: Path) -> set[str]:
    """The generator modules (files relative to the package) that module file `name` imports, at its top or
    inside a function (robot.py imports urdf.py lazily). A bare `from . import name` of the package itself names
    no module and is left out: following __init__.py would pull in the whole package."""
    here = Path(name).parent.parts  # the package the module is in, for its relative imports
    out = set()
    for node in _statements(ast.parse((package / name).read_bytes()).body):
        if isinstance(node, ast.ImportFrom) and node.level:
            parts = list(here[: len(here) - (node.level - 1)] if node.level > 1 else here)
            if node.module:
                parts += node.module.split(".")
                found = _module_file(package, ".".join(parts))
                candidates = [found] + [_module_file(package, ".".join(parts + [a.name])) for a in node.names]
            else:
                candidates = [_module_file(package, ".".join(parts + [a.name])) for a in node.names]
            out.update(c for c in candidates if c and c != "__init__.py")
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            if isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            else:
                mods = [node.module or ""] + [f"{node.module}.{a.name}" for a in node.names]
            for mod in mods:
                if mod.split(".")[0] == "generator":
                    found = _module_file(package, ".".join(mod.split(".")[1:]))
                    if found and found != "__init__.py":
                        out.add(found)
    return out


def _statements(body: list) -> "Iterator[ast.stmt]":
    """Every statement of a module, nested ones (in functions, classes, if/try/with/loops/match) included.

    An import is a statement, and no expression holds one, so this finds what ast.walk finds while visiting
    only the statements: a fifth of a module's nodes, and the walk was most of the code digest's time, which
    every process that reads the cache pays once."""
    for node in body:
        yield node
        for field in ("body", "orelse", "finalbody", "handlers", "cases"):
            inner = getattr(node, field, None)
            if isinstance(inner, list):
                yield from _statements(inner)


@functools.cache
def sources() -> tuple[str, ...]:
    """The generator modules the decomposition's build can run: model.py and all it imports, transitively."""
    package = Path(__file__).parent
    seen, todo = set(), [ROOT]
    while todo:
        name = todo.pop()
        if name not in seen:
            seen.add(name)
            todo.extend(_imports(name, package) - seen)
    return tuple(sorted(seen))


@functools.cache
def _code_digest() -> str:
    # An edited checkout never reads an entry an older version of its code wrote.
    h = hashlib.sha256()
    for name in sources():
        h.update(name.encode() + b"\0" + (Path(__file__).parent / name).read_bytes() + b"\0")
    return h.hexdigest()


def _content(value: object, h: "hashlib._Hash") -> None:
    """Feed a canonical serialisation of a Robot's field values to h: dataclasses field by field, arrays by dtype,
    shape and bytes, floats to the bit."""
    if dataclasses.is_dataclass(value):
        h.update(f"<{type(value).__name__}>".encode())
        for f in dataclasses.fields(value):
            if f.name != "source":  # where the file was read from, not what it says
                h.update(f.name.encode() + b"=")
                _content(getattr(value, f.name), h)
    elif isinstance(value, np.ndarray):
        a = np.ascontiguousarray(value)
        h.update(f"[{a.dtype.str}{a.shape}]".encode() + a.tobytes())
    elif isinstance(value, (tuple, list)):
        h.update(f"({len(value)}".encode())
        for v in value:
            _content(v, h)
        h.update(b")")
    elif isinstance(value, float):
        h.update(value.hex().encode() + b";")
    else:
        h.update(f"{type(value).__name__}:{value!r};".encode())


def key(robot: Robot) -> str:
    """sha256 (first 32 hex digits) of the robot file and of the Robot parsed from it (so that a Robot changed in
    memory with dataclasses.replace, which keeps the file's digest, gets a key of its own), zetagen's version, its
    code, numpy's and CasADi's versions (the transforms' rounding is theirs) and the cache format."""
    h = hashlib.sha256()
    _content(robot, h)
    parts = [robot.digest, h.hexdigest(), __version__, _code_digest(), np.__version__, casadi.__version__, str(FORMAT)]
    return hashlib.sha256("|".join(parts).encode()).hexdigest()[:32]


def path(robot: Robot) -> Path:
    return directory() / f"{robot.name}-{key(robot)}.npz"


def checksum(arrays: dict[str, np.ndarray], entry_key: str) -> str:
    """sha256 over the key and each array of ARRAYS: name, dtype, shape and bytes (C order)."""
    h = hashlib.sha256(entry_key.encode())
    for name in ARRAYS:
        a = np.ascontiguousarray(arrays[name])
        h.update(f"|{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def fingerprint(dec: Decomposition, n: int) -> str:
    """sha256 of an n-joint decomposition's arrays alone (no key): equal for equal decompositions whatever
    built them. report.json records it, and `verify` compares it with a fresh build's."""
    return checksum(arrays(dec, n), "")


def arrays(dec: Decomposition, n: int) -> dict[str, np.ndarray]:
    """The decomposition of an n-joint arm as the named arrays of ARRAYS (what an entry stores): powers and freq
    (p, n) int64, trig (p,), coefficients and kinds (r,) str, index (r, 3) int64 padded with -1, K and K_last (r, p)."""
    index = np.full((len(dec.indices), 3), -1, dtype=np.int64)
    for row, (_, ijk) in enumerate(dec.indices):
        index[row, : len(ijk)] = ijk
    return {
        "powers": np.array([t.powers for t in dec.terms], dtype=np.int64).reshape(len(dec.terms), n),
        "freq": np.array([t.freq for t in dec.terms], dtype=np.int64).reshape(len(dec.terms), n),
        "trig": np.array([t.trig for t in dec.terms], dtype=str),
        "coefficients": np.array(dec.coefficients, dtype=str),
        "kinds": np.array([k for k, _ in dec.indices], dtype=str),
        "index": index,
        "K": np.asarray(dec.K, dtype=np.float64),
        "K_last": np.asarray(dec.K_last, dtype=np.float64),
    }


def _report(p: Path, what: str) -> None:
    # One line whatever the exception said: a zip error's message may span several.
    what = " ".join(what.split())
    print(f"zetagen: cache entry {p}: {what[:300]}; not used, rebuilding it", file=sys.stderr)


def _layout(z: dict[str, np.ndarray], n: int) -> str | None:
    """What is wrong with the arrays' dtypes, shapes and values for an n-joint decomposition, or None."""
    p = z["powers"].shape[0] if z["powers"].ndim == 2 else -1
    r = z["coefficients"].shape[0] if z["coefficients"].ndim == 1 else -1
    want = {"powers": ("i", (p, n)), "freq": ("i", (p, n)), "trig": ("U", (p,)), "coefficients": ("U", (r,)),
            "kinds": ("U", (r,)), "index": ("i", (r, 3)), "K": ("f", (r, p)), "K_last": ("f", (r, p))}
    for name, (kind, shape) in want.items():
        a = z[name]
        if a.dtype.kind != kind or a.shape != shape or (kind == "f" and a.dtype != np.float64):
            return f"array {name} is {a.dtype.name} {a.shape}; expected {_KIND[kind]} {shape}"
    if not set(z["trig"].tolist()) <= {"cos", "sin"} or not set(z["kinds"].tolist()) <= set(_ARITY):
        return "trig or kinds holds a value other than cos/sin or d/h/g"
    for name in ("K", "K_last"):
        if not np.all(np.isfinite(z[name])):
            return f"array {name} has a value that is not finite"
    for kind, row in zip(z["kinds"].tolist(), z["index"]):
        if np.any(row[: _ARITY[kind]] < 0) or np.any(row[: _ARITY[kind]] >= n) or np.any(row[_ARITY[kind]:] != -1):
            return f"index row {row.tolist()} is not a valid {kind} index for {n} joints"
    return None


def _read(p: Path) -> dict[str, np.ndarray]:
    with np.load(p, allow_pickle=False) as z:
        return {name: z[name] for name in z.files}


def _entry(robot: Robot) -> tuple[Decomposition | None, str | None]:
    """(the cached decomposition, None), (None, None) when there is no entry, or (None, what is wrong with it)."""
    p = path(robot)
    try:
        mode = os.stat(p).st_mode
    except FileNotFoundError:
        return None, None  # a miss, not a fault
    except OSError as e:
        return None, f"cannot be examined ({type(e).__name__}: {e})"
    if not stat.S_ISREG(mode):
        return None, "is a directory, not a file" if stat.S_ISDIR(mode) else "is not a regular file"
    try:
        z = _read(p)
    # Any failure to read means the entry is not usable, and a cache is never worth a crash. Flipping each bit 0
    # and truncating at each byte of a bartoszewicz3 entry raised BadZipFile, EOFError, ValueError, OSError,
    # RuntimeError (a flipped "encrypted" flag) and NotImplementedError (a flipped compression method).
    except Exception as e:  # noqa: BLE001
        return None, f"unreadable ({type(e).__name__}: {e})"
    k = key(robot)
    missing = [name for name in (*ARRAYS, "key", "checksum") if name not in z]
    if missing:
        return None, f"missing array(s) {', '.join(missing)}"
    stored_key = str(z["key"]) if z["key"].dtype.kind == "U" and z["key"].shape == () else None
    if stored_key != k:
        return None, f"stale: written for key {stored_key}, expected {k}"
    if z["checksum"].dtype.kind != "U" or z["checksum"].shape != () or str(z["checksum"]) != checksum(z, k):
        return None, "checksum mismatch: its arrays are not what was written"
    problem = _layout(z, robot.n)
    if problem:
        return None, problem
    terms = tuple(Term(tuple(int(x) for x in pw), tuple(int(x) for x in fr), str(tr))
                  for pw, fr, tr in zip(z["powers"], z["freq"], z["trig"]))
    kinds = [str(kind) for kind in z["kinds"]]
    indices = tuple((kind, tuple(int(x) for x in row[: _ARITY[kind]])) for kind, row in zip(kinds, z["index"]))
    dec = Decomposition(terms=terms, coefficients=tuple(str(c) for c in z["coefficients"]), indices=indices, K=z["K"], K_last=z["K_last"])
    return dec, None


def load(robot: Robot) -> Decomposition | None:
    """The cached decomposition of `robot`, or None when there is none or it cannot be trusted (then one line on
    stderr says which file and why; the caller rebuilds it and `store` replaces the file)."""
    dec, problem = _entry(robot)
    if problem:
        _report(path(robot), problem)
    return dec


def _clear_directory(target: Path) -> None:
    """Move a directory standing where an entry belongs out of the way (atomically) and delete it."""
    aside = Path(tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name}.", suffix=".old"))
    try:
        os.replace(target, aside / "dir")
    except FileNotFoundError:
        pass  # another writer moved it first
    shutil.rmtree(aside, ignore_errors=True)


def _sweep(d: Path) -> None:
    """Delete what writers that died (killed between creating and renaming) left in the cache: their temporary
    files and directories moved aside, once older than ABANDONED, which no live writer's can be."""
    now = time.time()
    for q in [*d.glob(".*.npz.*.tmp"), *d.glob(".*.npz.*.old")]:
        try:
            if now - q.lstat().st_mtime > ABANDONED:
                shutil.rmtree(q) if q.is_dir() and not q.is_symlink() else q.unlink()
        except OSError:
            pass  # another writer's sweep got there first, or the directory is read-only


def store(robot: Robot, dec: Decomposition) -> None:
    """Write the entry of `robot` (replacing any bad one atomically); a read-only or full disk only costs the next
    run its warm start, so a failure here is silent."""
    target = path(robot)
    k = key(robot)
    data = arrays(dec, robot.n)
    data["key"] = np.array(k)
    data["checksum"] = np.array(checksum(data, k))
    tmp = None
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, **data)
        if target.is_dir() and not target.is_symlink():
            _clear_directory(target)
        os.replace(tmp, target)
        tmp = None
        _sweep(target.parent)
    except OSError:
        pass
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)


def compare(robot: Robot, fresh: Decomposition) -> tuple[bool | None, str]:
    """The cache entry of `robot` against a fresh build: (None, why) when there is no entry, (False, what is wrong)
    for an entry `load` would refuse, else (whether they are identical, what differs). Identical means the same
    basis, coefficients and indices and bit-identical K and K_last: the build is deterministic, so an honest
    entry matches exactly. Nothing is printed: the caller says what it found."""
    p = path(robot)
    entry, problem = _entry(robot)
    if entry is None:
        return (False, f"cache entry {p}: {problem}") if problem else (None, f"no cache entry {p}")
    diffs = []
    if entry.terms != fresh.terms:
        diffs.append(f"basis ({len(entry.terms)} functions vs {len(fresh.terms)})")
    if entry.coefficients != fresh.coefficients or entry.indices != fresh.indices:
        diffs.append(f"coefficients ({len(entry.coefficients)} vs {len(fresh.coefficients)})")
    for name in ("K", "K_last"):
        a, b = getattr(entry, name), getattr(fresh, name)
        if a.shape != b.shape:
            diffs.append(f"{name} shape {a.shape} vs {b.shape}")
        elif not np.array_equal(a, b):
            worst = float(np.max(np.abs(a - b)))
            scale = float(np.max(np.abs(b))) or 1.0
            diffs.append(f"{name} (max |cached - fresh| {worst:.3g}, {worst / scale:.3g} of max |fresh|)")
    if diffs:
        return False, f"cache entry {p} differs from a fresh build: {'; '.join(diffs)}"
    return True, f"cache entry {p} is identical to a fresh build"
