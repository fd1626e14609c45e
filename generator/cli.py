"""The `zetagen` command line."""
from __future__ import annotations

import argparse
import shlex
import signal
import sys
from pathlib import Path


from .version import __version__
from .control.factory import INITIAL_ERROR
from .errors import InputError


def _models(args: argparse.Namespace) -> None:
    from .robot import load_robot, shipped_robots

    for name in shipped_robots():
        r = load_robot(name)
        print(f"{name:<16} n={r.n}  {r.description}")


def _inspect(args: argparse.Namespace) -> None:
    from .model import exact_model
    from .report import inspect_json, inspect_text

    m = exact_model(args.robot)
    sys.stdout.write(inspect_json(m) if args.json else inspect_text(m))


def _positive_floats(text: str, field: str, count: int | None = None) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if not values or (count is not None and len(values) != count) or not all(v >= 0 and v < float("inf") for v in values):
        what = {None: "a number >= 0 or one per joint, comma-separated", 1: "a number >= 0"}.get(count, f"{count} comma-separated numbers >= 0")
        raise InputError("command line", field, text, what)
    return values


def _simplify(args: argparse.Namespace) -> None:
    from .bounds import attach, error_set
    from .model import exact_model
    from .report import simplify_json, simplify_text
    from .simplify import simplify
    from .trajectory import default_trajectory, load_trajectory

    m = exact_model(args.robot)
    if not 1 <= args.zeta <= m.p:
        raise InputError("command line", "--zeta", args.zeta, f"an integer in 1..{m.p} (p for {m.robot.name})")
    traj = None
    if args.workspace:
        if args.trajectory is not None:
            raise InputError("command line", "--trajectory", args.trajectory, "no trajectory with --workspace")
        if args.initial_error is not None:
            raise InputError("command line", "--initial-error", args.initial_error, "a trajectory (Eq. 10 is along one); not --workspace")
    else:
        name = args.trajectory
        if name is None:
            if m.robot.source.endswith("(shipped)"):
                name = default_trajectory(m.robot.name)
            else:
                raise InputError("command line", "--trajectory", "(missing)", "a trajectory file for a robot that is not shipped")
        traj = load_trajectory(name, m.robot)
    errors = None
    if args.initial_error is not None:
        qe0 = _positive_floats(args.initial_error, "--initial-error")
        qde0 = _positive_floats(args.initial_velocity_error, "--initial-velocity-error")
        for field, v in (("--initial-error", qe0), ("--initial-velocity-error", qde0)):
            if len(v) not in (1, m.n):
                raise InputError("command line", field, ",".join(map(str, v)), f"one number or {m.n} (one per joint)")
        errors = error_set(m, traj.sample(0.0)[0], qe0 if len(qe0) > 1 else qe0[0], qde0 if len(qde0) > 1 else qde0[0])
    payload = None
    if args.payload is not None:
        low, high = _positive_floats(args.payload, "--payload", 2)
        if not 0 < low <= 1 <= high:
            raise InputError("command line", "--payload", args.payload, "LOW,HIGH with 0 < LOW <= 1 <= HIGH (scales of the last link's mass)")
        payload = (low, high)
    fu = _positive_floats(args.friction_uncertainty, "--friction-uncertainty", 1)[0]
    s = attach(simplify(m, args.zeta, traj, workspace=args.workspace, per_coefficient=args.per_coefficient),
               errors=errors, payload=payload, friction_uncertainty=fu)
    sys.stdout.write(simplify_json(s, traj, errors, payload, fu) if args.json else simplify_text(s, traj, errors, payload, fu))


DEFAULT_DT = 0.01  # s: T_s where neither --dt nor a gains file gives one
NO_INTEGRAL = "no integral action (k_i = 0: the paper's laws as they stand; default k_i = lambda', docs/realistic-loop.md)"


def _gains(args: argparse.Namespace, n: int, m=None, traj=None):
    """The gains of --gains: a TOML file, `paper` (the paper's printed W = 40I, P_qq = 4I, Omega = I, also
    what no --gains gives) or `designed` (`control.design` for --dt and --settle along the trajectory)."""
    from .control import load_gains, make_gains

    from .control.gains import check_period, with_period

    if args.dt is not None:
        check_period(args.dt, "command line", "--dt")
    if args.gains == "designed":
        if traj is None:
            raise InputError("command line", "--gains", "designed", "a trajectory to design along (not --workspace)")
        return _designed(args, m, traj).gains
    g = load_gains(args.gains, n) if args.gains and args.gains != "paper" else make_gains(n)
    if args.dt is not None:
        g = with_period(g, args.dt)
    return g


def _designed(args: argparse.Namespace, m, traj, law: str | None = None):
    from .control.design import design

    settle = getattr(args, "settle", None)
    settle = 1.0 if settle is None else settle
    if not 0 < settle < float("inf"):
        raise InputError("command line", "--settle", settle, "a settling time > 0 in s")
    if args.dt is not None:
        from .control.gains import check_period

        check_period(args.dt, "command line", "--dt")
    law = law or getattr(args, "law", None) or "exact"
    zeta = getattr(args, "zeta", None)
    dt = DEFAULT_DT if args.dt is None else args.dt
    return design(m, traj, dt, settle, law=law if law in ("robust", "adaptive") else "exact",
                  zeta=zeta if law in ("robust", "adaptive") else None, sensing=_sensing(args, dt),
                  integral=not getattr(args, "no_integral", False))


