"""`zetagen verify DIR`: compile a generated controller every way that matters and check it against the reference.

Each check has one of three outcomes: it passed, it failed, or it was not run, with the reason and the
tool (a key of `TOOLS`) or input whose absence kept it from running; a check that was not run never counts
as passed (`summary`). What does not apply to a controller at all (the instrumented count of a fixed-point
step) is not a check: it is listed in `Verification.not_applicable`, with why.

Checks:
- regenerate: the inputs in report.json give the same bytes again;
- model: the decomposition the C was printed from (report.json's fingerprint) is a fresh build's from the
  robot file; the model every check compares against is built afresh, never read from the cache;
- gcc / clang: -std=c99 -pedantic -Wall -Wextra -Werror -Wconversion -Wdouble-promotion -Wshadow -Wvla;
- cortex-m4: arm-none-eabi-gcc -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16 -O2, the
  text/data/bss sizes, and no allocator in the object (nm); for fixed point (cortex-m3) also no
  floating-point runtime;
- torques: the C step against the Python law on the trajectory and on 1000 random states
  (1e-10 relative in double, 1e-4 in float); where the robot file gives limits.effort, against the law's torque
  clamped to it, and the C's torque_saturated bits against the joints the law's torque exceeds it on;
- sampled loop: the linearised sampled-data check of the law at its T_s;
- closed loop: the C controller in the reference simulation against the Python law;
- realistic C (a controller generated with --velocity-filter): the realistic loop run with P_step_encoder (the
  C's own filter and clamp, given the encoder's q alone) against the same loop with the Python loop's filter and
  drive feeding P_step (`check_realistic_c`);
- sanitizers: the closed loop with the controller built with -fsanitize=address,undefined;
- make / cmake: a program that includes the C library's headers and P.h, built by a Makefile that includes
  P.mk and by a CMakeLists.txt that includes P.cmake, as their comments tell a user to, and run once;
- misra: cppcheck's misra addon finds nothing in P.c and P.h outside the rules `misra.EXCLUDED` names;
- reference (a controller generated with --reference): P_reference against the Python trajectory at every
  control sample, within what rounding allows (`firmware_sim.refcheck`);
- operation count: an instrumented build (the C compiled as C++ over a counting scalar; with --velocity-filter also one P_step_encoder)
  executes exactly the counts of report.json in one step;
- with a target: the firmware build, the closed loop through QEMU, and the instructions of one step
  against report.json's counts and the sampling period (`check_instructions`).
"""
from __future__ import annotations

import functools
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

import generator
from generator import cache
from generator.errors import InputError
from generator.app import pipeline
from generator.app.pipeline import build, stages
from generator.app.spec import ControllerSpec
from generator.control.factory import INITIAL_ERROR
from generator.emit import report_text
from generator.package import readme
from generator.drive import ClampedLaw, clamp, clamped
from generator.progress import task

from firmware_sim.cbuild import STRICT, CController
from firmware_sim.loop import simulate
from firmware_sim.plant import Plant, plant_step

ARM = ["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16", "-O2", "-std=c99"]
# fixed point: a part without an FPU, soft-float ABI; the object must need no floating-point runtime
ARM_M3 = ["-mcpu=cortex-m3", "-mthumb", "-mfloat-abi=soft", "-O2", "-std=c99"]
FLOAT_RUNTIME = re.compile(r"^(__aeabi_[fd]\w*|__(add|sub|mul|div|neg|cmp|eq|ne|lt|le|gt|ge|unord|fix|fixuns|float|floatun|extend|trunc)[sdt]f\w*"
                           r"|sinf?|cosf?|tanf?|sqrtf?|fabsf?|floorf?|ceilf?|fmodf?|expf?|logf?|powf?|atan2?f?|fminf?|fmaxf?)$")
ALLOCATORS = ("malloc", "free", "calloc", "realloc")
TOLERANCE = {"double": 1e-10, "float": 1e-4}


# What `--allow-missing` accepts: each tool verify looks for (and the one input, a trajectory), what it is
# needed for, and how to install it on Debian or Ubuntu.
TOOLS = {
    "gcc": ("the strict gcc compile, the host build and the sanitizers", "apt-get install gcc"),
    "clang": ("the strict clang compile", "apt-get install clang"),
    "g++": ("the instrumented operation count", "apt-get install g++"),
    "libasan": ("the sanitizers (address and undefined behaviour)", "apt-get install gcc (libasan comes with it)"),
    "arm-none-eabi-gcc": ("the Cortex-M build, its no-allocator and no-floating-point checks, and the firmware",
                          "apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi"),
    "qemu-system-arm": ("the firmware loop and the target instructions (--target)", "apt-get install qemu-system-arm"),
    "make": ("the build with the shipped P.mk, as a user's Makefile includes it", "apt-get install make"),
    "cmake": ("the build with the shipped P.cmake, as a user's CMakeLists.txt includes it", "apt-get install cmake"),
    "cppcheck": ("the MISRA C:2012 check (cppcheck's misra addon)", "apt-get install cppcheck"),
    "trajectory": ("the sampled-data and closed-loop checks of a workspace model (a robot without a shipped trajectory)",
                   "generate along a trajectory (--trajectory)"),
}


@dataclass
class Check:
    """One check's outcome: passed True (pass), False (fail) or None (not run: `missing` names the tool or input
    of `TOOLS` whose absence kept it from running, `detail` says so)."""

    name: str
    passed: bool | None
    detail: str
    missing: str | None = None

    def __post_init__(self) -> None:
        if (self.passed is None) != (self.missing is not None):
            raise ValueError(f"check {self.name!r}: not run exactly when something is missing ({self.passed}, {self.missing})")
        if self.missing is not None and self.missing not in TOOLS:
            raise ValueError(f"check {self.name!r}: unknown missing tool {self.missing!r}")

    @property
    def outcome(self) -> str:
        return "pass" if self.passed is True else "fail" if self.passed is False else "not run"

    def as_dict(self) -> dict:
        return {"name": self.name, "outcome": self.outcome, "detail": self.detail, "missing": self.missing}


def announced(name: str):
    """A check function that reports itself (`generator.progress`) as the step "check: name" while it runs, so
    the terminal shows each check as it starts and ends; without a reporter, only the call."""
    def wrap(fn):
        @functools.wraps(fn)
        def run(*args, **kwargs):
            with task(f"check: {name}", total=1, announce=True) as t:
                out = fn(*args, **kwargs)
                t.advance()
            return out
        return run
    return wrap


def not_run(name: str, tool: str, why: str | None = None) -> Check:
    """A check that could not run for want of `tool` (a key of TOOLS)."""
    return Check(name, None, why or f"{tool} not found ({TOOLS[tool][1]})", tool)


class Verification(list):
    """The checks `verify` ran or could not run (a list of Check), and `not_applicable`: (name, why) of what does
    not apply to this controller and so was neither run nor counted."""

    def __init__(self, checks=(), not_applicable=()) -> None:
        super().__init__(checks)
        self.not_applicable = list(not_applicable)


def parse_allow_missing(text: str | None) -> tuple[str, ...]:
    """`--allow-missing gcc,clang` -> ("gcc", "clang"); an unknown name is an InputError."""
    if text is None:
        return ()
    names = tuple(t.strip() for t in text.split(","))
    for t in names:
        if t not in TOOLS:
            raise InputError("command line", "--allow-missing", t or "(empty)", "a comma-separated list of " + ", ".join(TOOLS))
    return names


