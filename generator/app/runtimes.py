"""The measured runtimes of the documented commands, and the estimate a long one prints when its first long step starts.

generator/runtimes.json is written by `python benchmarks/doc_blocks.py`, which runs every command of README.md
and docs/*.md and times it (docs/cli.md, "How long each command takes"). An estimate is given only for a
command as measured: the same subcommand, positionals and flags, whatever output folder or file it is told
to write (`--out`, `--plots`, `--doc` do not change the work). Other inputs get none: the time depends on the
robot, ζ and flags in ways no single factor states honestly. `verify DIR` gets none: its time is the
controller's in DIR, which the arguments do not tell.
"""
from __future__ import annotations

import json
import shlex
import sys
from importlib import resources

# a command measured at or above this prints its estimate; below it the suite runs it. 15 s, not the ~20 s first
# planned: the fast set then stays near 1.5 min of the suite's 2 workers under a load of 6 (2.5x the measured times)
LONG_SECONDS = 15.0
OUTPUT_FLAGS = ("--out", "--plots", "--doc")   # where results go, not what is computed


def measured() -> dict:
    """The packaged table: {"commands": {command: {"seconds", "status", "commit", "nproc", "cpu", "load", ...}}}."""
    try:
        return json.loads(resources.files("generator").joinpath("runtimes.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {"commands": {}}


def normalised(argv: list[str]) -> tuple[str, ...] | None:
    """argv (without `zetagen`) with the output paths' values dropped; None for what gets no estimate."""
    if not argv or argv[0] == "verify":
        return None
    out, skip = [], False
    for word in argv:
        if skip:
            skip = False
            continue
        if word in OUTPUT_FLAGS:
            skip = True
            out.append(word)
            continue
        if word.split("=", 1)[0] in OUTPUT_FLAGS:
            out.append(word.split("=", 1)[0])
            continue
        out.append(word)
    return tuple(out)


def _duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    return f"{seconds / 60:.1f} min" if seconds < 600 else f"{seconds / 60:.0f} min"


def estimate(argv: list[str], table: dict | None = None) -> str | None:
    """The line to print before running `zetagen *argv`, or None (fast, not measured as such, or not passing)."""
    key = normalised(argv)
    if key is None:
        return None
    for command, row in (measured() if table is None else table).get("commands", {}).items():
        try:
            words = shlex.split(command)
        except ValueError:
            continue
        if words[:1] != ["zetagen"] or normalised(words[1:]) != key:
            continue
        if row.get("status") != "pass" or row["seconds"] < LONG_SECONDS:
            return None
        what = " ".join(argv[:2]) if len(argv) > 1 and not argv[1].startswith("-") else argv[0]
        return (f"zetagen: {what} takes about {_duration(row['seconds'])} on {row['nproc']} cores "
                f"({row['cpu']}, load {row['load']:.1f}; measured by benchmarks/doc_blocks.py at {row['commit']})")
    return None


def announce(argv: list[str]) -> None:
    """Print the estimate for `zetagen *argv` on standard error, if there is one."""
    line = estimate(argv)
    if line is not None:
        print(line, file=sys.stderr, flush=True)
