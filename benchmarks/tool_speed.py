"""Wall time of the tool's own slow commands against issue 21 item 4's targets, on this machine.

    python benchmarks/tool_speed.py [--only NAME] [--repeat N] [--keep DIR]

Each command runs as `python -m generator ...` in a fresh process, from a fresh temporary folder, with its own
empty ZETAGEN_CACHE_DIR: every figure is a cold run (no cached basis decomposition). The "exact-verified" row
is the sum of two processes sharing one cache: `generate puma560 --law exact` and then `verify --target cortex-m3`
on what it wrote (robot file -> verified C). The table names the machine (cores, CPU model, the 1-minute load
average when each command started, since other work may share the machine) and the commit measured.
NAME is one of: ops-sweep, generate-budget, exact-verified, inspect-panda.
"""
from __future__ import annotations

import argparse
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# name -> (target in seconds, the commands run one after another in one folder and one cache)
COMMANDS: dict[str, tuple[float, list[list[str]]]] = {
    "ops-sweep": (60.0, [["ops", "puma560", "--zeta-sweep", "--dt", "0.002"]]),
    "generate-budget": (15.0, [["generate", "puma560", "--law", "robust", "--budget", "1%", "--dt", "0.002",
                                "--out", "ctl"]]),
    "exact-verified": (10.0, [["generate", "puma560", "--law", "exact", "--dt", "0.002", "--out", "ctl"],
                              ["verify", "ctl", "--target", "cortex-m3"]]),
    "inspect-panda": (5.0, [["inspect", "panda"]]),
}


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo (Linux), else platform.processor()."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def commit() -> str:
    """The worktree's short commit, with '+changes' if it has uncommitted edits."""
    def git(*a: str) -> str:
        return subprocess.run(["git", *a], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    dirty = git("status", "--porcelain", "--untracked-files=no")
    return git("rev-parse", "--short", "HEAD") + ("+changes" if dirty else "")


def run(name: str, keep: Path | None = None) -> tuple[float, list[float], float, str]:
    """Wall time (s) of NAME's commands, each command's time, the load when it started, and the outcome.
    keep: a folder to copy each command's standard output and written files into (to compare two commits' outputs)."""
    _, cmds = COMMANDS[name]
    load = os.getloadavg()[0]
    times = []
    outcome = "exit 0"
    with tempfile.TemporaryDirectory(prefix="tool-speed-") as work:
        env = dict(os.environ, PYTHONPATH=str(ROOT), ZETAGEN_CACHE_DIR=str(Path(work) / "cache"))
        for cmd in cmds:
            t0 = time.perf_counter()
            p = subprocess.run([sys.executable, "-m", "generator", *cmd], cwd=work, env=env,
                               capture_output=True, text=True)
            times.append(time.perf_counter() - t0)
            if keep is not None:
                keep.mkdir(parents=True, exist_ok=True)
                (keep / f"{name}.{cmds.index(cmd)}.stdout").write_text(p.stdout)
                if (Path(work) / "ctl").is_dir():
                    shutil.copytree(Path(work) / "ctl", keep / f"{name}.ctl", dirs_exist_ok=True)
            if p.returncode:
                outcome = f"exit {p.returncode}: {(p.stderr.strip().splitlines() or [''])[-1][:100]}"
                break
    return sum(times), times, load, outcome


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=sorted(COMMANDS), action="append", help="run only this one (repeatable)")
    ap.add_argument("--keep", type=Path, help="copy every command's standard output and written folder here")
    ap.add_argument("--repeat", type=int, default=1, help="runs per command; the table shows each")
    args = ap.parse_args()
    names = args.only or list(COMMANDS)
    print(f"machine: {os.cpu_count()} cores (nproc {len(os.sched_getaffinity(0))}), {cpu_model()}, "
          f"Python {platform.python_version()}; commit {commit()}")
    print("| name | commands | target | wall time | per command | load | outcome |")
    print("|---|---|---|---|---|---|---|")
    failed = False
    for name in names:
        target, cmds = COMMANDS[name]
        for _ in range(args.repeat):
            total, times, load, outcome = run(name, args.keep)
            failed |= outcome != "exit 0"
            shown = " ; ".join("zetagen " + " ".join(c) for c in cmds)
            per = " + ".join(f"{t:.1f}" for t in times)
            mark = "" if total <= target else " (over)"
            print(f"| {name} | `{shown}` | <= {target:g} s | {total:.1f} s{mark} | {per} | {load:.1f} | {outcome} |",
                  flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