def summary(checks: list[Check], allow: tuple[str, ...] = (), command: str = "verify") -> tuple[str, int]:
    """The summary lines and the exit status: 1 when a check failed or was not run for want of something not
    named in `allow`, else 0. It names every check that was not run, allowed or not, and says "all checks
    passed" only when every check ran and passed."""
    passed = [c for c in checks if c.passed is True]
    failed = [c for c in checks if c.passed is False]
    missed = [c for c in checks if c.passed is None]
    lines = [f"{command}: {len(passed)} passed, {len(failed)} failed, {len(missed)} not run"
             + (": all checks passed" if not failed and not missed else "")]
    if failed:
        lines.append("  FAILED: " + ", ".join(c.name for c in failed))
    for tool in dict.fromkeys(c.missing for c in missed):
        names = ", ".join(c.name for c in missed if c.missing == tool)
        verdict = "NOT CHECKED (allowed by --allow-missing)" if tool in allow else "not run"
        if tool != "trajectory" and shutil.which(tool) is not None:  # installed, but it could not give a verdict
            lines.append(f"  {verdict}: {names}: " + "; ".join(c.detail for c in missed if c.missing == tool))
            continue
        how = TOOLS[tool][1] if tool == "trajectory" else "install it: " + TOOLS[tool][1]
        lines.append(f"  {verdict}: {names}: no {tool}; {how}")
    na = getattr(checks, "not_applicable", [])
    if na:
        lines.append("  not applicable: " + "; ".join(f"{name} ({why})" for name, why in na))
    blocking = sorted({c.missing for c in missed if c.missing not in allow})
    if blocking:
        lines.append(f"  (exit status 1: a check that was not run is not a pass; --allow-missing {','.join(blocking)} "
                     "accepts it)")
    return "\n".join(lines), 1 if failed or blocking else 0


def load(directory: str | Path) -> tuple[dict, Path]:
    d = Path(directory)
    path = d / "report.json"
    try:
        report = json.loads(path.read_text())
    except OSError:
        raise InputError(str(path), "(file)", str(path), "a directory written by zetagen generate") from None
    except json.JSONDecodeError as e:
        raise InputError(str(path), "(syntax)", str(e), "the JSON zetagen generate writes") from None
    return report, d


def rebuild(report: dict):
    """The pipeline's stages (`pipeline.stages`) of the spec report.json records (`ControllerSpec.from_report`), to the
    law: (law, model, trajectory). The model is built afresh from the robot file, never read from the cache: a wrong
    cache entry would otherwise be in both the C and what it is compared against (`check_model`)."""
    st = stages(ControllerSpec.from_report(report), fresh=True, selection=report.get("selection"))
    return st.law, st.model, st.trajectory


def _run(cmd: list[str], cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)


@announced('compilers')
def check_compilers(d: Path, prefix: str, scalar: str = "double") -> list[Check]:
    """The strict gcc and clang compiles, and the Cortex-M build with its symbol checks (no allocator; for fixed
    point, no floating-point runtime): each check is in the list whether it ran or not."""
    out = []
    target, flags = ("cortex-m3 build", ARM_M3) if scalar == "q" else ("cortex-m4 build", ARM)
    objects = [target, "no allocator"] + (["no floating point"] if scalar == "q" else [])
    src = str(d / f"{prefix}.c")
    with tempfile.TemporaryDirectory() as tmp:
        for cc in ("gcc", "clang"):
            if shutil.which(cc) is None:
                out.append(not_run(f"{cc} strict", cc))
                continue
            r = _run([cc, *STRICT, "-O2", "-c", src, "-o", f"{tmp}/{cc}.o"])
            out.append(Check(f"{cc} strict", r.returncode == 0, (r.stderr.strip().splitlines() or ["no warnings"])[0]))
        arm = shutil.which("arm-none-eabi-gcc")
        # size and nm come with the cross compiler (binutils-arm-none-eabi, a dependency of gcc-arm-none-eabi)
        absent = [t for t in ("arm-none-eabi-gcc", "arm-none-eabi-size", "arm-none-eabi-nm") if shutil.which(t) is None]
        if absent:
            why = f"{', '.join(absent)} not found ({TOOLS['arm-none-eabi-gcc'][1]})"
            return out + [not_run(name, "arm-none-eabi-gcc", why) for name in objects]
        obj = f"{tmp}/arm.o"
        r = _run([arm, *flags, "-Wall", "-Wextra", "-Werror", "-c", src, "-o", obj])
        if r.returncode != 0:
            # the symbol checks read the object: without it they fail too, rather than vanish
            first = (r.stderr.strip().splitlines() or ["?"])[0]
            return out + [Check(target, False, first)] + [Check(name, False, f"no object to read: {target} failed")
                                                           for name in objects[1:]]
        size = _run(["arm-none-eabi-size", obj]).stdout.splitlines()[-1].split()
        out.append(Check(target, True, f"text {size[0]} B, data {size[1]} B, bss {size[2]} B"))
        names = [line.split()[-1] for line in _run(["arm-none-eabi-nm", obj]).stdout.splitlines() if line.strip()]
        bad = [s for s in ALLOCATORS if s in names]
        out.append(Check("no allocator", not bad, "references " + ", ".join(bad) if bad else "no malloc/free/calloc/realloc"))
        if scalar == "q":
            fp = sorted(x for x in names if FLOAT_RUNTIME.match(x))
            out.append(Check("no floating point", not fp, "references " + ", ".join(fp) if fp
                             else "no __aeabi_f*/__aeabi_d* or libm symbols"))
    return out


# The caller's program of the build-script checks: it includes the C library's headers around P.h, each checked
# for a macro only the real one defines (a P.h on the include path named like one would hide it), and links
# and runs one step (libm, if P.c calls it, comes through the script's LDLIBS or target_link_libraries).
_USER_MAIN = """#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "{P}.h"
#if !defined(HUGE_VAL) || !defined(INT32_MAX) || !defined(EOF) || !defined(EXIT_SUCCESS) || !defined(NULL)
#error "a C library header is hidden by a generated one"
#endif

int main(void)
{{
    {P}_state s;
    {P}_real q[{M}_N], qd[{M}_N], qr[{M}_N], qdr[{M}_N], qddr[{M}_N], tau[{M}_N];
    memset(q, 0, sizeof q);
    memset(qd, 0, sizeof qd);
    memset(qr, 0, sizeof qr);
    memset(qdr, 0, sizeof qdr);
    memset(qddr, 0, sizeof qddr);
    {P}_init(&s);
    {P}_step(&s, q, qd, qr, qdr, qddr, tau);
    printf("%g\\n", (double)tau[0] + sqrt(0.0));
    return EXIT_SUCCESS;
}}
"""


def _first_error(r: subprocess.CompletedProcess) -> str:
    lines = [x for x in (r.stderr + r.stdout).splitlines() if x.strip()]
    bad = [x for x in lines if "error" in x.lower()]
    return (bad or lines or ["?"])[0].strip()[:200]


