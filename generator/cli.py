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