def _sensing(args: argparse.Namespace, Ts: float):
    """The measurement chain a design is for: --delay and --velocity-filter where the command has them (`gains`,
    `simulate --realistic`, and `generate`'s --velocity-filter, the C's own filter), else the default chain
    (`control.sensing.Sensing`: one sample of delay, the filtered encoder difference)."""
    from firmware_sim.realistic_report import chain_from_args

    from .control.sensing import Sensing

    if not hasattr(args, "velocity_filter") or (hasattr(args, "realistic") and not args.realistic):
        return Sensing()
    return Sensing(**chain_from_args(args, Ts))


def _gains_command(args: argparse.Namespace) -> None:
    import json

    from firmware_sim.tuning import assess

    from .model import exact_model

    m = exact_model(args.robot)
    traj = _trajectory_for(m, args.trajectory)
    if args.law not in ("exact", "robust", "adaptive"):
        raise InputError("command line", "--law", args.law, "exact, robust or adaptive")
    d = _designed(args, m, traj)
    a = assess(m, traj, d, args.law)
    if args.json:
        print(json.dumps(a.as_dict(), indent=2))
    else:
        print(d.summary())
        print(a.summary())
    if args.write:
        args.write.write_text(a.toml())
    if not a.passed:
        raise SystemExit(1)


def _bounded(args: argparse.Namespace, traj, g, t_final: float | None = None) -> None:
    """Refuse a closed-loop run of more controller steps than limits.max_samples() before it starts.

    Named: --t-final when given, else T_s where it came from (--dt, the gains file's dt, or the default)."""
    from .limits import check_samples

    if t_final is not None:
        source, field, value = "command line", "--t-final", t_final
    elif getattr(args, "dt", None) is not None or not getattr(args, "gains", None):
        source, field, value = "command line", "--dt", g.dt
    else:
        source, field, value = g.source, "dt", g.dt
    t = float(traj.tf) if t_final is None else t_final
    check_samples(t, g.dt, source, field, value, f"controller steps at T_s = {g.dt:g} s in the closed loop")


def _trajectory_for(m, name):
    from .trajectory import default_trajectory, load_trajectory

    if name is None:
        if not m.robot.source.endswith("(shipped)"):
            raise InputError("command line", "--trajectory", "(missing)", "a trajectory file for a robot that is not shipped")
        name = default_trajectory(m.robot.name)
    return load_trajectory(name, m.robot)


def _simulate(args: argparse.Namespace) -> None:
    import json

    from firmware_sim import plots
    from firmware_sim.plant import Plant
    from firmware_sim.runs import CONVERGED, run

    from .control.factory import make_law
    from firmware_sim.sampled import check

    from .control import registry
    from .model import exact_model

    from .outputs import check_dir

    from firmware_sim.mujoco_plant import check_plant

    check_plant(args.plant)
    if args.plots is not None:
        check_dir(args.plots, "--plots")
    m = exact_model(args.robot)
    registry.kind(args.law)  # one line naming the registered laws for an unknown one
    if args.zeta is not None and not 1 <= args.zeta <= m.p:
        raise InputError("command line", "--zeta", args.zeta, f"an integer in 1..{m.p} (p for {m.robot.name})")
    for field, v in (("--payload", args.payload), ("--t-final", args.t_final), ("--boundary-layer", args.boundary_layer)):
        if v is not None and not (v > 0 and v < float("inf")):
            raise InputError("command line", field, v, "a positive number")
    if not 0 <= args.initial_error < float("inf"):
        raise InputError("command line", "--initial-error", args.initial_error, "a number >= 0 (rad)")
    traj = _trajectory_for(m, args.trajectory)
    g = _gains(args, m.n, m, traj)
    _bounded(args, traj, g)
    if args.t_final is not None:
        _bounded(args, traj, g, args.t_final)
    payload = 1.0 if args.payload is None else args.payload
    from firmware_sim import realistic_report

    imp, tolerance = realistic_report.from_args(args, g.dt)
    law = make_law(args.law, m, g, traj, args.zeta, args.initial_error, boundary_layer=args.boundary_layer)
    if imp is not None:  # the realistic loop: its own figures (firmware_sim.realistic_report)
        r = realistic_report.report(m, law, args.law, g, traj, imp, payload, args.initial_error, tolerance, args.margins, args.t_final)
        if args.plots is not None:
            from .outputs import staged

            with staged(args.plots, "--plots") as out:
                realistic_report.write_plots(r, out, f"{m.robot.name}, {args.law}, realistic loop", plots.remedy(law))
        sys.stdout.write(json.dumps(r.as_dict(), indent=2, default=float) + "\n" if args.json else "\n".join(r.lines(m.robot)) + "\n")
        return None
    from .control.factory import tube_note

    note = tube_note(law, traj, args.initial_error)
    if note:
        print(f"zetagen: warning: {note}", file=sys.stderr)
    verdict = check(Plant(m, payload), law, traj, g.dt)
    t_final = args.t_final if args.t_final is not None else float(traj.tf)
    cl, summary = run(args.law, m, g, traj, t_final, zeta=args.zeta, payload=payload, qe0=args.initial_error, law=law, plant=args.plant)
    if args.plots is not None:
        from .outputs import staged

        with staged(args.plots, "--plots") as out:
            plots.figures(cl, args.law, out, f"{m.robot.name}, {args.law}", plots.remedy(law), CONVERGED, "converged below")
    row = summary.row()
    row.update({"robot": m.robot.name, "trajectory": traj.name, "t_final": t_final, "plant": args.plant, "sampled_check": verdict.__dict__ | {"stable": verdict.stable}})
    if args.json:
        sys.stdout.write(json.dumps(row, indent=2, default=float) + "\n")
    else:
        conv = "diverged" if summary.diverged else ("not within the run" if summary.converged_at is None else f"{summary.converged_at:.3f} s")
        lines = [f"{m.robot.name}: law {args.law}, T_s = {g.dt * 1e3:g} ms, payload {payload:g}x, {t_final:g} s along {traj.name}"
                 + (" (plant: MuJoCo)" if args.plant == "mujoco" else ""),
                 verdict.summary(),
                 f"every |q_e| < 0.01 rad from: {conv}",
                 f"max |q_e| after that: {'-' if summary.max_error_after is None else '%.4g rad' % summary.max_error_after}",
                 f"max |q_e| over the last second: {summary.max_error_final_second:.4g} rad, RMS {summary.rms_error:.4g} rad",
                 f"chattering (total variation of tau per second): {summary.chattering:.4g} N m/s, max |tau| {summary.max_torque:.4g} N m"]
        print("\n".join(lines))
    if not verdict.stable:
        print(f"zetagen: warning: the sampled loop is predicted unstable at T_s = {g.dt * 1e3:g} ms "
              f"(spectral radius {verdict.spectral_radius:.3f})", file=sys.stderr)