@announced('make and cmake builds')
def check_build_scripts(d: Path, prefix: str) -> list[Check]:
    """The shipped P.mk and P.cmake used as their comments say: a user's Makefile (`include P.mk`, the SRCS,
    CFLAGS and LDLIBS it gives) and a user's CMakeLists.txt (`include(P.cmake)`, `target_link_libraries`) build
    `_USER_MAIN` against the controller, and the program runs. Both are in the list whether they ran or not."""
    d = d.resolve()
    M = prefix.upper()
    main = _USER_MAIN.format(P=prefix, M=M)
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        (t / "main.c").write_text(main)
        if shutil.which("make") is None or shutil.which("cc") is None:  # make's default $(CC) is cc
            out.append(not_run("make build", "make" if shutil.which("make") is None else "gcc"))
        else:
            mk = (f"include {d / (prefix + '.mk')}\nSRCS += main.c $({M}_SRCS)\nCFLAGS += $({M}_CFLAGS)\n"
                  f"LDLIBS += $({M}_LDLIBS)\n{prefix}_user: $(SRCS)\n\t$(CC) $(CFLAGS) -o $@ $(SRCS) $(LDLIBS)\n")
            (t / "Makefile").write_text(mk)
            r = _run(["make", "-C", tmp, f"{prefix}_user"])
            ran = _run([str(t / f"{prefix}_user")]) if r.returncode == 0 else None
            ok = r.returncode == 0 and ran.returncode == 0
            out.append(Check("make build", ok, f"a Makefile including {prefix}.mk built and ran a program calling "
                             f"{prefix}_step" if ok else _first_error(r) if r.returncode else f"the program exited {ran.returncode}"))
        if shutil.which("cmake") is None:
            out.append(not_run("cmake build", "cmake"))
        else:
            src, build = t / "src", t / "build"
            src.mkdir()
            (src / "main.c").write_text(main)
            cm = (f"cmake_minimum_required(VERSION 3.10)\nproject(zetagen_user_check C)\n"
                  f'include("{d / (prefix + ".cmake")}")\nadd_executable({prefix}_user main.c)\n'
                  f"target_link_libraries({prefix}_user PRIVATE {prefix})\n")
            (src / "CMakeLists.txt").write_text(cm)
            r = _run(["cmake", "-S", str(src), "-B", str(build)])
            if r.returncode == 0:
                r = _run(["cmake", "--build", str(build)])
            exe = build / f"{prefix}_user"
            ran = _run([str(exe)]) if r.returncode == 0 and exe.exists() else None
            ok = ran is not None and ran.returncode == 0
            out.append(Check("cmake build", ok, f"a CMakeLists.txt including {prefix}.cmake built and ran a program calling "
                             f"{prefix}_step" if ok else _first_error(r) if r.returncode or ran is None
                             else f"the program exited {ran.returncode}"))
    return out


@announced('misra')
def check_misra(d: Path, prefix: str) -> Check:
    """cppcheck's misra addon on P.c with P.h: no finding outside the rules `misra.EXCLUDED` names in that file."""
    from firmware_sim import misra

    if not misra.available():
        return not_run("misra", "cppcheck")
    try:
        found = misra.findings(d, prefix)
    except TimeoutError as e:  # no verdict: not run, which fails the status unless --allow-missing cppcheck
        return not_run("misra", "cppcheck", str(e))
    except RuntimeError as e:
        return Check("misra", False, f"cppcheck did not complete: {e}")
    bad = misra.checked(found, prefix)
    skipped = len(found) - len(bad)
    if bad:
        first = ", ".join(f"{f}:{line} rule {rule}" for f, line, rule in bad[:3])
        return Check("misra", False, f"{len(bad)} MISRA C:2012 findings ({misra.counted(bad)}), e.g. {first}")
    return Check("misra", True, f"no MISRA C:2012 finding of cppcheck's misra addon ({skipped} of the excluded rules "
                 f"{', '.join(sorted({r for r, _ in misra.EXCLUDED}))}; docs/c-api.md)")


def as_the_c(c: CController, law, m):
    """The reference for the compiled step: the law, clamped to limits.effort where the C clamps (`generator.drive`)."""
    return clamped(law, m.robot) if c.clamps and not isinstance(law, ClampedLaw) else law


@announced('torques')
def check_torques(c: CController, law, traj, m, scalar: str, rng: np.random.Generator, program=None) -> Check:
    """C against Python at trajectory points (with errors added) and 1000 random states.

    program: for a step printed with the sine table (trig = "lut"), its IR, evaluated with the table's
    Python twin (`printer.table_trig`) as the reference: the law itself uses libm's sine, which the
    table approximates to `fixed.lut_error`; how far the table moves the torques is reported."""
    lim = m.robot.position_limits
    states = []
    if traj is not None:
        for t in np.linspace(0.0, float(traj.tf), 200):
            qr, qdr, qddr = traj.sample(t)
            states.append((qr + rng.uniform(-0.2, 0.2, m.n), qdr + rng.uniform(-0.5, 0.5, m.n), qr, qdr, qddr))
    for _ in range(1000):
        qr = rng.uniform(lim[:, 0], lim[:, 1])
        qdr = rng.uniform(-1, 1, m.n) * m.robot.velocity_limits
        qddr = rng.uniform(-1, 1, m.n) * m.robot.acceleration_limits
        states.append((qr + rng.uniform(-0.2, 0.2, m.n), qdr + rng.uniform(-0.5, 0.5, m.n), qr, qdr, qddr))
    if program is not None:
        from generator import ir
        from generator.printer import table_trig

        sin, cos = table_trig()
    law = as_the_c(c, law, m)
    limits = law.limits if isinstance(law, ClampedLaw) else None  # the step clamps to limits.effort: so does its reference
    base = law.law if limits is not None else law
    worst = moved = 0.0
    bits = near = 0
    tol = TOLERANCE[scalar]
    for q, qd, qr, qdr, qddr in states:
        cs, ps = c.initial_state(), base.initial_state()
        a = c.step(cs, q, qd, qr, qdr, qddr)
        b = base.step(ps, q, qd, qr, qdr, qddr)
        if program is not None:
            vals = {"q": q, "qd": qd, "qr": qr, "qdr": qdr, "qddr": qddr, "theta": law.initial_state()}
            out = ir.evaluate(program, vals, sin=sin, cos=cos)
            moved = max(moved, float(np.abs(np.array(out["tau"]) - b).max() / max(1.0, np.abs(b).max())))
            b, ps = np.array(out["tau"]), np.array(out.get("theta_next", ps))
        if limits is not None:
            # a torque within the comparison's tolerance of its limit may fall either side of it in the C
            edge = np.abs(np.abs(b) - limits) <= 2 * tol * max(1.0, np.abs(b).max())
            b, over = clamp(b, limits)
            bits += int(np.any((c.torque_saturated(cs) != over) & ~edge))
            near += int(edge.any())
        worst = max(worst, float(np.abs(a - b).max() / max(1.0, np.abs(b).max())))
        if ps.size:
            worst = max(worst, float(np.abs(c.theta(cs) - ps).max() / max(1.0, np.abs(ps).max())))
    against = "" if program is None else f" against the IR with the sine table (which moves them {moved:.2e} from the libm law's)"
    clamp_note = "" if limits is None else (f"; clamped to limits.effort as the law's torque clamped, torque_saturated wrong in "
                                            f"{bits} states ({near} with a torque at its limit within the tolerance, not counted)")
    return Check("torques", worst <= tol and bits == 0,
                 f"{len(states)} states, worst relative difference {worst:.2e}{against} (limit {tol:g}){clamp_note}")


def _loop_trajectory(m, traj):
    """The trajectory for the closed-loop checks: the design one, or for a workspace model the robot's shipped one."""
    if traj is not None:
        return traj
    if m.robot.source.endswith("(shipped)"):
        return generator.load_trajectory(generator.default_trajectory(m.robot.name), m.robot)
    return None


