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


def _simplify(args: argparse.Namespace) -> None:
    from .model import exact_model
    from .report import simplify_json, simplify_text
    from .simplify import simplify
    from .trajectory import default_trajectory, load_trajectory

    m = exact_model(args.robot)
    if not 1 <= args.zeta <= m.p:
        raise InputError("command line", "--zeta", args.zeta, f"an integer in 1..{m.p} (p for {m.robot.name})")
    name = args.trajectory
    if name is None:
        if m.robot.source.endswith("(shipped)"):
            name = default_trajectory(m.robot.name)
        else:
            raise InputError("command line", "--trajectory", "(missing)", "a trajectory file for a robot that is not shipped")
    traj = load_trajectory(name, m.robot)
    s = simplify(m, args.zeta, traj)
    sys.stdout.write(simplify_json(s, traj) if args.json else simplify_text(s, traj))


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
    s = sub.add_parser("simplify", help="the paper's trajectory-specific simplification with zeta functions")
    s.add_argument("robot", help="a shipped robot name or a path to a robot .toml file")
    s.add_argument("--zeta", type=int, required=True, help="number of basis functions to keep (1..p)")
    s.add_argument("--trajectory", help="a shipped trajectory name or a .toml/.csv file (default: the robot's shipped one)")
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
