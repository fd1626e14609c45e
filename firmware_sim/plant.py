"""The plant: the exact model of Eq. 11 as an ODE, integrated with fixed-step RK4.

The vector field is the recursive Newton-Euler form of the same arm
(`generator.recursive`, equal to the Lagrange-Euler model to rounding), because
it is some twenty times cheaper to evaluate; a whole zero-order-hold interval
of RK4 steps is one compiled CasADi call.
"""
from __future__ import annotations

import atexit
import ctypes
import os
import shutil
import subprocess
import tempfile
import threading
from collections import OrderedDict
from typing import Callable

import casadi as ca
import numpy as np

from generator import cache
from generator.model import ExactModel
from generator.recursive import forward_dynamics


# s: the plant's RK4 step is the largest whole fraction of T_s not above this (a ZOH interval is a whole number
# of steps); the closed-loop checks, the sweeps and the benchmarks all integrate with it
PLANT_STEP = 0.001


# The CasADi functions of the plants made in this process, by what they are functions of (the robot's content, B and
# the payload scale; a plant with an actuation is never shared): a run, a sampled-data check and verify's loops each
# make a Plant, and building the recursion symbolically is 0.13 s CPU on a six-joint arm, far more than a short run.
PLANTS = 16
_BUILT: OrderedDict = OrderedDict()


# An interval function called this many times in one process is compiled to C (in a background thread, while the
# CasADi virtual machine goes on) and the compiled copy is used from then on: a six-joint arm's interval is some
# 12000 instructions, 250 us a call in the machine and 40 us compiled, and `ops --zeta-sweep` makes 137500 calls.
# Short runs (a few thousand calls) never pay the 1.7 s CPU of the compile. The C is the same sequence of IEEE
# operations (no contraction into fused multiply-adds), and the compiled copy is used only if it returns the same
# bits as the machine on the call it takes over at; no compiler, or any failure: the machine goes on alone.
COMPILE_AFTER = 3000
_CFLAGS = ("-O1", "-ffp-contract=off", "-fno-fast-math", "-fPIC", "-shared")
_COMPILES: list = []  # the running compilers, stopped at exit so that their folders go too


def _stop_compiles() -> None:
    for interval in list(_COMPILES):
        interval.stop()


atexit.register(_stop_compiles)


class _Compiled:
    """The C of a CasADi function (n inputs, one output) called through ctypes on buffers made once per thread:
    CasADi's own call converts every argument to a DM and back, 90 us of the 130 us a compiled interval took."""

    def __init__(self, f: ca.Function, lib: str) -> None:
        self._fn = getattr(ctypes.CDLL(lib), f.name())
        self._fn.restype = ctypes.c_int
        self._fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int]
        self._sizes = [f.nnz_in(i) for i in range(f.n_in())], f.nnz_out(0), f.sz_arg(), f.sz_res(), f.sz_iw(), f.sz_w()
        self._local = threading.local()  # ctypes lets the GIL go during the call: each thread has its own buffers

    def _buffers(self) -> tuple:
        b = getattr(self._local, "b", None)
        if b is None:
            ins, n_out, sz_arg, sz_res, sz_iw, sz_w = self._sizes
            inputs = [np.zeros(k) for k in ins]
            out, iw, w = np.zeros(n_out), np.zeros(max(sz_iw, 1), dtype=np.int64), np.zeros(max(sz_w, 1))
            arg = (ctypes.c_void_p * max(sz_arg, 1))(*[a.ctypes.data for a in inputs])
            res = (ctypes.c_void_p * max(sz_res, 1))(out.ctypes.data)
            b = self._local.b = (inputs, out, arg, res, iw, w)
        return b

    def __call__(self, *args) -> np.ndarray:
        inputs, out, arg, res, iw, w = self._buffers()
        for buf, a in zip(inputs, args):
            buf[:] = np.ravel(a)
        if self._fn(ctypes.addressof(arg), ctypes.addressof(res), iw.ctypes.data, w.ctypes.data, 0):
            raise RuntimeError("compiled plant interval failed")
        return out.copy()


