"""Emitting a controller: a law lowered to the IR, printed to C through the templates, with its report.

Files, for prefix P: P.h and P.c (the controller), P.mk and P.cmake (build
snippets), report.json. Regenerating from the same inputs gives the same bytes.
"""
from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import cache
from .version import __version__
from .control import SimplifiedLaw
from .lowering import TABLES, Built, build
from .errors import InputError
from .fixed import FixedPrinter, analyse, envelope, lut_error, quantise
from .ir import CYCLES, KINDS
from .printer import Printer
from .drive import Drive
from .package import FORMS, evaluates_basis, readme
from .report import environment

_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,30}")


# The prefix names the files P.h, P.c and the CMake target P, and begins every symbol. Refused: C99's keywords;
# the headers of C99 and POSIX (P.mk and P.cmake put P's folder on the include path, so <math.h> in P.c or in
# the caller's code would find P's math.h; compared ignoring case, for file systems that do); the C library's
# functions and objects (C99 7), main, and what the build scripts link (libm, libc: `target_link_libraries(m
# PUBLIC m)`); CMake's reserved target names (policy CMP0037).
C_KEYWORDS = frozenset("""auto break case char const continue default do double else enum extern float for goto if inline int
long register restrict return short signed sizeof static struct switch typedef union unsigned void volatile while _Bool
_Complex _Imaginary""".split())
C_HEADERS = frozenset("""assert complex ctype errno fenv float inttypes iso646 limits locale math setjmp signal stdarg stdbool
stddef stdint stdio stdlib string tgmath time wchar wctype aio cpio dirent dlfcn fcntl fmtmsg fnmatch ftw glob grp iconv
langinfo libgen monetary mqueue ndbm netdb nl_types poll pthread pwd regex sched search semaphore spawn strings
stropts sys syslog tar termios trace ulimit unistd utime utmpx wordexp alloca malloc memory features endian""".split())
C_LIBRARY = frozenset("""main abort abs acos acosh asctime asin asinh assert atan atan2 atanh atexit atof atoi atol atoll bsearch
btowc cabs cacos calloc carg casin catan cbrt ccos ceil cexp cimag clearerr clock clog conj copysign cos cosh cpow cproj creal
csin csqrt ctan ctime difftime div erf erfc errno exit exp exp2 expm1 fabs fclose fdim feof ferror fflush fgetc fgetpos fgets
floor fma fmax fmin fmod fopen fprintf fputc fputs fread free freopen frexp fscanf fseek fsetpos ftell fwrite getc getchar
getenv gets gmtime hypot ilogb imaxabs imaxdiv isalnum isalpha isblank iscntrl isdigit isgraph islower isprint ispunct isspace
isupper isxdigit labs ldexp ldiv lgamma llabs lldiv llrint llround localeconv localtime log log10 log1p log2 logb longjmp
lrint lround malloc mblen mbstowcs mbtowc memchr memcmp memcpy memmove memset mktime modf nan nearbyint nextafter nexttoward
perror pow printf putc putchar puts qsort raise rand realloc remainder remove remquo rename rewind rint round scalbln scalbn
scanf setbuf setjmp setlocale setvbuf signal sin sinh snprintf sprintf sqrt srand sscanf stderr stdin stdout strcat strchr
strcmp strcoll strcpy strcspn strerror strftime strlen strncat strncmp strncpy strpbrk strrchr strspn strstr strtod strtof
strtok strtol strtold strtoll strtoul strtoull strxfrm system tan tanh tgamma time tmpfile tmpnam tolower toupper trunc ungetc
va_arg va_copy va_end va_start vfprintf vprintf vsnprintf vsprintf wcslen wcstombs wctomb m c gcc pthread rt dl""".split())
CMAKE_TARGETS = frozenset("""all ALL_BUILD clean edit_cache help install INSTALL install_local install_strip list_install_components
package PACKAGE package_source preinstall rebuild_cache RUN_TESTS test ZERO_CHECK""".split())


