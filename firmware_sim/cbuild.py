"""Compile a generated controller with cffi (API mode) and run it in place of the Python law.

The cdef is the part of the generated header between its `cdef: begin` and
`cdef: end` markers, after the scalar typedef; the extension is built in a
private directory and imported under a name unique to the build.
"""
from __future__ import annotations

import atexit
import hashlib
import importlib.util
import re
import shutil
import sys
import tempfile
import threading
from pathlib import Path

import cffi
import numpy as np

STRICT = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-Wconversion", "-Wdouble-promotion", "-Wshadow", "-Wvla"]


def cdef_of(header: str, prefix: str, scalar: str) -> str:
    m = re.search(r"/\* cdef: begin \*/(.*?)/\* cdef: end \*/", header, re.S)
    if m is None:
        raise ValueError(f"{prefix}.h has no cdef markers")
    return f"typedef {'int32_t' if scalar == 'q' else scalar} {prefix}_real;\n" + m.group(1)


_LIMIT = 2**31 - 1


# The build folders this process made, removed when it exits. Not at once: cffi's compile changes the process's
# working directory into its folder while it runs, and a check in another thread (verify runs them side by side)
# may have started a tool there; removing the folder under it fails that tool ("getcwd() failed").
BUILDS: list[Path] = []


# The extension modules built in this process, by their name (which hashes the header, the source and the flags):
# verify's host checks and its firmware checks run the same C side by side, and it is built once. The generated C
# has no mutable globals (the state is the caller's, the torque goes to each controller's own buffer), so one
# module serves any number of controllers, in any thread. cffi's compile changes the process's working directory:
# one compile at a time.
_MODULES: dict[str, object] = {}
_COMPILE = threading.Lock()


@atexit.register
def _remove_builds() -> None:
    for b in BUILDS:
        shutil.rmtree(b, ignore_errors=True)