class _Interval:
    """One ZOH interval's CasADi function, replaced by its compiled C copy after COMPILE_AFTER calls."""

    def __init__(self, f: ca.Function, compile_: bool = True) -> None:
        self.f = f
        self.compile_ = compile_
        self.calls = 0
        self.compiled: ca.Function | None = None
        self._ready: ca.Function | None = None
        self._thread: threading.Thread | None = None
        self._proc: subprocess.Popen | None = None
        self._stopped = False

    def __call__(self, x: np.ndarray, tau: np.ndarray, h: float):
        if self.compiled is not None:
            return self.compiled(x, tau, h)
        self.calls += 1
        if self.calls == COMPILE_AFTER and self.compile_ and os.environ.get("ZETAGEN_PLANT_COMPILE", "1") != "0":
            self._thread = threading.Thread(target=self._compile, name="zetagen-plant-compile", daemon=True)
            _COMPILES.append(self)
            self._thread.start()
        out = self.f(x, tau, h)
        ready = self._ready
        if ready is not None:
            self._ready = None
            if np.array_equal(np.asarray(ready(x, tau, h)).ravel(), np.asarray(out).ravel()):
                self.compiled = ready
        return out

    def _compile(self) -> None:
        try:
            cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
            if cc is None:
                return
            with tempfile.TemporaryDirectory(prefix="zetagen-plant-") as d:
                gen = ca.CodeGenerator("interval.c", {"with_header": False})
                gen.add(self.f)
                # the text written here, not by gen.generate: that loads CasADi's filesystem plugin, whose
                # RTLD_DEEPBIND an address-sanitized process (verify's sanitized loop) aborts on
                with open(os.path.join(d, "interval.c"), "w") as src:
                    src.write(gen.dump())
                lib = os.path.join(d, "interval.so")
                if self._stopped:
                    return
                self._proc = subprocess.Popen([cc, *_CFLAGS, "-o", lib, os.path.join(d, "interval.c"), "-lm"],
                                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                              env=dict(os.environ, TMPDIR=d))  # its own temporaries go with d
                if self._proc.wait(timeout=300) == 0 and not self._stopped:
                    self._ready = _Compiled(self.f, lib)  # loaded now: the folder may go
        except Exception:  # noqa: BLE001 - any failure leaves the CasADi machine in use, which is correct
            self._ready = None
        finally:
            if self in _COMPILES:
                _COMPILES.remove(self)

    def stop(self) -> None:
        """Stop a running compile (at exit) and wait for its folder to be removed."""
        self._stopped = True
        proc = self._proc
        if proc is not None and proc.poll() is None:
            proc.kill()
        if self._thread is not None:
            self._thread.join(timeout=30)


def plant_step(Ts: float, finest: float = PLANT_STEP) -> float:
    """The plant step h for the sampling period Ts (s): Ts split into round(Ts / finest) (at least 1) equal steps."""
    return Ts / max(1, int(round(Ts / finest)))


def checked_state(plant: str, n: int, x, tau) -> tuple[np.ndarray, np.ndarray]:
    """x (2n,) and tau (n,) as float arrays; a ValueError naming `plant` for a wrong shape or a non-finite entry."""
    x = np.asarray(x, dtype=float)
    tau = np.asarray(tau, dtype=float)
    if x.shape != (2 * n,) or tau.shape != (n,):
        raise ValueError(f"{plant}: x has shape {x.shape}, tau {tau.shape}; expected ({2 * n},) and ({n},)")
    if not (np.isfinite(x).all() and np.isfinite(tau).all()):
        raise ValueError(f"{plant}: x = {x.tolist()} or tau = {tau.tolist()} is not finite")
    return x, tau