def prefix_problem(prefix: str) -> str | None:
    """Why `prefix` cannot name a controller, or None when it can."""
    if not _IDENT.fullmatch(prefix or ""):
        return "a C identifier of at most 31 characters (letters, digits, _)"
    if prefix.startswith("_"):
        return "a name without a leading _ (reserved to the implementation at file scope, C99 7.1.3)"
    if prefix in C_KEYWORDS:
        return "a name that is not a C keyword"
    if prefix.lower() in C_HEADERS:
        return f"a name other than a C or POSIX header's (P.mk and P.cmake put {prefix}.h on the include path, where it would hide <{prefix.lower()}.h>)"
    if prefix in C_LIBRARY:
        return "a name other than the C library's (its functions and objects, main, and the libraries the build links: m, c)"
    if prefix in CMAKE_TARGETS:
        return "a name other than the targets CMake reserves (all, clean, test, ...)"
    return None


def check_prefix(prefix: str, source: str = "command line") -> str:
    why = prefix_problem(prefix)
    if why is not None:
        raise InputError(source, "--prefix", prefix, why)
    return prefix


def default_prefix(robot_name: str) -> str:
    """The robot's name as a prefix; zg_ before it when it does not start a C identifier or cannot be a prefix."""
    p = re.sub(r"[^A-Za-z0-9_]", "_", robot_name)[:31]
    return p if prefix_problem(p) is None else ("zg_" + p)[:31]


@dataclass
class Generated:
    prefix: str
    files: dict[str, str]  # file name -> text
    report: dict
    built: Built


def _digest(parts: dict) -> str:
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=lambda a: np.asarray(a).tolist()).encode()).hexdigest()


def _ops_line(ops: dict) -> str:
    return ", ".join(f"{k} {ops[k]}" for k in KINDS) + f"; total {ops['total']}"