class CController:
    """The compiled controller: `initial_state()` and `step(state, q, qd, qr, qdr, qddr) -> tau` like the Python laws.

    A controller generated with --velocity-filter also has `step_encoder(state, q, qr, qdr, qddr) -> tau` (qd
    estimated in the C), `encoder_start`, `velocity(state)` and `encoder_a` (the filter's a; None without one);
    one whose robot gives limits.effort reports its clamp: `torque_saturated(state)`."""

    def __init__(self, directory: str | Path, prefix: str, scalar: str = "double", extra_args: list[str] | None = None,
                 build_dir: str | Path | None = None) -> None:
        with _COMPILE:  # a relative folder is resolved while no compile has the working directory elsewhere
            directory = Path(directory).resolve()
        header = (directory / f"{prefix}.h").read_text()
        source = directory / f"{prefix}.c"
        key = hashlib.sha256((header + source.read_text() + repr(extra_args)).encode()).hexdigest()[:12]
        name = f"_zg_{prefix}_{key}"
        ffi = cffi.FFI()
        ffi.cdef(cdef_of(header, prefix, scalar))
        ffi.set_source(name, f'#include "{prefix}.h"', sources=[str(source)], include_dirs=[str(directory)],
                       extra_compile_args=list(extra_args or STRICT[:1] + ["-O2"]), libraries=["m"])
        with _COMPILE:
            mod = None if build_dir else _MODULES.get(name)
            if mod is None:
                build = Path(build_dir) if build_dir else Path(tempfile.mkdtemp(prefix="zetagen-build-"))
                if not build_dir:
                    BUILDS.append(build)
                so = ffi.compile(tmpdir=str(build), verbose=False)
                spec = importlib.util.spec_from_file_location(name, so)
                mod = importlib.util.module_from_spec(spec)
                sys.modules[name] = mod
                spec.loader.exec_module(mod)
                if not build_dir:
                    _MODULES[name] = mod
        self.ffi, self.lib, self.prefix, self.scalar = mod.ffi, mod.lib, prefix, scalar
        self.n = int(re.search(r"_N (\d+)", header).group(1))
        self._init = getattr(self.lib, f"{prefix}_init")
        self._step = getattr(self.lib, f"{prefix}_step")
        self._dtype = {"double": np.float64, "float": np.float32, "q": np.int32}[scalar]
        self._tau = self.ffi.new(f"{prefix}_real[{self.n}]")
        # fixed point: the Q formats of the arguments (x holds x * 2^-FRAC), from the header
        self.frac = {k.lower(): int(v) for k, v in re.findall(rf"#define {prefix.upper()}_FRAC_(\w+) (\d+)", header)}
        a = re.search(rf"#define {prefix.upper()}_VELOCITY_A \(([^)]*)\)", header)
        self.encoder_a = float(a.group(1)) if a else None  # the C's filter coefficient (drive.Drive.a)
        self.clamps = "torque_saturated;" in header
        if self.encoder_a is not None:
            self._step_encoder = getattr(self.lib, f"{prefix}_step_encoder")
            self._encoder_start = getattr(self.lib, f"{prefix}_encoder_start")

    def initial_state(self):
        s = self.ffi.new(f"{self.prefix}_state *")
        self._init(s)
        return s

    def theta(self, state) -> np.ndarray:
        """The adaptive estimates held in a state (in their units, also for fixed point)."""
        raw = np.array(list(state.theta), dtype=float)
        return raw * 2.0 ** -self.frac["theta"] if self.scalar == "q" else raw

    def set_theta(self, state, theta) -> None:
        """Put estimates into a state (rounded into their Q format for fixed point)."""
        vals = self.to_fixed(theta, "theta") if self.scalar == "q" else np.asarray(theta, dtype=float)
        for i, v in enumerate(vals):
            state.theta[i] = int(v) if self.scalar == "q" else float(v)

    def _arg(self, a) -> object:
        a = np.ascontiguousarray(a, dtype=self._dtype)
        if a.shape != (self.n,):
            raise ValueError(f"{self.prefix}_step: an argument has shape {a.shape}; expected ({self.n},)")
        return self.ffi.cast(f"{self.prefix}_real *", self.ffi.from_buffer(a))

    def step(self, state, q, qd, qr, qdr, qddr, smooth: bool = False) -> np.ndarray:
        if smooth:
            raise ValueError("the compiled controller has no smooth variant; check the Python law instead")
        if self.scalar == "q":
            args = [self.to_fixed(x, name) for x, name in zip((q, qd, qr, qdr, qddr), ("q", "qd", "qr", "qdr", "qddr"))]
            self._step(state, *(self._arg(a) for a in args), self._tau)
            return np.array(list(self._tau), dtype=float) * 2.0 ** -self.frac["tau"]
        args = [np.ascontiguousarray(x, dtype=self._dtype) for x in (q, qd, qr, qdr, qddr)]
        self._step(state, *(self._arg(a) for a in args), self._tau)
        return np.array(list(self._tau), dtype=float)

    def step_encoder(self, state, q, qr, qdr, qddr) -> np.ndarray:
        """P_step_encoder: tau (n,) from the encoder's q alone (the C estimates qd; `velocity` reads it)."""
        if self.encoder_a is None:
            raise ValueError(f"{self.prefix} was generated without --velocity-filter: it has no {self.prefix}_step_encoder")
        # held here while the call runs: _arg's cast does not keep a converted copy alive
        args = [np.ascontiguousarray(x, dtype=self._dtype) for x in (q, qr, qdr, qddr)]
        self._step_encoder(state, *(self._arg(a) for a in args), self._tau)
        return np.array(list(self._tau), dtype=float)

    def encoder_start(self, state, q_prev, qd) -> None:
        """P_encoder_start: the encoder's reading of the sample before the first step and the estimate there."""
        if self.encoder_a is None:
            raise ValueError(f"{self.prefix} was generated without --velocity-filter: it has no {self.prefix}_encoder_start")
        args = [np.ascontiguousarray(x, dtype=self._dtype) for x in (q_prev, qd)]
        self._encoder_start(state, *(self._arg(a) for a in args))

    def velocity(self, state) -> np.ndarray:
        """(n,) the C's velocity estimate after its last step_encoder (rad/s, m/s)."""
        return np.array(list(state.velocity), dtype=float)

    def torque_saturated(self, state) -> np.ndarray:
        """(n,) bool: the joints whose torque the last step clamped to limits.effort (none without limits)."""
        bits = int(state.torque_saturated) if self.clamps else 0
        return np.array([bool(bits >> i & 1) for i in range(self.n)])

    def to_fixed(self, x, name: str) -> np.ndarray:
        """An argument in its Q format, rounded to nearest (and clipped to the int32 range)."""
        v = np.round(np.asarray(x, dtype=float) * 2.0 ** self.frac[name])
        return np.clip(v, -_LIMIT, _LIMIT).astype(np.int32)