def _paper(args: argparse.Namespace) -> None:
    from generator.app.paper import markdown, reproduce

    from .outputs import check_dir, check_file, write_file

    if not args.t_final > 0:
        raise InputError("command line", "--t-final", args.t_final, "a positive number of seconds")
    from .limits import check_samples

    check_samples(args.t_final, 0.001, "command line", "--t-final", args.t_final, "controller steps at its finest T_s = 1 ms")
    out = check_dir(args.out)
    doc = check_file(args.doc, "--doc") if args.doc is not None else None
    result = reproduce(out, t_final=args.t_final)
    write_file(out / "reproduction.md", markdown(result))
    if doc is not None:
        import os

        prefix = os.path.relpath(out.absolute(), doc.absolute().parent).replace(os.sep, "/") + "/"
        write_file(doc, markdown(result, prefix), "--doc")
    for c in result["claims"]:
        print(f"{c['verdict']}: {c['claim']} [{c['where']}]: {c['measured']}")
    print(f"figures, data and reproduction.md in {out}")


def _generate(args: argparse.Namespace) -> None:
    from .app.generate import generate
    from .app.pipeline import model_of
    from .package import describe
    from .app.spec import ControllerSpec, check_options
    from .outputs import check_dir

    check_dir(args.out)  # before the minutes of work, not after
    options = dict(workspace=args.workspace, zeta=args.zeta, budget=args.budget, max_ops=args.max_ops,
                   per_coefficient=args.per_coefficient, scalar=args.scalar, trig=args.trig, tables=args.tables, dc1=args.dc1,
                   prefix=args.prefix, boundary_layer=args.boundary_layer, reference=args.reference,
                   velocity_filter=args.velocity_filter)
    check_options(args.law, args.trajectory, **options)
    m = model_of(args.robot)  # the pipeline's model stage: built once for the command and the build
    if args.zeta is not None and not 1 <= args.zeta <= m.p:
        raise InputError("command line", "--zeta", args.zeta, f"an integer in 1..{m.p} (p for {m.robot.name})")
    traj = None if args.workspace else _trajectory_for(m, args.trajectory)
    g = _gains(args, m.n, m, traj)
    if args.payload_range and not 0 < args.payload_range[0] <= 1 <= args.payload_range[1]:
        raise InputError("command line", "--payload-range", list(args.payload_range), "LO HI with 0 < LO <= 1 <= HI")
    spec = ControllerSpec.create(m.robot, args.law, g, traj, payload_range=tuple(args.payload_range) if args.payload_range else None,
                                 **options)
    if traj is not None:
        _bounded(args, traj, g)  # verify runs the closed loop along it
    b, paths = generate(spec, args.out, args.force, say=lambda line: print(line, file=sys.stderr), overwrite=args.overwrite)
    ops = b.generated.report["ops"]
    print(f"wrote {', '.join(str(p) for p in paths)}")
    print(f"{describe(b.generated.report)}: {ops['total']} operations per step "
          f"(exact law: {b.generated.report['ops_exact']['total']})")


def _pareto(args: argparse.Namespace) -> None:
    from generator.app.pareto import markdown, pareto, write

    from .model import exact_model
    from .outputs import check_dir

    check_dir(args.out)
    m = exact_model(args.robot)
    from .control import registry

    prunable = [k for k in registry.names() if registry.kind(k).prunable]
    if args.law not in prunable:
        raise InputError("command line", "--law", args.law, " or ".join(prunable))
    if args.zeta is not None and not 1 <= args.zeta <= m.p:
        raise InputError("command line", "--zeta", args.zeta, f"an integer in 1..{m.p} (p for {m.robot.name})")
    if not args.initial_error >= 0:
        raise InputError("command line", "--initial-error", args.initial_error, "a bound on |q_e(0)| >= 0 in rad")
    traj = _trajectory_for(m, args.trajectory)
    g = _gains(args, m.n, m, traj)
    _bounded(args, traj, g)
    thresholds = None
    if args.thresholds is not None:
        try:
            thresholds = [float(x) for x in args.thresholds.split(",")]
        except ValueError:
            thresholds = [float("nan")]
        if not thresholds or not all(0 <= x < 1 for x in thresholds):
            raise InputError("command line", "--thresholds", args.thresholds, "comma-separated fractions of peak torque in [0, 1)")
    from firmware_sim.realistic_report import from_args

    imp = from_args(args, g.dt)[0]
    result = pareto(m, traj, g, args.law, args.zeta, args.initial_error, thresholds, per_coefficient=args.per_coefficient,
                    say=lambda t: print(t, file=sys.stderr), imp=imp)
    paths = write(result, Path(args.out))
    sys.stdout.write(markdown(result))
    print(f"wrote {', '.join(str(p) for p in paths)}")