@announced('sampled loop')
def check_sampled(law, traj, m) -> Check:
    """The linearised sampled-data check of the law at its T_s (firmware_sim.sampled)."""
    from firmware_sim.sampled import check

    traj = _loop_trajectory(m, traj)
    if traj is None:
        return not_run("sampled loop", "trajectory", "no trajectory to linearise along")
    v = check(Plant(m), law, traj, law.gains.dt)
    return Check("sampled loop", v.stable, f"spectral radius {v.spectral_radius:.4f} at T_s = {law.gains.dt * 1e3:g} ms; "
                 f"slow mode {v.slow:.3g} 1/s, fast mode {v.fast:.3g} 1/s")


@announced('closed loop')
def check_closed_loop(c: CController, law, traj, m, scalar: str, trig: str = "libm") -> Check:
    law = as_the_c(c, law, m)
    traj = _loop_trajectory(m, traj)
    if traj is None:
        return not_run("closed loop", "trajectory", "a workspace model of a robot without a shipped trajectory")
    g = law.gains
    h = plant_step(g.dt)
    runs = []
    for ctl in (c, law):
        runs.append(simulate(Plant(m), ctl.step, traj, float(traj.tf), g.dt, h, INITIAL_ERROR, state=ctl.initial_state()))
    a, b = runs
    if a.diverged or b.diverged or len(a.t) != len(b.t):
        both = "both diverged" if a.diverged and b.diverged else f"diverged: C {a.diverged}, Python {b.diverged}"
        return Check("closed loop", False, f"{both} (see the sampled-data check)")
    dq = float(np.abs(a.q - b.q).max())
    rms_a, rms_b = float(np.sqrt(np.mean(a.qe**2))), float(np.sqrt(np.mean(b.qe**2)))
    # the sine table moves the torques ~1e-5 of their scale (fixed.lut_error 4.7e-6 per sine), which the
    # loop turns into ~1e-6 rad (2.5e-6 measured on the PUMA 560): 1e-3 still catches a wrong sine
    tol = 1e-2 if scalar == "float" else 1e-3 if trig == "lut" else 1e-6
    return Check("closed loop", dq <= tol, f"max |q_C - q_Python| {dq:.2e} rad (limit {tol:g}); RMS q_e {rms_a:.4g} vs {rms_b:.4g} rad")