def rk4_step(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, h: float) -> np.ndarray:
    """One classical fourth-order Runge-Kutta step of xdot = f(x)."""
    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def _functions(model: ExactModel, payload_scale: float, actuation) -> tuple:
    """The forward dynamics, xdot, one RK4 step and the (empty) table of ZOH intervals by steps, as CasADi functions."""
    n = model.n
    f = forward_dynamics(model.robot, model.B)
    x, tau, h = ca.SX.sym("x", 2 * n), ca.SX.sym("tau", n), ca.SX.sym("h")
    s = ca.DM(payload_scale)
    applied = (lambda z: tau) if actuation is None else (lambda z: actuation(z, tau))
    xdot = ca.Function("xdot", [x, tau], [f(x, applied(x), s)])
    step = ca.Function("rk4", [x, tau, h], [rk4_step(lambda z: f(z, applied(z), s), x, h)])
    return f, xdot, step, {}


class Plant:
    """The arm with state x = [q, qd] (2n,), its last link (with payload) at `payload_scale` times its nominal mass.

    `step(x, tau, h)` is one RK4 step with tau held; `advance(x, tau, h, steps)`
    runs `steps` of them (one zero-order-hold interval) in one call. `actuation(x, tau)`,
    when given, maps the commanded torque (SX, (n,)) to what the joints get, as a CasADi
    expression of the state too (the realistic loop's unmodelled Coulomb friction and
    torque ripple, `firmware_sim.realistic`); None: the joints get tau.
    """

    def __init__(self, model: ExactModel, payload_scale: float = 1.0,
                 actuation: Callable[[ca.SX, ca.SX], ca.SX] | None = None) -> None:
        if not np.isfinite(payload_scale) or payload_scale <= 0:
            raise ValueError(f"Plant: payload_scale = {payload_scale!r}: expected a positive number")
        self.model = model
        self.n = model.n
        self.payload_scale = float(payload_scale)
        self.compiles = actuation is None  # whether its much-called intervals go to C (COMPILE_AFTER)
        key = None if actuation is not None else (cache.key(model.robot), model.B.tobytes(), self.payload_scale)
        built = _BUILT.get(key) if key is not None else None
        if built is None:
            built = _functions(model, self.payload_scale, actuation)
            if key is not None and PLANTS > 0:
                _BUILT[key] = built
                while len(_BUILT) > PLANTS:
                    _BUILT.popitem(last=False)
        elif key is not None:
            _BUILT.move_to_end(key)
        self._f, self._xdot, self._step, self._advance = built

    def derivative(self, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """xdot = [qd, qdd] (2n,)."""
        return np.asarray(self._xdot(x, tau)).ravel()

    def _check(self, x, tau) -> tuple[np.ndarray, np.ndarray]:
        return checked_state("Plant", self.n, x, tau)

    def step(self, x: np.ndarray, tau: np.ndarray, h: float) -> np.ndarray:
        x, tau = self._check(x, tau)
        return np.asarray(self._step(x, tau, h)).ravel()

    def advance(self, x: np.ndarray, tau: np.ndarray, h: float, steps: int) -> np.ndarray:
        """`steps` RK4 steps of size h (s) with tau held (zero-order hold); returns the final state (2n,)."""
        x, tau = self._check(x, tau)
        f = self._advance.get(steps)
        if f is None:
            xs, ts, hs = ca.SX.sym("x", 2 * self.n), ca.SX.sym("tau", self.n), ca.SX.sym("h")
            acc = self._step.mapaccum("advance", steps, [0], [0])
            # not with an actuation: its friction and ripple bring operations (sign, tanh ...) whose C the checks
            # above have not compared with the machine
            f = self._advance[steps] = _Interval(ca.Function("advance", [xs, ts, hs], [acc(xs, ts, hs)[:, -1]]),
                                                 compile_=self.compiles)
        return np.asarray(f(x, tau, h)).ravel()