def render(law, law_name: str, scalar: str = "double", prefix: str | None = None, trajectory=None,
           exact_ops: dict | None = None, built: Built | None = None, selection: dict | None = None,
           trig: str = "libm", envelope_q: dict | None = None, tables: str = "auto", reference: bool = False,
           record: dict | None = None, velocity_filter: float | str | None = None) -> Generated:
    """Lower the law, print it, and prepare every file and the report (nothing is written).

    trajectory: the one the law was designed along (recorded for `verify`; None over the
    workspace); exact_ops: the report's `ops_exact` (default: the law's own counts);
    built: the law already lowered (`lowering.build`), if the caller has it;
    selection: how a pruned controller was picked (`zetagen generate --budget`), for the report;
    trig: "libm" or "lut" (a sine table; fixed point always uses one); envelope_q: the fixed-point
    operating envelope {input: (lo (n,), hi (n,))} (default: `fixed.envelope` of the trajectory);
    tables: the basis form as table stages, "auto" (above `lowering.TABLE` nonzeros), "always" or
    "never" (fixed point is always straight-line: its range analysis is per statement);
    reference: also P_reference(t, qr, qdr, qddr), the trajectory in C (`generator.reference`; double or float);
    record: more entries for report.json (the pipeline's spec and its digest);
    velocity_filter: also P_step_encoder, which takes q alone and estimates qd by the backward difference through a
    first-order filter at this cutoff (Hz; "none": the raw difference; None: off), `drive.Drive`. Where the robot
    file gives limits.effort, the step clamps tau to it and reports it in its state (always: `sensing`).
    """
    m = law.model if hasattr(law, "model") else law.simplified.model
    prefix = check_prefix(prefix or default_prefix(m.robot.name))
    if tables not in TABLES:
        raise InputError("command line", "--tables", tables, " or ".join(TABLES))
    if scalar == "q":
        tables = "never"
    drive = Drive.of(m.robot, law.gains.dt, velocity_filter)
    if drive.filtered and scalar == "q":
        raise InputError("command line", "--velocity-filter", velocity_filter, "off with --scalar q (the filter runs in "
                         "double or float; a fixed-point part passes qd to P_step)")
    ref = None
    if reference:
        from . import reference as refc

        refc.check(trajectory, scalar)
        ref = refc.build(trajectory)
    built = built if built is not None else build(law, prefix + "_step", tables)
    prog = built.program
    g = law.gains
    real = f"{prefix}_real"
    names = {"q": "q", "qd": "qd", "qr": "qr", "qdr": "qdr", "qddr": "qddr", "theta": "s->theta"}
    targets = {"tau": "tau", "theta_next": "theta_next"}
    fixed = None
    if scalar == "q":
        if trajectory is None:
            raise ValueError("fixed point: the range analysis needs the trajectory (its envelope); not over the workspace")
        plan = analyse(prog, envelope(law, trajectory) if envelope_q is None else envelope_q)
        fixed = FixedPrinter(plan, prefix, names)
        body, writes, helpers = fixed.body(), fixed.writes(targets), fixed.helpers()
        includes = ["stdint.h"]
    else:
        printer = Printer(scalar, real, names, trig, prefix)
        printer.extra_calls = ref.calls() if ref is not None else ()
        body, writes, helpers = printer.body(prog), printer.writes(prog, targets), printer.helpers(prog) + printer.parts(prog)
        includes = printer.includes(prog)
    trig = "lut" if scalar == "q" else trig
    simplified = getattr(law, "simplified", None)
    if simplified is not None:
        basis = [m.basis[l] for l in simplified.used_functions()]
        zeta_out = simplified.zeta
    else:
        # the exact laws' recursions and Lagrange-Euler forms evaluate no phi_l: the header lists none of them
        basis = list(m.basis) if evaluates_basis(built.form) else []
        zeta_out = m.p
    ops = prog.ops()
    for k, v in drive.clamp_ops().items():  # the clamp's comparisons are the step's too
        ops[k] += v
        ops["total"] += v
    ops["cycles"] = prog.cycles() + sum(CYCLES[k] * v for k, v in drive.clamp_ops().items())
    pruning = None
    if simplified is not None and "pruning" in simplified.bounds:
        pruning = dict(simplified.bounds["pruning"], rho="constant" if law.rho_max is not None else "state")
    traj_id = None
    if trajectory is not None:
        t = np.linspace(0.0, float(trajectory.tf), 101)
        traj_id = [trajectory.name, float(trajectory.tf), hashlib.sha256(np.round(np.hstack(trajectory.sample(t)), 12).tobytes()).hexdigest()]
    inputs = {"version": __version__, "robot": m.robot.digest, "law": law_name, "zeta": zeta_out, "scalar": scalar, "prefix": prefix,
              "dt": g.dt, "W": g.W, "Pqq": g.Pqq, "Omega": g.Omega, "Ptheta": np.asarray(g.ptheta_spec, dtype=float),
              "boundary_layer": getattr(law, "boundary_layer", None), "payload_range": g.payload_range, "trajectory": traj_id,
              "domain": getattr(simplified, "domain", None), "pruning": pruning, "trig": trig,
              "dc1": getattr(law, "dc1", None), "tables": tables}
    if ref is not None:  # only then: the digest of a controller without it stays what it was
        inputs["reference"] = trajectory.digest.hex()
    if drive.report() is not None:  # likewise (a robot without limits.effort, no filter)
        inputs["drive"] = drive.report()
    if g.integral > 0:  # likewise (the paper's laws have none)
        inputs["integral"] = [float(g.integral), float(g.integral_limit)]
    digest = _digest(inputs)
    ntheta = built.state_size
    if fixed is not None:
        ftheta = fixed.plan.input_frac.get("theta", 0)
        theta0 = [f"INT32_C({quantise(v, ftheta)})," for v in built.state_init]
    else:
        theta0 = [printer.constant(v) + "," for v in built.state_init]
    # what the state holds, for its member's comment and its initial value's: the shift, the estimates or both
    k = int(getattr(law, "dynamic_state", 0))
    held = [("the integral's reference shift w (rad, one per joint)", "no shift")] if k else []
    held += [("the adaptive estimates", "the initial parameter estimates")] if ntheta > k else []
    members = [f"{real} theta[{ntheta}]; /* {', then '.join(a for a, _ in held)} */"] if ntheta else []
    if fixed is not None:
        members.append("uint32_t saturation; /* set to 1 when an input lay outside the envelope (clamped) or a value saturated; the caller clears it */")
    init = ["s->saturation = 0u;"] if fixed is not None else ([] if ntheta else ["s->reserved = 0;"])
    if fixed is not None:
        ftau = fixed.plan.output_frac["tau"]
        # the limit in tau's Q format, within int32 (a limit beyond it: the step saturates there first)
        constant = lambda v: f"INT32_C({max(-2147483647, min(2147483647, quantise(v, ftau)))})"  # noqa: E731
    else:
        constant = printer.constant
    members += drive.members(real)
    init = [line for line in init if line != "s->reserved = 0;" or not members] + drive.init_lines(constant)
    # form_name: ASCII, as all of the C is
    ctx = {
        "version": __version__, "prefix": prefix, "macro": prefix.upper(), "guard": prefix.upper() + "_H", "robot": m.robot.name,
        "n": m.n, "law": law_name, "zeta": zeta_out, "scalar": scalar, "dt": repr(float(g.dt)), "form": built.form, "digest": digest,
        "basis": basis, "basis_form": evaluates_basis(built.form), "form_name": FORMS.get(built.form, built.form).replace("–", "-"), "ops_line": _ops_line(ops), "ntheta": ntheta,
        "state_init_comment": "initial state: " + ", then ".join(b for _, b in held) if k else "initial parameter estimates",
        "state_members": members or ["int reserved; /* this law keeps no state */"], "init_lines": init,
        "theta0_rows": [" ".join(theta0[i : i + 4]) for i in range(0, len(theta0), 4)],
        "body": body, "writes": writes, "helpers": helpers, "includes": includes,
        "fixed": fixed is not None,
        "fixed_formats": [] if fixed is None else list(fixed.plan.input_frac.items()) + list(fixed.plan.output_frac.items()),
        "reference": [] if ref is None else [""] + refc.lines(ref, prefix, scalar),
        "reference_doc": [] if ref is None else refc.documentation(ref, prefix),
        "reference_decl": [] if ref is None else [refc.declaration(prefix, m.n)],
        "drive_state": bool(drive.clamped),  # the clamp writes s in the step
        "drive_stdint": fixed is None and bool(drive.clamped or drive.filtered),
        "clamp": drive.clamp_lines(constant),
        "encoder": drive.encoder_functions(prefix, real, constant),
        "drive_decl": drive.declarations(prefix, real),
        "drive_doc": drive.documentation(prefix, prefix.upper()),
        "drive_defines": [] if not drive.filtered else [f"#define {prefix.upper()}_VELOCITY_A {constant(drive.a).replace(f'{prefix.upper()}_LIT', '')}"],
    }
    env = environment()
    files = {f"{prefix}.h": env.get_template("controller.h.j2").render(**ctx),
             f"{prefix}.c": env.get_template("controller.c.j2").render(**ctx),
             f"{prefix}.mk": env.get_template("controller.mk.j2").render(**ctx),
             f"{prefix}.cmake": env.get_template("controller.cmake.j2").render(**ctx)}
    report = {
        "zetagen": __version__, "robot": m.robot.name, "n": m.n, "p": m.p, "zeta": zeta_out, "law": law_name, "scalar": scalar,
        "prefix": prefix, "dt": g.dt, "digest": digest, "form": built.form, "candidates": built.candidates,
        "gains": {"W": g.W.tolist(), "Pqq": g.Pqq.tolist(), "Omega": g.Omega.tolist(), "P12": g.P12.tolist(),
                  "Ptheta": np.asarray(g.ptheta_spec, dtype=float).tolist(), "boundary_layer": getattr(law, "boundary_layer", None),
                  "payload_range": list(g.payload_range),
                  **({"integral": float(g.integral), "integral_limit": float(g.integral_limit)} if g.integral > 0 else {})},
        "selected": [m.basis[l] for l in simplified.selected] if simplified is not None else [],
        "basis_evaluated": basis, "trajectory": _where(trajectory) if trajectory is not None else None,
        "robot_file": _where(m.robot),
        "model": cache.fingerprint(m.decomposition, m.n),  # which decomposition the C was printed from, for verify
        "domain": getattr(simplified, "domain", None),
        "bounds": _bounds(law, m), "state_size": ntheta, "ops": ops, "ops_exact": exact_ops if exact_ops is not None else ops,
        "files": sorted([*files, "README.md"]) + ["report.json"], "pruning": pruning, "selection": selection,
        "fixed": None if fixed is None else _fixed_report(fixed, drive.clamp_ops()), "trig": trig, "dc1": getattr(law, "dc1", None),
        "tables": tables, **(record or {}),
    }
    if ref is not None:
        report["reference"] = ref.summary(prefix)
    if drive.report() is not None:
        report["drive"] = drive.report()
    report["joints"] = _joints(m.robot)
    report["error_set"] = _error_set(getattr(law, "errors", None))
    files["README.md"] = readme(report)
    files["report.json"] = report_text(report)
    return Generated(prefix, files, report, built)


