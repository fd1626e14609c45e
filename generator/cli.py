"""The `zetagen` command line."""
from __future__ import annotations

import argparse
import sys

from . import __version__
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
    from .bounds import error_set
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
    s = simplify(m, args.zeta, traj, workspace=args.workspace, per_coefficient=args.per_coefficient,
                 friction_uncertainty=fu, errors=errors, payload=payload)
    sys.stdout.write(simplify_json(s, traj, errors, payload, fu) if args.json else simplify_text(s, traj, errors, payload, fu))


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="zetagen", description="Verified C controllers for robot arms from a simplified dynamic model.")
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
    s.set_defaults(run=_simplify)
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        args.run(args)
    except InputError as e:
        print(f"zetagen: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `zetagen inspect puma560 | head`
        return 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
