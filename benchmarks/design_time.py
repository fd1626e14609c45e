"""The gain design's wall time (issue 20: the robust design fast enough to be a default), per shipped arm and law.

    python benchmarks/design_time.py [--robots R ...] [--laws exact robust] [--dt 0.002] [--panda]
                                     [--before PATH] [--no-write] [--json]

Each case runs `generator.control.design.design(m, trajectory, dt, law=LAW)` (default settle, zeta and measurement
chain) on the robot's shipped default trajectory in a fresh interpreter with a fresh, empty ZETAGEN_CACHE_DIR: the
model is built from the robot file first (its time is reported apart), then the design is timed alone, so nothing
a previous case computed (the disk cache, the searches' in-process memo) is reused. The cases run one after the
other; the machine (cores, CPU) and the 1-minute load average at each case's start are recorded, since other work
on the machine slows them. --before PATH also times the checkout at PATH (e.g. a worktree of an older commit) the
same way, for a before/after column (--before-label names it; default its git commit). The Panda (p = 13257) is left out unless --panda: its robust design's tube
search alone is minutes.

Writes the generated block `design-time` of docs/realistic-loop.md (unless --no-write).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from doc_blocks import machine  # noqa: E402
from docgen import write_blocks  # noqa: E402

PAGE = "realistic-loop.md"
TIMEOUT = 1800.0  # s per case
TARGETS = {("puma560", "robust"): 10.0, ("ur5", "robust"): 15.0}  # s, issue 20's speed-up asks for these (2 cores)
CHILD = """
import json, sys, time
from generator.model import exact_model
from generator.trajectory import default_trajectory, load_trajectory
from generator.control.design import design
robot, law, dt = sys.argv[1], sys.argv[2], float(sys.argv[3])
t0 = time.perf_counter()
m = exact_model(robot)
traj = load_trajectory(default_trajectory(robot), m.robot)
t1 = time.perf_counter()
design(m, traj, dt, law=law)
t2 = time.perf_counter()
print(json.dumps({"model": t1 - t0, "design": t2 - t1}))
"""


def commit(code: Path) -> str:
    out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=code, capture_output=True, text=True)
    return out.stdout.strip() or "unknown"


def run_case(code: Path, robot: str, law: str, dt: float) -> dict:
    """One case in a fresh interpreter on the checkout `code`: {"model": s, "design": s, "load": 1-min load}."""
    with tempfile.TemporaryDirectory(prefix="zetagen-design-time-") as cache:
        env = dict(os.environ, PYTHONPATH=str(code), ZETAGEN_CACHE_DIR=cache)
        load = os.getloadavg()[0]
        out = subprocess.run([sys.executable, "-c", CHILD, robot, law, repr(dt)], cwd=code, env=env, capture_output=True,
                             text=True, timeout=TIMEOUT)
    if out.returncode != 0:
        raise SystemExit(f"design_time: {robot} {law} at {code} failed:\n{out.stderr[-2000:]}")
    return dict(json.loads(out.stdout.strip().splitlines()[-1]), load=load)


def table(rows: list[dict], dt: float, before: str | None, after: str) -> str:
    m = machine()
    lines = [f"Measured by `python benchmarks/design_time.py` on {m['nproc']} cores ({m['cpu']}), T_s = {dt * 1e3:g} ms, "
             "each case in a fresh process with an empty cache (the model built first, not counted); \"load\" is the "
             "1-minute load average when the case started (other work shared the machine).", ""]
    head = "| robot | law | design (s) at " + after + " | load |"
    rule = "|---|---|---|---|"
    if before:
        head += f" design (s) at {before} | load |"
        rule += "---|---|"
    lines += [head + " target |", rule + "---|"]
    for r in rows:
        line = f"| {r['robot']} | {r['law']} | {r['after']['design']:.3g} | {r['after']['load']:.1f} |"
        if before:
            line += f" {r['before']['design']:.3g} | {r['before']['load']:.1f} |"
        target = TARGETS.get((r["robot"], r["law"]))
        line += f" {'≤ %g s' % target if target else ''} |"
        lines.append(line)
    return "\n".join(lines) + "\n"


def main() -> None:
    import generator

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+")
    ap.add_argument("--laws", nargs="+", default=["exact", "robust"])
    ap.add_argument("--dt", type=float, default=0.002)
    ap.add_argument("--panda", action="store_true", help="include the Panda (minutes)")
    ap.add_argument("--before", type=Path, help="also time this checkout (an older commit's worktree or git archive)")
    ap.add_argument("--before-label", help="the --before column's name (default: its git commit)")
    ap.add_argument("--no-write", action="store_true", help=f"print, do not rewrite docs/{PAGE}")
    ap.add_argument("--json", action="store_true", help="print the measurements as JSON")
    args = ap.parse_args()
    robots = args.robots or [r for r in generator.shipped_robots() if args.panda or r != "panda"]
    rows = []
    for robot in robots:
        for law in args.laws:
            row = {"robot": robot, "law": law, "after": run_case(ROOT, robot, law, args.dt)}
            if args.before:
                row["before"] = run_case(args.before.resolve(), robot, law, args.dt)
            print(f"{robot} {law}: " + ", ".join(f"{k} {v['design']:.1f} s (model {v['model']:.1f} s, load {v['load']:.1f})"
                                                 for k, v in row.items() if isinstance(v, dict)), file=sys.stderr)
            rows.append(row)
    label = (args.before_label or commit(args.before)) if args.before else None
    text = table(rows, args.dt, label, commit(ROOT))
    print(json.dumps(rows, indent=1) if args.json else text)
    if not args.no_write:
        write_blocks(PAGE, {"design-time": text})


if __name__ == "__main__":
    main()