def _floats_arg(text: str | None, field: str):
    if text is None:
        return None
    try:
        return [float(x) for x in text.split(",")]
    except ValueError:
        raise InputError("command line", field, text, "comma-separated numbers, one per moving joint") from None


def _import_urdf(args: argparse.Namespace) -> None:
    from .outputs import check_file, write_file
    from .robot import parse_robot
    from .urdf import urdf_to_toml

    if args.out is not None:
        check_file(args.out)

    text = urdf_to_toml(args.file, args.base, args.tip, _floats_arg(args.armature, "--armature"),
                        _floats_arg(args.acceleration, "--acceleration"), args.name)
    robot = parse_robot(text.encode(), f"{args.file} (imported)")  # what is written must load
    if args.out is None:
        sys.stdout.write(text)
        return
    out = write_file(args.out, text)
    print(f"wrote {out}: {robot.name}, {robot.n} joints ({', '.join(j.name for j in robot.joints)})")


def _mjcf(args: argparse.Namespace) -> None:
    from .mjcf import mjcf
    from .outputs import check_file, write_file
    from .robot import load_robot

    if args.out is not None:
        check_file(args.out)
    for field, v in (("--payload", args.payload), ("--timestep", args.timestep)):
        if not (v > 0 and v < float("inf")):
            raise InputError("command line", field, v, "a positive number")
    text = mjcf(load_robot(args.robot), args.payload, args.timestep, args.integrator)
    if args.out is None:
        sys.stdout.write(text)
        return
    print(f"wrote {write_file(args.out, text)}: MJCF of {args.robot} for MuJoCo ({args.integrator}, {args.timestep:g} s)")


def _realistic_for_verify(args: argparse.Namespace):
    """`verify`'s realistic flags: None without --realistic (a realistic flag alone is an InputError), else
    (Imperfections, tolerance) at the controller's T_s (report.json's dt)."""
    from firmware_sim.realistic_report import from_args

    if not args.realistic:
        return from_args(args, 1.0)[0]  # None, or the InputError naming the flag given without --realistic
    from .app.verify import load

    return from_args(args, float(load(args.dir)[0]["dt"]))


def _verify(args: argparse.Namespace) -> int:
    import json

    from generator.app.verify import parse_allow_missing, summary, table, verify

    if args.target is not None and args.target not in ("cortex-m4", "cortex-m3"):
        raise InputError("command line", "--target", args.target, "cortex-m4 or cortex-m3")
    allow = parse_allow_missing(args.allow_missing)
    checks = verify(args.dir, args.target, args.plant, _realistic_for_verify(args))
    text, code = summary(checks, allow)
    # the command as it was typed (main's argv), so that a flag added to verify is in the record without more code
    command = shlex.join(["zetagen", *getattr(args, "words", ["verify", args.dir])])
    _record(args.dir, checks, text, command)
    if args.json:
        sys.stdout.write(json.dumps({"checks": [c.as_dict() for c in checks],
                                     "not_applicable": [{"name": n, "why": w} for n, w in checks.not_applicable],
                                     "passed": sum(c.outcome == "pass" for c in checks),
                                     "failed": sum(c.outcome == "fail" for c in checks),
                                     "not_run": sum(c.outcome == "not run" for c in checks),
                                     "allow_missing": list(allow), "status": code}, indent=2) + "\n")
        return code
    print(table(checks))
    print(text)
    return code


def _record(folder: str, checks, text: str, command: str) -> None:
    """Leave verify's table in the folder (generator.package.VERIFICATION); a folder it cannot write to gets a
    warning, not a failure: the verdict was printed and is the exit status."""
    from generator.app.verify import load, table

    from .outputs import write_file
    from .package import VERIFICATION, verification_text

    try:
        report, d = load(folder)
        write_file(d / VERIFICATION, verification_text(d, list(report.get("files", [])), table(checks), text, command))
    except (InputError, OSError) as e:
        print(f"zetagen: warning: the verification record was not written into {folder}: {e}", file=sys.stderr)