def start_sanitizers(d: Path) -> subprocess.Popen | Check:
    """Start the sanitized closed loop in its own process (libasan must be loaded first); finish with `end_sanitizers`."""
    if shutil.which("gcc") is None:
        return not_run("sanitizers", "gcc")
    libasan = _run(["gcc", "-print-file-name=libasan.so"]).stdout.strip()
    if not os.path.isabs(libasan) or not os.path.exists(libasan):
        return not_run("sanitizers", "libasan")
    # the plant stays on CasADi's machine there (firmware_sim.plant.COMPILE_AFTER): a C compile under the sanitizer
    # runtime would be the plant's, not the controller's, and need not be clean
    env = dict(os.environ, LD_PRELOAD=libasan, ASAN_OPTIONS="detect_leaks=0", UBSAN_OPTIONS="halt_on_error=1",
               ZETAGEN_PLANT_COMPILE="0")
    code = "import sys; from generator.app.verify import sanitized_loop; sanitized_loop(sys.argv[1])"
    return subprocess.Popen([sys.executable, "-c", code, str(d)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@announced('sanitizers')
def end_sanitizers(proc: subprocess.Popen | Check) -> Check:
    if isinstance(proc, Check):
        return proc
    out, err = proc.communicate()
    ok = proc.returncode == 0 and "runtime error" not in err
    lines = (err.strip() or out.strip()).splitlines()
    return Check("sanitizers", ok, lines[-1] if lines else "closed loop ran clean")


def _plant_of(report: dict):
    """The model (fresh from the robot file) and the closed loop's trajectory of report.json's spec."""
    spec = ControllerSpec.from_report(report)
    m = pipeline.model(spec, fresh=True)
    return m, _loop_trajectory(m, pipeline.trajectory(spec, m))


def sanitized_loop(directory: str) -> None:
    """Run (in a process with libasan preloaded) the closed loop with a sanitized build of the controller."""
    report, d = load(directory)
    flags = ["-std=c99", "-O1", "-g", "-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer"]
    os.environ["LDFLAGS"] = os.environ.get("LDFLAGS", "") + " -fsanitize=address,undefined"
    c = CController(d, report["prefix"], report["scalar"], extra_args=flags)
    # only the plant and the reference are needed here, not the Python law
    m, traj = _plant_of(report)
    dt = float(report["dt"])
    if traj is None:
        lim = m.robot.position_limits
        z = np.zeros(m.n)
        st = c.initial_state()
        for q in np.linspace(lim[:, 0], lim[:, 1], 500):
            c.step(st, q, z, q, z, z)
        print("500 steps along the joint-limit box's diagonal (no trajectory to close the loop on) ran clean under "
              "address and undefined-behaviour sanitizers")
    else:
        h = plant_step(dt)
        simulate(Plant(m), c.step, traj, float(traj.tf), dt, h, INITIAL_ERROR, state=c.initial_state())
        print("closed loop ran clean under address and undefined-behaviour sanitizers")


def op_count_applies(report: dict) -> str | None:
    """Why the instrumented count does not apply to this controller, or None when it does."""
    if report["scalar"] == "q":
        return "fixed point: integer operations counted statically: " + ", ".join(f"{k} {v}" for k, v in report["fixed"]["ops"].items())
    if report.get("trig") == "lut":
        return "sin/cos from the table: the IR counts each lookup as one sin or cos, the C as its arithmetic"
    return None


@announced('operation count')
def check_op_count(d: Path, report: dict) -> Check:
    """The instrumented build's executed counts against report.json's (only where `op_count_applies` is None)."""
    why = op_count_applies(report)
    if why is not None:
        raise ValueError(f"the instrumented operation count does not apply: {why}")
    if shutil.which("g++") is None:
        return not_run("operation count", "g++")
    prefix, n = report["prefix"], report["n"]
    counting = resources.files("firmware_sim").joinpath("counting.hpp")
    filt = (report.get("drive") or {}).get("velocity_filter")
    # with --velocity-filter, one P_step_encoder too: the step's counts plus the filter's (drive.Drive.filter_ops)
    encoder = (f"""    zg_n = zg_counts();
    {prefix}_step_encoder(&s, q, qr, qdr, qddr, tau);
    std::printf("%lu %lu %lu %lu %lu %lu %lu %lu\\n", zg_n.add, zg_n.mul, zg_n.div, zg_n.sqrt_, zg_n.sin_, zg_n.cos_, zg_n.call, zg_n.cmp);
""" if filt else "")
    with tempfile.TemporaryDirectory() as tmp:
        shutil.copy(str(counting), f"{tmp}/counting.hpp")
        args = ", ".join(["zgc q[N]", "qd[N]", "qr[N]", "qdr[N]", "qddr[N]", "tau[N]"])
        harness = f"""#include "counting.hpp"
zg_counts zg_n;
#include "{d.resolve() / (prefix + '.c')}"
#include <cstdio>
int main() {{
    const int N = {n};
    {args};
    for (int i = 0; i < N; ++i) {{ q[i] = 0.1 * (i + 1); qd[i] = -0.2 * (i + 1); qr[i] = 0.05 * i; qdr[i] = 0.3; qddr[i] = -0.4 + 0.1 * i; }}
    {prefix}_state s;
    {prefix}_init(&s);
    zg_n = zg_counts();
    {prefix}_step(&s, q, qd, qr, qdr, qddr, tau);
    std::printf("%lu %lu %lu %lu %lu %lu %lu %lu\\n", zg_n.add, zg_n.mul, zg_n.div, zg_n.sqrt_, zg_n.sin_, zg_n.cos_, zg_n.call, zg_n.cmp);
{encoder}    return 0;
}}
"""
        Path(f"{tmp}/harness.cpp").write_text(harness)
        r = _run(["g++", "-std=c++11", "-O0", f"-D{prefix.upper()}_REAL=zgc", f"-I{d.resolve()}", "-I" + tmp, f"{tmp}/harness.cpp",
                  "-o", f"{tmp}/harness"])
        if r.returncode != 0:
            return Check("operation count", False, "instrumented build failed: " + (r.stderr.strip().splitlines() or [""])[0])
        counts = [int(v) for v in _run([f"{tmp}/harness"]).stdout.split()]
    kinds = ("add", "mul", "div", "sqrt", "sin", "cos", "call", "cmp")
    dynamic = dict(zip(kinds, counts))
    static = {k: report["ops"][k] for k in kinds}
    same = dynamic == static
    detail = (f"executed {sum(counts[:8])} operations in one step, report.json says {report['ops']['total']}"
              + ("" if same else f": {dynamic} vs {static}"))
    if filt:
        enc = dict(zip(kinds, counts[8:]))
        expect = {k: static[k] + filt["ops"].get(k, 0) for k in kinds}
        same = same and enc == expect
        detail += (f"; {prefix}_step_encoder {sum(counts[8:])}, the step's and the filter's {sum(expect.values())}"
                   + ("" if enc == expect else f": {enc} vs {expect}"))
    return Check("operation count", same, detail)


def verify(directory: str | Path, target: str | None = None, plant: str = "rk4", realistic=None) -> Verification:
    """Every host-in-the-loop check; with target ("cortex-m4" or "cortex-m3") also the firmware-in-the-loop ones;
    with plant "mujoco" also the closed loop against MuJoCo (`check_mujoco_loop`); with realistic =
    (Imperfections, tolerance) also the realistic loop (`check_realistic`)."""
    if plant != "rk4":
        from firmware_sim.mujoco_plant import check_plant

        check_plant(plant)
    report, d = load(directory)
    # absolute before any thread starts: cffi's compile moves the process's working directory while it runs, and
    # the checks side by side (the host build's, the firmware's) would read a relative folder from there
    d = d.absolute()
    prefix, scalar = report["prefix"], report["scalar"]
    sanitized = start_sanitizers(d)  # runs alongside the other checks
    # so do the build scripts' and the MISRA checks: external processes, a thread waits on them
    pool = ThreadPoolExecutor(max_workers=2)
    side = pool.submit(lambda: check_build_scripts(d, prefix) + [check_misra(d, prefix)])
    # the firmware checks too: the cross build, qemu's loop and its trace are mostly other processes, and they
    # read only the folder (and the model, which the host checks build first while the image is compiled)
    firmware = pool.submit(check_firmware, report, d, target) if target else None
    try:
        out = _checks(report, d, prefix, scalar, plant) + side.result() + [end_sanitizers(sanitized)]
        na = op_count_applies(report)
        if na is None:
            out.append(check_op_count(d, report))
        out += firmware.result() if firmware is not None else []
        if realistic is not None:

            out.append(check_realistic(report, d, *realistic))
        return Verification(out, [("operation count", na)] if na else [])
    finally:
        if isinstance(sanitized, subprocess.Popen) and sanitized.poll() is None:
            sanitized.kill()  # only when a check above raised
            sanitized.wait()
        # the thread's processes end by themselves (seconds; minutes for cppcheck on a large step), and they
        # read the folder: the caller may remove it only after them (demo's staging folder)
        pool.shutdown(wait=True)


@announced('regenerate')
def regenerated(report: dict):
    """The law, model and trajectory of report.json's spec and the files they generate: what "regenerate" compares.
    `pipeline.build` of `ControllerSpec.from_report` (fresh: the model from the robot file), with report.json's
    record of the exact law's counts and of how a pruned controller was picked. A report written before specs
    were recorded in it is compared without the "spec" and "spec_digest" entries it could not have."""
    b = build(ControllerSpec.from_report(report), fresh=True, ops_exact=report["ops_exact"], selection=report.get("selection"))
    gen = b.generated
    if "spec" not in report:
        gen.report.pop("spec", None)
        gen.report.pop("spec_digest", None)
        gen.files["report.json"] = report_text(gen.report)
        gen.files["README.md"] = readme(gen.report)  # written from report.json: from the same entries
    return b.law, b.model, b.trajectory, gen


def _checks(report: dict, d: Path, prefix: str, scalar: str, plant: str = "rk4") -> list[Check]:
    law, m, traj, gen = regenerated(report)
    checks = []
    same = all((d / name).read_text() == text for name, text in gen.files.items() if (d / name).exists())
    checks.append(Check("regenerate", same, "byte-identical" if same else "the files differ from what the inputs generate"))
    checks.append(check_model(report, m))
    checks += check_compilers(d, prefix, scalar)
    # the checks that run the compiled C
    host = (["torques", "closed loop"] + (["reference"] if report.get("reference") else [])
            + (["realistic C"] if (report.get("drive") or {}).get("velocity_filter") else [])
            + (["mujoco loop"] if plant == "mujoco" else []))
    if shutil.which("gcc") is None:  # cffi builds the host controller with the C compiler Python was built with, gcc
        return checks + [not_run(name, "gcc") for name in ["host build", *host]] + [check_sampled(law, traj, m)]
    try:
        with task("check: host build", total=1, announce=True):
            c = CController(d, prefix, scalar)
    except Exception as e:  # code that does not build: report it, do not crash
        first = str(e).splitlines()[0] if str(e) else type(e).__name__
        return (checks + [Check("host build", False, f"cffi could not build the controller: {first}")]
                + [Check(name, False, "no host build") for name in host] + [check_sampled(law, traj, m)])
    rng = np.random.default_rng(0)
    sampled_law, law = law, clamped(law, m.robot)  # the C's step clamps to limits.effort; the linearisation is the law's
    if scalar == "q":
        checks.append(check_fixed_torques(c, law, gen.built.program, report, rng))
        checks.append(check_sampled(sampled_law, traj, m))
        doubles = _double_loops(law, traj, m)  # both checks read the double law's loops
        checks.append(check_fixed_loop(c, law, traj, m, doubles))
        checks.append(check_fixed_ranges(law, gen.built.program, doubles, report))
        return checks + _plant_checks(plant, c, law, traj, m, scalar)
    trig = report.get("trig", "libm")
    checks.append(check_torques(c, law, traj, m, scalar, rng, gen.built.program if trig == "lut" else None))
    checks.append(check_sampled(sampled_law, traj, m))
    checks.append(check_closed_loop(c, law, traj, m, scalar, trig))
    if report.get("reference"):
        checks.append(check_reference(c, traj, report))
    if c.encoder_a is not None:
        checks.append(check_realistic_c(c, m, traj, report))
    return checks + _plant_checks(plant, c, law, traj, m, scalar, trig)


def _plant_checks(plant: str, c: CController, law, traj, m, scalar: str, trig: str = "libm") -> list[Check]:
    """`--plant mujoco`: the closed loop against MuJoCo too."""
    if plant != "mujoco":
        return []

    return [check_mujoco_loop(c, law, traj, m, scalar, trig)]


@announced('model')
def check_model(report: dict, m) -> Check:
    """The decomposition the C was printed from (report.json's "model", `cache.fingerprint`) is the one built
    afresh from the robot file, which every other check compares against. A cache entry that differs from the
    fresh build (the likely way a directory came to differ), or that the cache would refuse, is named and
    replaced with the fresh build."""
    fresh = cache.fingerprint(m.decomposition, m.n)
    recorded = report.get("model")
    same, cached = cache.compare(m.robot, m.decomposition)
    if recorded is None:
        ok, detail = False, "report.json records no model fingerprint (written before zetagen recorded one); generate again"
    elif recorded == fresh:
        ok, detail = True, f"the C was printed from the decomposition a fresh build of {m.robot.name} gives (sha256 {fresh[:12]})"
    else:
        ok, detail = False, (f"the C was printed from a decomposition (sha256 {str(recorded)[:12]}) other than the one a fresh "
                             f"build of {m.robot.name} gives ({fresh[:12]})")
    if same is False:
        cache.store(m.robot, m.decomposition)
        detail += f"; {cached}, replaced with the fresh build"
    return Check("model", ok, detail)


def _envelope(report: dict) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    return {k: (np.array(lo), np.array(hi)) for k, (lo, hi) in report["fixed"]["envelope"].items()}


@announced('torques (fixed point)')
def check_fixed_torques(c: CController, law, prog, report: dict, rng: np.random.Generator, count: int = 1000) -> Check:
    """Fixed point against the double law at random states of the envelope: |difference| <= the generator's
    bound on every joint (where no sign argument is within its error of zero), and no saturation."""
    from generator import ir

    env = _envelope(report)
    bound = np.array(report["fixed"]["error_bound"]["tau"])
    disc = [(prog.body[int(t[1:])].args[0], e) for t, e in report["fixed"]["discontinuities"]]
    worst, used, saturated = np.zeros(len(bound)), 0, 0
    for _ in range(count):
        x = {k: rng.uniform(lo, hi) for k, (lo, hi) in env.items()}
        st, ps = c.initial_state(), law.initial_state()
        if "theta" in x:  # the same estimates in both: the C state's, rounded into its format
            c.set_theta(st, x["theta"])
            x["theta"] = ps[:] = c.theta(st)
        _, temps = ir.evaluate(prog, x, temps=True)
        if any(abs(temps[o.ref] if o.kind == "t" else x[o.ref][o.index]) <= e for o, e in disc):
            continue  # a sign within its own error of zero: the two may pick different sides
        got = c.step(st, x["q"], x["qd"], x["qr"], x["qdr"], x["qddr"])
        ref = law.step(ps, x["q"], x["qd"], x["qr"], x["qdr"], x["qddr"])
        worst = np.maximum(worst, np.abs(got - ref))
        saturated += int(st.saturation)
        used += 1
    ratio = float((worst / bound).max())
    ok = ratio <= 1.0 and saturated == 0 and used >= count // 2
    return Check("torques", ok, f"{used} envelope states, worst |fixed - double| {worst.max():.3g} N m = {ratio:.3g} of the "
                 f"computed bound; saturated in {saturated}")


PAYLOADS = (0.8, 1.0, 1.2)  # the fixed-point loops run at the ends and the middle of the default payload set


def _double_loops(law, traj, m) -> dict:
    """{payload scale: the double Python law's closed loop from 0.2 rad initial error}."""
    g = law.gains
    h = plant_step(g.dt)
    return {s: simulate(Plant(m, s), law.step, traj, float(traj.tf), g.dt, h, INITIAL_ERROR, state=law.initial_state()) for s in PAYLOADS}


@announced('fixed-point ranges')
def check_fixed_ranges(law, prog, doubles: dict, report: dict) -> Check:
    """The range analysis against what the closed loop shows: every temporary, at every sample of the double law's
    loops at payloads 0.8, 1 and 1.2, lies in its analysed interval (and every input in the envelope)."""
    from generator import ir

    lo = np.array([v["range"][0] for v in report["fixed"]["variables"]])
    hi = np.array([v["range"][1] for v in report["fixed"]["variables"]])
    env = _envelope(report)
    seen_lo, seen_hi, outside = np.full(len(lo), np.inf), np.full(len(lo), -np.inf), 0
    theta0 = law.initial_state()
    for run in doubles.values():
        for k in range(0, len(run.t), 5):
            x = {"q": run.q[k], "qd": run.qd[k], "qr": run.qr[k], "qdr": run.qdr[k], "qddr": run.qddr[k]}
            if len(theta0):  # the estimates the step at k started from
                x["theta"] = theta0 if k == 0 else run.states[k - 1]
            outside += sum(int(np.any(x[n] < env[n][0]) or np.any(x[n] > env[n][1])) for n in env)
            _, t = ir.evaluate(prog, x, temps=True)
            t = np.array(t)
            seen_lo, seen_hi = np.minimum(seen_lo, t), np.maximum(seen_hi, t)
    ok = outside == 0 and bool(np.all(seen_lo >= lo) and np.all(seen_hi <= hi))
    width = np.maximum(hi - lo, 1e-300)
    used = float(np.max((seen_hi - seen_lo) / width))
    return Check("ranges", ok, f"{len(lo)} variables inside their analysed ranges along the loops (largest share of a range "
                 f"used {used:.2g}); inputs outside the envelope at {outside} samples")


@announced('closed loop (fixed point)')
def check_fixed_loop(c: CController, law, traj, m, doubles: dict) -> Check:
    """The fixed-point controller in closed loop at payloads 0.8, 1 and 1.2: RMS |q_e| within 10 % of the
    double law's (`doubles`, from `_double_loops`), and no saturation."""
    g = law.gains
    h = plant_step(g.dt)
    worst, sat, parts = 0.0, 0, []
    for scale, b in doubles.items():
        st = c.initial_state()
        a = simulate(Plant(m, scale), c.step, traj, float(traj.tf), g.dt, h, INITIAL_ERROR, state=st)
        if a.diverged or b.diverged:
            return Check("closed loop", False, f"diverged at payload {scale}: fixed {a.diverged}, double {b.diverged}")
        ra, rb = float(np.sqrt(np.mean(a.qe**2))), float(np.sqrt(np.mean(b.qe**2)))
        worst = max(worst, abs(ra - rb) / rb)
        sat += int(st.saturation)
        parts.append(f"{ra:.4g}/{rb:.4g}")
    return Check("closed loop", worst <= 0.1 and sat == 0, f"RMS q_e fixed/double at payload 0.8, 1, 1.2: {', '.join(parts)} rad "
                 f"(worst {100 * worst:.2g} % apart, limit 10 %); saturated in {sat} runs")


@announced('firmware on the emulator')
def check_firmware(report: dict, d: Path, target: str) -> list[Check]:
    """The controller as firmware on the emulated target: its build (size, stack), the closed loop across the
    emulator boundary against the host build of the same C, and the instructions of one step. Each of the three
    is in the list whether it ran or not. The image is built in a temporary folder that goes with the check."""
    with tempfile.TemporaryDirectory(prefix="zetagen-fw-") as tmp:
        return _firmware_checks(report, d, target, Path(tmp))


def _firmware_checks(report: dict, d: Path, target: str, fw: Path) -> list[Check]:
    from firmware_sim.firmware import Firmware, FirmwareError, build, instructions, qemu_command

    prefix, scalar, n = report["prefix"], report["scalar"], report["n"]
    names = (f"{target} firmware", "firmware loop", "target instructions")
    try:
        img = build(d, prefix, scalar, n, target, out=fw)
    except FirmwareError as e:
        if e.missing:
            return [not_run(name, e.missing, str(e)) for name in names]
        return [Check(names[0], False, str(e))] + [Check(name, False, f"no image: {names[0]} failed") for name in names[1:]]
    out = [Check(names[0], True, f"text {img.text} B, data {img.data} B, bss {img.bss} B (with newlib and "
                 f"the message loop); step stack {img.stack} B")]
    if shutil.which("qemu-system-arm") is None:
        return out + [not_run(name, "qemu-system-arm") for name in names[1:]]
    if shutil.which("gcc") is None:  # the firmware loop runs against the host build, which cffi builds with gcc
        return out + [not_run(name, "gcc") for name in names[1:]]
    m, traj = _plant_of(report)
    host = CController(d, prefix, scalar)
    dt = float(report["dt"])
    if traj is None:
        out.append(not_run("firmware loop", "trajectory", "no trajectory to run along"))
        lim = m.robot.position_limits
        mid, z = lim.mean(axis=1), np.zeros(n)
        samples = [(mid + 0.05, z, mid, z, z), (lim[:, 0] + 0.05, z, lim[:, 0], z, z), (lim[:, 1] - 0.05, z, lim[:, 1], z, z)]
    else:
        h = plant_step(dt)
        try:
            with Firmware(qemu_command(img), scalar, n, host.frac) as fw:
                a = simulate(Plant(m), fw.step, traj, float(traj.tf), dt, h, INITIAL_ERROR)
            b = simulate(Plant(m), host.step, traj, float(traj.tf), dt, h, INITIAL_ERROR, state=host.initial_state())
            dq = float(np.abs(a.q - b.q).max()) if len(a.t) == len(b.t) else float("inf")
            tol = {"q": 0.0, "double": 1e-9, "float": 1e-3}[scalar]  # integers are exact; floating point differs in libm
            out.append(Check("firmware loop", dq <= tol, f"{len(a.t)} samples through qemu ({img.target}); max |q_fw - q_host| "
                             f"{dq:.2e} rad (limit {tol:g}); RMS q_e {np.sqrt(np.mean(a.qe**2)):.4g} rad"))
        except FirmwareError as e:
            out.append(Check("firmware loop", False, str(e)))
        qr, qdr, qddr = traj.sample(np.array([0.3, 0.6, 0.9]) * float(traj.tf))
        samples = [(qr[k] + 0.05, qdr[k], qr[k], qdr[k], qddr[k]) for k in range(3)]
    try:
        counts = instructions(img, host.frac, samples)
    except FirmwareError as e:
        return out + [Check("target instructions", False, str(e))]
    return out + [check_instructions(counts, len(samples), report, dt, img.target)]


def check_instructions(counts: list[int], expected: int, report: dict, dt: float, target: str) -> Check:
    """The traced instructions of each step (`firmware.instructions`) between two bounds that do not come from
    the trace.

    Below: half the step's multiplications, divisions, square roots and sines/cosines in report.json (for
    fixed point its multiplications and table lookups); for double and float with libm the instrumented host
    build confirms the step executes them, for fixed point and the sine table the count is the generator's
    static one. One Thumb-2 instruction does at most one of them: a multiply-accumulate is one multiplication,
    a call one sine, a load one table entry; the additions, which a fused multiply-add or a shifted operand
    absorbs, and negations, which fold into both, are not counted. The half leaves room for what the
    compiler may still merge: a multiplication the IR's CSE left duplicated (0 to 2 measured on the
    bartoszewicz3 and PUMA 560 laws), or constant factors folded together in integer code. A trace that lost part of the step fails.
    Above: the sampling period. The Cortex-M3/M4 retire at most one instruction per cycle, so a step of N
    instructions takes at least N cycles; more than T_s x the clock cycles cannot meet T_s on the class of part
    the control-rate figure assumes (firmware.CLOCKS_HZ: 168 MHz for the M4F, 72 MHz for the M3). Passing is necessary, not sufficient: wait states and multi-cycle
    instructions (a 14-cycle vdiv, soft-float calls) add cycles the trace does not show.

    counts: instructions per step (one per sample); expected: how many samples were sent; dt: T_s in s; target: a
    key of firmware.TARGETS."""
    from firmware_sim.firmware import CLOCK_PARTS, CLOCKS_HZ

    clock = CLOCKS_HZ[target]

    if report["scalar"] == "q":
        kinds = ("mul", "lut")
        ops = report["fixed"]["ops"]
    else:
        kinds = ("mul", "div", "sqrt", "sin", "cos")
        ops = report["ops"]
    counted = sum(ops[k] for k in kinds)
    low = max(1, counted // 2)
    budget = dt * clock  # cycles in one sampling period
    if len(counts) != expected:
        return Check("target instructions", False, f"{len(counts)} steps found in the trace for {expected} samples")
    worst = max(counts)
    ok = min(counts) >= low and worst <= budget
    return Check("target instructions", ok, f"{', '.join(map(str, counts))} per step (exact, traced); at least {low} "
                 f"(half of report.json's {counted} {'/'.join(kinds)}), at most {budget:.0f} (T_s = {dt * 1e3:g} ms at "
                 f"{CLOCK_PARTS[target]}, one instruction per cycle at best): the worst step needs "
                 f"{100 * worst / budget:.2g} % of T_s or more, {clock / worst / 1e3:.1f} kHz at most")


def table(checks: list[Check]) -> str:
    """One row per check: pass, FAIL or "not run", its name and detail."""
    width = max(len(c.name) for c in checks)
    rows = []
    for c in checks:
        verdict = {"pass": "pass", "fail": "FAIL", "not run": "not run"}[c.outcome]
        rows.append(f"{verdict:<7} {c.name:<{width}}  {c.detail}")
    return "\n".join(rows)


@announced('mujoco loop')
def check_mujoco_loop(c, law, traj, m, scalar: str, trig: str = "libm") -> Check:
    """`verify --plant mujoco`: the compiled controller `c` in closed loop from 0.2 rad error along `traj`, against
    MuJoCo and against the RK4 plant; a Check named "mujoco loop".

    The two loops may differ by the RK4 plant's step error, measured by Richardson (e_h = 16/15 |q_h - q_h/2|,
    MuJoCo's own at a tenth of the step being 1e-4 of it): 2 |q_h - q_h/2| allows for that error not yet being
    asymptotic, 1e-12 rad for rounding. That is the limit for a double controller whose torque is a Lipschitz
    function of the state (the exact laws, a boundary layer in place of sign). One that is not (a sign term,
    float or fixed-point rounding, a sine table) turns a difference of that size into one of the size its own
    rounding makes, which the "closed loop" check bounds (C against Python on the same plant,
    `check_closed_loop`): there the larger of the two is the limit.
    """
    from firmware_sim.mujoco_plant import TIMESTEP, MujocoPlant

    traj = _loop_trajectory(m, traj)
    if traj is None:
        return not_run("mujoco loop", "trajectory", "a workspace model of a robot without a shipped trajectory")
    g = law.gains
    h = plant_step(g.dt)
    t_final = float(traj.tf)
    runs = {}
    for key, plant, step in (("rk4", Plant(m), h), ("rk4/2", Plant(m), h / 2), ("mujoco", MujocoPlant(m), h)):
        runs[key] = simulate(plant, c.step, traj, t_final, g.dt, step, INITIAL_ERROR, state=c.initial_state())
    if any(r.diverged for r in runs.values()):
        which = ", ".join(k for k, r in runs.items() if r.diverged)
        return Check("mujoco loop", False, f"diverged against {which} (see the sampled-data check)")
    a, b, mj = runs["rk4"], runs["rk4/2"], runs["mujoco"]
    step_error = float(np.abs(a.q - b.q).max())
    smooth = getattr(law, "name", "") in ("exact", "exact-adaptive", "simplified") or getattr(law, "boundary_layer", None) is not None
    rounding = 1e-2 if scalar in ("float", "q") else 1e-3 if trig == "lut" else 0.0 if smooth else 1e-6
    limit = max(2 * step_error + 1e-12, rounding)
    dq = float(np.abs(mj.q - a.q).max())
    rms = lambda r: float(np.sqrt(np.mean(r.qe**2)))
    return Check("mujoco loop", dq <= limit,
                 f"max |q_MuJoCo - q_RK4| {dq:.2e} rad (limit {limit:.2g}; RK4 step error {step_error:.2e}); RMS q_e "
                 f"{rms(mj):.4g} vs {rms(a):.4g} rad (MuJoCo {TIMESTEP:g} s RK4 steps, {t_final:g} s)")


@announced('reference')
def check_reference(c, traj, report: dict) -> Check:
    """The "reference" check (a controller generated with --reference): `refcheck.compare` within `refcheck.tolerance`
    everywhere."""
    from firmware_sim.refcheck import compare

    r = compare(c, traj, float(report["dt"]))
    ok = max(r["ratio"].values()) <= 1.0 and not r["outside_bad"]
    e = r["max_error"]
    detail = (f"{report['prefix']}_reference against trajectory {traj.name} at {r['samples']} times (every T_s and "
              f"breakpoint): max |error| q {e['q']:.2g} rad, qd {e['qd']:.2g} rad/s, qdd {e['qdd']:.2g} rad/s^2, "
              f"{max(r['ratio'].values()):.2g} of what rounding allows")
    if r["outside_bad"]:
        detail += f"; outside [0, t_f] not the end at rest at t = {', '.join(repr(x) for x in r['outside_bad'])}"
    else:
        detail += "; the end held at rest outside [0, t_f]"
    return Check("reference", ok, detail)


@announced('realistic loop')
def check_realistic(report_json: dict, directory, imp=None, tolerance: float | None = None) -> Check:
    """The "realistic loop" check: the compiled controller on the realistic loop (`firmware_sim.realistic`, the
    `Imperfections` imp; default: the defaults), its tracking within `tolerance` (default realistic_report.TOLERANCE)
    and its margins."""
    from firmware_sim.realistic import Imperfections
    from firmware_sim.realistic_report import TOLERANCE, report

    tolerance = TOLERANCE if tolerance is None else tolerance
    law, m, traj = rebuild(report_json)
    traj = _loop_trajectory(m, traj)
    if traj is None:
        return not_run("realistic loop", "trajectory", "a workspace model of a robot without a shipped trajectory")
    if shutil.which("gcc") is None:
        return not_run("realistic loop", "gcc")
    try:
        c = CController(directory, report_json["prefix"], report_json["scalar"])
    except Exception as e:  # code that does not build: the host build check says why
        return Check("realistic loop", False, f"no host build: {str(e).splitlines()[0] if str(e) else type(e).__name__}")
    imp = filter_of(report_json, Imperfections() if imp is None else imp)
    r = report(m, c, report_json["law"], law.gains, traj, imp, tolerance=tolerance, with_margins=True)
    s = r.summary
    head = "DIVERGED" if s.diverged else (f"RMS q_e {s.rms_error:.3g} rad, max |q_e| last second {s.max_error_final_second:.3g} rad "
                                          f"(tolerance {tolerance:g})")
    sat = (f"saturated {r.saturation_time:.3g} s" if np.isfinite(r.limits).any() and r.imperfections.saturation
           else "no saturation (no limits.effort)" if r.imperfections.saturation else "saturation off")
    if c.encoder_a is not None and imp.velocity != "exact":  # realistic_report.loop leaves the filter to the C
        head = f"{report_json['prefix']}_step_encoder given the encoder's q alone: " + head
    return Check("realistic loop", r.passed, f"{head}; chattering {s.chattering:.3g} N m/s; {sat}; margins: "
                 + "; ".join(mg.text() for mg in r.margins))


# The two loops of "realistic C" run the same compiled P_step on the same readings; they differ only in where qd is
# formed. In double the C's filter is Encoder.read's operations in its order (sensing), so the runs agree to the
# last bit unless the compiler contracts a y + (1 - a) u into a fused multiply-add (1 ulp of qd a step, ~1e-16
# relative, which the loop keeps far below 1e-9 rad unless it moves an encoder reading across a count boundary:
# 2.4e-5 rad at 2^18 counts/rev, which this limit would catch). In float the C filters in float and the Python
# loop in double: qd differs by float rounding (6e-8 relative), and the loop's q by what the "closed loop" check
# allows float (1e-2 rad).
REALISTIC_C_TOLERANCE = {"double": 1e-9, "float": 1e-2}


@announced('realistic C')
def check_realistic_c(c: CController, m, traj, report: dict) -> Check:
    """The "realistic C" check (a controller generated with --velocity-filter): the realistic loop (the default
    imperfections, its filter the C's) run twice with the compiled controller: the C given the encoder's q alone
    (P_step_encoder: its own filter and clamp) and the Python loop's filter and drive feeding P_step. The runs'
    q, the velocity estimates and the saturated samples must agree (REALISTIC_C_TOLERANCE)."""
    from firmware_sim import realistic
    from firmware_sim.realistic import Imperfections

    traj = _loop_trajectory(m, traj)
    if traj is None:
        return not_run("realistic C", "trajectory", "a workspace model of a robot without a shipped trajectory")
    dt = float(report["dt"])
    imp = filter_of(report, Imperfections()).at(dt)
    p = realistic.plant(m, traj, imp)
    h = plant_step(dt)
    runs = [realistic.simulate(p, c.step, traj, imp, float(traj.tf), dt, h, INITIAL_ERROR, state=c.initial_state(),
                               drive=own, clamped=c.torque_saturated if c.clamps else None) for own in (c, None)]
    a, b = runs
    if a.diverged or b.diverged or len(a.t) != len(b.t):
        return Check("realistic C", False, f"diverged: C's filter {a.diverged}, Python's {b.diverged}")
    dq = float(np.abs(a.q - b.q).max())
    dv = float(np.abs(a.qdm - b.qdm).max() / max(1.0, np.abs(b.qdm).max()))
    same_sat = bool(np.array_equal(a.saturated, b.saturated))
    tol = REALISTIC_C_TOLERANCE[report["scalar"]]
    cut = report["drive"]["velocity_filter"]["cutoff_hz"]
    what = "the raw difference" if cut == "none" else f"the filter at {cut:g} Hz"
    sat = (f"saturated samples {'the same' if same_sat else 'DIFFER'} ({int(a.saturated.any(axis=1).sum())} in the C's run)"
           if c.clamps else "no limits.effort")
    return Check("realistic C", dq <= tol and (same_sat or report["scalar"] != "double"),
                 f"{report['prefix']}_step_encoder ({what}) against the Python loop's filter over {len(a.t)} samples: "
                 f"max |q_C - q_Python| {dq:.2e} rad (limit {tol:g}), qd estimates {dv:.2e} apart (relative); {sat}")


def filter_of(report: dict, imp):
    """imp with the velocity filter of the generated C (report.json's "drive"), when it has one and imp does not
    read qd exactly: a controller that filters the encoder itself runs the realistic loop with its own filter."""
    from dataclasses import replace as dc_replace

    f = (report.get("drive") or {}).get("velocity_filter")
    if f is None or imp.velocity == "exact":
        return imp
    cut = f["cutoff_hz"]
    return dc_replace(imp, velocity="difference", cutoff=None) if cut == "none" else dc_replace(imp, velocity="filtered", cutoff=float(cut))
