"""Wall time of the simplifier (issue 3's benchmark) and the zeta -> largest bound tables.

Measured with the exact model already built (warm cache; building it is
benchmarks/build_time.py's job), each case the median of --repeat runs:

- sweep: trajectory simplification of every zeta from 1 to p along the robot's
  default trajectory, with the Eq. 9 bounds (`generator.simplify.sweep`);
  target for puma560 on 2 cores: <= 5 s;
- workspace: workspace simplification at zeta = p // 4, bounds over the box;
  target for puma560 on 2 cores: <= 30 s.

    python benchmarks/simplify_time.py [--repeat 3] [--table bartoszewicz3 puma560] [--json]
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import generator  # noqa: E402
from generator.simplify import simplify, sweep  # noqa: E402

TARGETS = {"sweep": 5.0, "workspace": 30.0}


def timed(fn, repeat: int):
    times, result = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), result


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--robot", default="puma560", help="the robot timed (default puma560)")
    ap.add_argument("--table", nargs="*", default=["bartoszewicz3", "puma560"], help="robots for the zeta -> largest bound table")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    m = generator.exact_model(args.robot)
    traj = generator.load_trajectory(generator.default_trajectory(args.robot))
    t_sweep, res = timed(lambda: sweep(m, traj), args.repeat)
    zeta_ws = max(1, m.p // 4)
    t_ws, ws = timed(lambda: simplify(m, zeta_ws, workspace=True), args.repeat)
    tables = {}
    for name in args.table:
        mm = generator.exact_model(name)
        rr = res if name == args.robot else sweep(mm, generator.load_trajectory(generator.default_trajectory(name)))
        tables[name] = [(s.zeta, float(s.bounds["alpha"].max()), len(s.simplified), len(s.used_functions())) for s in rr]
    report = {
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.processor() or platform.platform()}",
        "python": platform.python_version(),
        "robot": args.robot,
        "p": m.p,
        "sweep_s": t_sweep,
        "workspace_zeta": zeta_ws,
        "workspace_s": t_ws,
        "workspace_largest_bound": float(ws.bounds["alpha"].max()),
        "tables": tables,
    }
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(f"machine: {report['machine']}, Python {report['python']}")
    print(f"{args.robot} (p = {m.p}): trajectory sweep zeta = 1..{m.p}: {t_sweep:.2f} s (target {TARGETS['sweep']} s)")
    print(f"{args.robot}: workspace zeta = {zeta_ws}: {t_ws:.2f} s (target {TARGETS['workspace']} s), "
          f"largest bound {report['workspace_largest_bound']:.3e}")
    for name, rows in tables.items():
        print(f"\n{name}: zeta, largest delta alpha_max (Eq. 9), coefficients simplified, functions evaluated")
        for zeta, bound, simplified, used in rows:
            print(f"  {zeta:>4}  {bound:10.3e}  {simplified:>4}  {used:>4}")
            if simplified == 0:
                print(f"  (zeta >= {zeta}: nothing simplified, the model is exact)")
                break
    return 0 if t_sweep <= TARGETS["sweep"] and t_ws <= TARGETS["workspace"] else 1


if __name__ == "__main__":
    sys.exit(main())