def _ops(args: argparse.Namespace) -> None:
    import json

    from generator.app.ops import ops_sweep

    from .app.pipeline import model_of
    from .ir import KINDS

    m = model_of(args.robot)  # its exact law goes through the pipeline, which then has the model
    if not args.zeta_sweep:
        raise InputError("command line", "--zeta-sweep", "(missing)", "--zeta-sweep (the only mode so far)")
    zetas = None
    if args.zetas is not None:
        try:
            zetas = sorted({int(z) for z in args.zetas.split(",")})
        except ValueError:
            zetas = []
        if not zetas or not all(1 <= z <= m.p for z in zetas):
            raise InputError("command line", "--zetas", args.zetas, f"comma-separated integers in 1..{m.p} (p for {m.robot.name})")
    traj = _trajectory_for(m, args.trajectory)
    g = _gains(args, m.n, m, traj)
    _bounded(args, traj, g)
    from firmware_sim.realistic_report import from_args

    imp = from_args(args, g.dt)[0]
    result = ops_sweep(m, traj, g, zetas=zetas, imp=imp)
    if args.json:
        sys.stdout.write(json.dumps(result, indent=2, default=float) + "\n")
        return
    real = imp is not None
    head = ("zeta " + " ".join(f"{k:>5}" for k in KINDS) + "  total  bound      RMS q_e   max|q_e| last 1 s"
            + ("  chattering (N m/s)  saturated (s)" if real else ""))
    print(f"{m.robot.name}: simplified law (Eq. 34, Eq. 9 bounds) at T_s = {g.dt * 1e3:g} ms along {traj.name}"
          + (", on the realistic loop: " + "; ".join(imp.describe(m.robot)) if real else ""))
    print(head)
    for r in result["rows"]:
        o = r["ops"]
        print(f"{r['zeta']:>4} " + " ".join(f"{o[k]:>5}" for k in KINDS) + f"  {o['total']:>5}  {r['largest_bound']:<9.3g}  "
              f"{r['rms_error']:<8.4g}  {r['max_error_last_second']:<17.4g}"
              + (f"  {r['chattering']:<18.4g}  {r['saturation_time']:g}" if real else ""))
    e = result["exact"]
    # the law `generate --law exact` emits (lowering.cheapest_exact), counted and run in closed loop
    print(f"exact law, as generate --law exact emits it ({e['form']}): {e['ops']['total']} operations, RMS q_e {e['rms_error']:.4g} rad"
          + (f", max |q_e| last 1 s {e['max_error_last_second']:.4g} rad, chattering {e['chattering']:.4g} N m/s" if real else ""))


def _demo(args: argparse.Namespace) -> int:
    from generator.app.demo import run

    from generator.app.verify import parse_allow_missing

    from .outputs import check_dir

    allow = parse_allow_missing(args.allow_missing)
    check_dir(args.out)
    if args.gains not in ("paper", "designed"):
        raise InputError("command line", "--gains", args.gains, "paper or designed")
    summary = run(args.out, say=lambda msg: print(msg, flush=True), allow=allow, gains=args.gains)
    return summary["status"]


class _Parser(argparse.ArgumentParser):
    """argparse with its errors on one line, as every other bad input (argparse prints the usage, then the error)."""

    def error(self, message: str):
        print(f"zetagen: error: command line: {' '.join(message.split())} (see {self.prog} --help)", file=sys.stderr)
        sys.exit(2)


QUIET = "no progress display (already none when stderr is not a terminal)"