def report_text(report: dict) -> str:
    """report.json's text: the same bytes for the same report."""
    return json.dumps(report, indent=2, sort_keys=True) + "\n"


def _fixed_report(fp: FixedPrinter, extra: dict | None = None) -> dict:
    """Formats, ranges, headroom and error bounds of a fixed-point step, and its operation counts (with `extra`:
    the clamp's comparisons)."""
    plan = fp.plan
    counts = dict(fp.counts)
    for k, v in (extra or {}).items():
        if v:
            counts[k] = counts.get(k, 0) + v
    head = plan.headroom()
    return {
        "inputs": plan.input_frac, "outputs": plan.output_frac,
        "envelope": {k: [lo.tolist(), hi.tolist()] for k, (lo, hi) in plan.envelope.items()},
        "error_bound": {k: v.tolist() for k, v in plan.output_error.items()},
        "discontinuities": [[f"t{t}", e] for t, e in plan.discontinuities],
        "lut": {"bits": plan.lut_bits, "entries": 2**plan.lut_bits + 1, "max_error": lut_error(plan.lut_bits)},
        "variables": [{"name": f"t{i.out}", "op": i.op, "range": list(r), "frac": f, "headroom_bits": h}
                      for i, r, f, h in zip(plan.program.body, plan.ranges, plan.frac, head)],
        "min_headroom_bits": min(head, default=float("inf")),
        "ops": dict(counts, total=sum(counts.values())),
    }