def parser() -> argparse.ArgumentParser:
    from .control import registry  # the law lists are the registry's, read when the parser is built
    p = _Parser(prog="zetagen", description="Verified C controllers for robot arms from a simplified dynamic model.")
    p.add_argument("--version", action="version", version=f"zetagen {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("models", help="list the shipped robots")
    s.set_defaults(run=_models)
    s = sub.add_parser("inspect", help="show a robot's exact model: n, p, the basis and the coefficients")
    s.add_argument("robot", help="a shipped robot name or a path to a robot .toml file")
    s.add_argument("--json", action="store_true", help="print the same as JSON")
    s.set_defaults(run=_inspect)
    s = sub.add_parser("simplify", help="the paper's simplification with zeta functions, and its error bounds")
    s.add_argument("robot", help="a shipped robot name or a path to a robot .toml file")
    s.add_argument("--zeta", type=int, required=True, help="number of basis functions to keep (1..p)")
    s.add_argument("--trajectory", help="a shipped trajectory name or a .toml/.csv file (default: the robot's shipped one)")
    s.add_argument("--workspace", action="store_true", help="simplify over the joint-limit box instead of a trajectory")
    s.add_argument("--per-coefficient", action="store_true", help="choose zeta functions for each coefficient separately")
    s.add_argument("--initial-error", metavar="QE", help="bound on |q_e(0)| in rad (one number or one per joint): adds Eq. 10 over E_q")
    s.add_argument("--initial-velocity-error", metavar="QDE", default="0", help="bound on |qd_e(0)| in rad/s (default 0)")
    s.add_argument("--payload", metavar="LOW,HIGH", help="last-link mass scales, e.g. 0.8,1.2: adds the Eq. 44 bounds")
    s.add_argument("--friction-uncertainty", metavar="F", default="0", help="relative uncertainty of B for Delta B (default 0)")
    s.add_argument("--json", action="store_true", help="print the same as JSON")
    s.add_argument("--quiet", action="store_true", help=QUIET)
    s.set_defaults(run=_simplify)
    s = sub.add_parser("simulate", help="run a control law in closed loop against the simulated plant")
    s.add_argument("robot", help="a shipped robot name or a path to a robot .toml file")
    s.add_argument("--law", required=True, help=", ".join(registry.names()))
    s.add_argument("--zeta", type=int, help="functions of the simplified model (default: half the largest term count)")
    s.add_argument("--payload", type=float, help="the plant's last-link mass as a multiple of nominal (default 1)")
    s.add_argument("--boundary-layer", type=float, metavar="EPS", help="saturation width replacing sign (rad/s)")
    s.add_argument("--t-final", type=float, metavar="T", help="seconds to simulate (default: the trajectory's t_f)")
    s.add_argument("--trajectory", help="a shipped trajectory name or a .toml/.csv file (default: the robot's shipped one)")
    s.add_argument("--gains", help="a gains TOML file; `paper`: the paper's W = 40I, P_qq = 4I, Omega = I (the default); `designed`: gains placed for --dt and --settle (`zetagen gains`)")
    s.add_argument("--settle", type=float, help="with --gains designed: the slow modes' 2 %% settling time in s (default 1)")
    s.add_argument("--no-integral", action="store_true", help="with --gains designed: " + NO_INTEGRAL)
    s.add_argument("--dt", type=float, help="the control sampling period T_s in s (default 0.01)")
    s.add_argument("--initial-error", type=float, default=INITIAL_ERROR, help=f"initial position error on every joint, rad (default {INITIAL_ERROR:g})")
    s.add_argument("--plots", metavar="DIR", help="write PNG plots into DIR")
    s.add_argument("--plant", default="rk4", help="rk4 (default: zetagen's RK4 plant, 1 ms) or mujoco (MuJoCo's RK4 at "
                   "1e-4 s on the robot's MJCF, generator.mjcf)")
    s.add_argument("--json", action="store_true", help="print the summary as JSON")
    from firmware_sim.realistic_report import add_arguments

    add_arguments(s)
    s.add_argument("--quiet", action="store_true", help=QUIET)
    s.set_defaults(run=_simulate)
    s = sub.add_parser("gains", help="gains designed for a sample period and settling time, checked on the sampled loop")
    s.add_argument("robot", help="a shipped robot name or a path to a robot .toml file")
    s.add_argument("--dt", type=float, required=True, help="the control sampling period T_s in s")
    s.add_argument("--settle", type=float, help="the slow modes' 2 %% settling time in s (default 1)")
    s.add_argument("--no-integral", action="store_true", help=NO_INTEGRAL)
    s.add_argument("--trajectory", help="a shipped trajectory name or a .toml/.csv file (default: the robot's shipped one)")
    s.add_argument("--law", default="exact", help="the law whose sampled loop is checked: exact (default), robust or adaptive")
    s.add_argument("--write", type=Path, metavar="FILE", help="also write the gains as a gains TOML file")
    s.add_argument("--json", action="store_true", help="print the design and its checks as JSON")
    s.add_argument("--delay", metavar="S", help="the computation delay the loop runs with, 0 to T_s (default T_s: the "
                   "torque goes out at the next sample)")
    s.add_argument("--velocity-filter", metavar="HZ", help="the velocity the law gets: the encoder's difference through a "
                   "first-order filter at HZ (default 1/(10 T_s)); none: the raw difference; exact: qd itself (with --delay "
                   "0, the ideal sampled loop)")
    s.set_defaults(run=_gains_command)
    s = sub.add_parser("generate", help="generate the C controller for a law and zeta, with report.json")
    s.add_argument("robot", help="a shipped robot name or a path to a robot .toml file")
    s.add_argument("--law", required=True, help=", ".join(registry.names()))
    s.add_argument("--zeta", type=int, help="functions of the simplified model (not needed for exact laws)")
    s.add_argument("--trajectory", help="a shipped trajectory name or a .toml/.csv file (default: the robot's shipped one)")
    s.add_argument("--workspace", action="store_true", help="simplify over the joint-limit box instead of a trajectory")
    s.add_argument("--scalar", default="double", help="double (default), float, or q: int32 fixed point with formats "
                   "from a range analysis over the trajectory's envelope")
    s.add_argument("--dc1", help="the robust laws' Delta C_1 term: k (the paper's k I with k > sum Delta C_ij; the "
                   "default, unless the gains say otherwise: designed ones say alternative) or alternative (-SG(s) Delta C |s|, "
                   "below Eq. 40: no extra linear gain)")
    s.add_argument("--trig", help="libm (default for double and float) or lut: sin and cos from a 1025-entry table, "
                   "linearly interpolated (always for q)")
    s.add_argument("--tables", default="auto", help="the basis form as loops over constant tables: auto (default: above "
                   "20000 nonzero coefficients, where unrolled C takes gcc minutes), always, or never")
    s.add_argument("--boundary-layer", type=float, metavar="EPS", help="saturation width replacing sign (rad/s)")
    s.add_argument("--payload-range", type=float, nargs=2, metavar=("LO", "HI"), help="last-link mass scales for Eq. 44")
    s.add_argument("--gains", help="a gains TOML file; `paper`: the paper's W = 40I, P_qq = 4I, Omega = I (the default); `designed`: gains placed for --dt and --settle (`zetagen gains`)")
    s.add_argument("--settle", type=float, help="with --gains designed: the slow modes' 2 %% settling time in s (default 1)")
    s.add_argument("--no-integral", action="store_true", help="with --gains designed: " + NO_INTEGRAL)
    s.add_argument("--dt", type=float, help="the control sampling period in s (default 0.01)")
    s.add_argument("--prefix", help="C symbol prefix (default: the robot's name)")
    s.add_argument("--force", action="store_true", help="generate even if the sampled loop is predicted unstable")
    s.add_argument("--overwrite", action="store_true", help="replace another controller in --out (another robot, prefix or "
                   "spec): its generated files are removed (default: refused, naming them)")
    s.add_argument("--budget", help="prune to the cheapest controller whose certified torque error is within this: "
                   "a percentage of each joint's peak torque on the trajectory (1%%) or N m (2.5Nm)")
    s.add_argument("--max-ops", type=int, metavar="N", help="prune to at most N operations per step (the smallest bound within)")
    s.add_argument("--per-coefficient", action="store_true", help="with --budget or --max-ops: prune the paper's per-coefficient selection")
    s.add_argument("--reference", action="store_true", help="also emit P_reference(t, qr, qdr, qddr): the trajectory in C "
                   "(double or float; holds an end point at rest outside [0, t_f])")
    s.add_argument("--velocity-filter", metavar="HZ", help="also emit P_step_encoder, which takes the encoder's q alone and "
                   "estimates qd: the backward difference through a first-order filter at HZ, or `none` for the raw "
                   "difference (default: off, the caller passes qd to P_step)")
    s.add_argument("--out", required=True, help="output directory")
    s.add_argument("--quiet", action="store_true", help=QUIET)
    s.set_defaults(run=_generate)
    s = sub.add_parser("pareto", help="operations per step against certified bound and tracking: the pruned controllers' front")
    s.add_argument("robot", help="a shipped robot name or a path to a robot .toml file")
    s.add_argument("--trajectory", help="a shipped trajectory name or a .toml/.csv file (default: the robot's shipped one)")
    s.add_argument("--law", default="robust", help="robust (default) or adaptive")
    s.add_argument("--zeta", type=int, help="prune the paper's selection with zeta functions (default: p, every term)")
    s.add_argument("--initial-error", type=float, default=INITIAL_ERROR, help=f"bound on |q_e(0)| in rad for E_q (default {INITIAL_ERROR:g})")
    s.add_argument("--per-coefficient", action="store_true", help="start from the paper's per-coefficient selection at --zeta")
    s.add_argument("--thresholds", help="comma-separated pruning thresholds, fractions of peak torque (default: 21 from 0.5 to 1e-5)")
    s.add_argument("--gains", help="a gains TOML file; `paper`: the paper's W = 40I, P_qq = 4I, Omega = I (the default); `designed`: gains placed for --dt and --settle (`zetagen gains`)")
    s.add_argument("--settle", type=float, help="with --gains designed: the slow modes' 2 %% settling time in s (default 1)")
    s.add_argument("--no-integral", action="store_true", help="with --gains designed: " + NO_INTEGRAL)
    s.add_argument("--dt", type=float, default=0.002, help="the control sampling period in s (default 0.002)")
    s.add_argument("--out", default="zetagen-pareto", help="folder for pareto.md, pareto.json, pareto.png (default ./zetagen-pareto)")
    add_arguments(s, margins_flag=False)
    s.add_argument("--quiet", action="store_true", help=QUIET)
    s.set_defaults(run=_pareto)
    s = sub.add_parser("ops", help="operations per step, bound and tracking for every zeta")
    s.add_argument("robot", help="a shipped robot name or a path to a robot .toml file")
    s.add_argument("--trajectory", help="a shipped trajectory name or a .toml/.csv file (default: the robot's shipped one)")
    s.add_argument("--zeta-sweep", action="store_true", help="every zeta from 1 to p")
    s.add_argument("--zetas", help="with --zeta-sweep: only these zetas, comma-separated (default: 1..p)")
    s.add_argument("--gains", help="a gains TOML file; `paper`: the paper's W = 40I, P_qq = 4I, Omega = I (the default); `designed`: gains placed for --dt and --settle (`zetagen gains`)")
    s.add_argument("--settle", type=float, help="with --gains designed: the slow modes' 2 %% settling time in s (default 1)")
    s.add_argument("--no-integral", action="store_true", help="with --gains designed: " + NO_INTEGRAL)
    s.add_argument("--dt", type=float, help="the control sampling period in s (default 0.01)")
    s.add_argument("--json", action="store_true", help="print the sweep as JSON")
    add_arguments(s, margins_flag=False)
    s.add_argument("--quiet", action="store_true", help=QUIET)
    s.set_defaults(run=_ops)
    s = sub.add_parser("demo", help="the whole job on the paper's arm: generate, compile, verify, simulate")
    s.add_argument("--out", default="zetagen-demo", help="output folder (default ./zetagen-demo)")
    s.add_argument("--gains", default="designed", help="designed (default: `zetagen gains` for the robust law and the default "
                   "measurement chain at 2 ms, or 1 ms, boundary layer included) or paper (W = 40I, P_qq = 4I, Omega = I at 10 ms "
                   "or the largest of 5, 2, 1 ms that is stable)")
    s.add_argument("--allow-missing", metavar="TOOL,...", help="TOOL is one of gcc, clang, g++, libasan, arm-none-eabi-gcc, "
                   "qemu-system-arm, make, cmake, cppcheck, trajectory; the checks that did not run for want of these do not fail the exit "
                   "status (they are still named as not checked)")
    s.add_argument("--quiet", action="store_true", help=QUIET)
    s.set_defaults(run=_demo)
    s = sub.add_parser("import-urdf", help="the serial chain between two links of a URDF, as a robot TOML file")
    s.add_argument("file", help="a URDF file")
    s.add_argument("--base", help="the base link (default: the root link)")
    s.add_argument("--tip", help="the tip link (default: the only leaf); what hangs beyond it is carried rigidly")
    s.add_argument("--armature", help="reflected rotor inertias J1,J2,... (kg m^2; default 0)")
    s.add_argument("--acceleration", help="acceleration limits A1,A2,... (rad/s^2; URDF has none; default 10 x velocity)")
    s.add_argument("--name", help="the robot's name (default: the URDF's)")
    s.add_argument("--out", help="the TOML file to write (default: standard output)")
    s.set_defaults(run=_import_urdf)
    s = sub.add_parser("mjcf", help="the robot as MuJoCo XML (MJCF): bodies, inertias, joints, armature, damping, motors")
    s.add_argument("robot", help="a shipped robot name or a path to a robot .toml file")
    s.add_argument("--payload", type=float, default=1.0, help="the last link's mass and inertia as a multiple of nominal (default 1)")
    s.add_argument("--timestep", type=float, default=1e-4, help="MuJoCo's integration step in s (default 1e-4)")
    s.add_argument("--integrator", default="RK4", help="RK4 (default), implicit, implicitfast or Euler")
    s.add_argument("--out", help="the .xml file to write (default: standard output)")
    s.set_defaults(run=_mjcf)
    s = sub.add_parser("verify", help="compile a generated controller and check it host-in-the-loop")
    s.add_argument("dir", help="a directory written by zetagen generate")
    s.add_argument("--target", help="also run it as firmware on an emulated cortex-m4 (mps2-an386) or cortex-m3 "
                   "(mps2-an385) under qemu-system-arm: the closed loop across the emulator and the instructions per step")
    s.add_argument("--allow-missing", metavar="TOOL,...", help="TOOL is one of gcc, clang, g++, libasan, arm-none-eabi-gcc, "
                   "qemu-system-arm, make, cmake, cppcheck, trajectory; the checks that did not run for want of these do not fail the exit "
                   "status (they are still named as not checked)")
    s.add_argument("--plant", default="rk4", help="mujoco: also the closed loop against MuJoCo, which must match the RK4 "
                   "plant's (default rk4: that plant only)")
    s.add_argument("--json", action="store_true", help="print the checks and their outcomes as JSON")
    add_arguments(s, margins_flag=False)
    s.add_argument("--quiet", action="store_true", help=QUIET)
    s.set_defaults(run=_verify)
    s = sub.add_parser("paper", help="reproduce the paper's Section 4: figures, data and the table of claims")
    s.add_argument("--out", default="paper", help="folder for the figures and data (replaced; default ./paper)")
    s.add_argument("--doc", help="also write the Markdown report here, linking the figures (e.g. docs/paper-reproduction.md)")
    s.add_argument("--t-final", type=float, default=25.0, help="seconds per run (default 25)")
    s.add_argument("--quiet", action="store_true", help=QUIET)
    s.set_defaults(run=_paper)
    return p


class Terminated(KeyboardInterrupt):
    """SIGTERM (a timeout's kill, a service stop), raised where the signal lands so that every `finally` and
    context manager on the way out runs (generator.outputs removes its staging folders), as for Ctrl-C."""


def _signalled(signum, frame) -> None:
    """SIGINT raises KeyboardInterrupt, SIGTERM Terminated, where the signal lands and (generator.progress.interrupt)
    again at every progress step after it, should a CasADi call have swallowed the first."""
    from . import progress

    exc = Terminated if signum == signal.SIGTERM else KeyboardInterrupt
    progress.interrupt(exc)
    raise exc()


def _stopped(exc: type[BaseException]) -> int:
    """The line and the status for a command a signal stopped: 128 + the signal's number, the shell's convention."""
    if issubclass(exc, Terminated):
        print("zetagen: terminated (no output is left half-written)", file=sys.stderr)
        return 128 + signal.SIGTERM
    print("zetagen: interrupted (no output is left half-written)", file=sys.stderr)
    return 128 + signal.SIGINT


def reporter_for(args: argparse.Namespace):
    """The progress reporter a command's flags and stderr ask for: none with --quiet or when stderr is not a
    terminal (the output is then what it was without progress), JSON lines on stderr with --json, else rich's bars."""
    from . import progress

    if getattr(args, "quiet", False):
        return None
    if getattr(args, "json", False):
        return progress.JsonReporter()
    if sys.stderr.isatty():
        return progress.RichReporter()
    return None


def main(argv: list[str] | None = None) -> int:
    import threading

    from . import progress

    args = parser().parse_args(argv)
    words = sys.argv[1:] if argv is None else list(argv)
    args.words = words  # the command as given: what verify records
    # a long command's measured time (docs/cli.md, generator/runtimes.json), when its first long step starts: after
    # its arguments were checked. Not with --quiet, nor with --json, whose stderr carries JSON lines only
    if not (getattr(args, "quiet", False) or getattr(args, "json", False)):
        from .app.runtimes import announce

        progress.on_first_task(lambda: announce(words))
    main_thread = threading.current_thread() is threading.main_thread()  # signal handlers are the main thread's only
    # a signal the parent set to be ignored (`nohup`, a shell's background job's SIGINT) stays ignored
    before = {s: signal.signal(s, _signalled) for s in (signal.SIGINT, signal.SIGTERM)
              if main_thread and signal.getsignal(s) is not signal.SIG_IGN}
    try:
        with progress.installed(reporter_for(args)):
            code = args.run(args)
        if progress.interrupted() is not None:  # a signal whose exception was swallowed on the way: still stopped
            return _stopped(progress.interrupted())
    except InputError as e:
        print(f"zetagen: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `zetagen inspect puma560 | head`
        return 0
    except KeyboardInterrupt as e:  # what was being written is already removed (generator.outputs)
        return _stopped(type(e))
    except Exception:
        # a signal's exception raised inside a CasADi call comes out as another (SystemError: "returned a result
        # with an exception set"); the clean-up has run all the same, and the signal is what stopped the command
        if progress.interrupted() is None:
            raise
        return _stopped(progress.interrupted())
    finally:
        progress.interrupt(None)
        progress.on_first_task(None)
        for s, handler in before.items():
            signal.signal(s, signal.SIG_DFL if handler is None else handler)
    return int(code or 0)


if __name__ == "__main__":
    sys.exit(main())