def _joints(robot) -> list[dict]:
    """Each joint's name, kind and the limits a controller's bounds and clamp assume (rad or m, per s, N m or N)."""
    return [{"name": j.name, "kind": j.kind, "position": [float(j.position_limits[0]), float(j.position_limits[1])],
             "velocity": float(j.velocity_limit), "effort": None if j.effort_limit is None else float(j.effort_limit)}
            for j in robot.joints]


def _error_set(errors) -> dict | None:
    """E_q (Eqs. 41-43), the tracking-error set a simplified law's bounds are taken over: V_max, the largest |q_e,i| in
    it (rad or m, (n,)), Eq. 43's ratio (meant << 1) and the adaptive laws' parameter term; None without one."""
    if errors is None:
        return None
    return {"V_max": float(errors.V_max), "radius": [float(r) for r in errors.radius], "margin": float(errors.margin),
            "V_theta": float(errors.V_theta), "payload": None if errors.payload is None else [float(x) for x in errors.payload]}


def _where(thing) -> str:
    """A shipped robot's or trajectory's name, or the absolute path of its file (what `verify` reloads)."""
    src = thing.source
    return thing.name if src.endswith("(shipped)") else str(Path(src).resolve())


def _bounds(law, m) -> dict | None:
    if not isinstance(law, SimplifiedLaw):
        return None
    s = law.simplified
    # "alpha": Eq. 9's proved bounds, "alpha_found": the largest values their searches evaluated
    return {"alpha": {m.coefficients[r]: float(s.bounds["alpha"][r]) for r in s.simplified},
            "alpha_found": {m.coefficients[r]: float(s.bounds["alpha_found"][r]) for r in s.simplified},
            **{key: {m.coefficients[r]: float(s.bounds[key][r]) for r in s.simplified}
               for key in ("Dalpha", "Dalpha_found", "payload", "payload_found") if key in s.bounds},
            "D": law.dD.tolist(), "C": law.dC.tolist(), "G": law.dG.tolist(), "B": law.dB.tolist(), "k": law.k,
            "rho_max": None if law.rho_max is None else law.rho_max.tolist(),
            "source": s.bounds.get("source")}


def exact_ops(law) -> dict:
    """The operation counts of the exact law (Eq. 16) with the same gains, in its cheapest form: `ops_exact`."""
    from .lowering import cheapest_exact

    m = law.model if hasattr(law, "model") else law.simplified.model
    _, built = cheapest_exact(m, law.gains)
    ops = built.program.ops()
    ops["cycles"] = built.program.cycles()
    return ops


def write(gen: Generated, out: str | Path, field: str = "--out") -> list[Path]:
    """Write every file into the folder `out` (`outputs.staged`: written beside it, then moved in, each file
    whole); a path that cannot be written is an InputError for `field`."""
    from .outputs import staged

    out = Path(out)
    with staged(out, field) as tmp:
        for name, text in gen.files.items():
            try:
                (tmp / name).write_text(text, encoding="utf-8")
            except OSError as e:
                raise InputError("command line", field, str(out), f"a folder zetagen can write ({e.strerror})") from None
    return [out / name for name in gen.files]
