"""Wall time to build the exact model and its basis decomposition (issue 2's benchmark).

Each measurement runs in a fresh Python process, so that nothing is warm
except what the on-disk cache holds: "cold" uses an empty cache directory,
"warm" the same directory after a first build. Reported: the time of
`exact_model(name)` alone, and of the whole process (interpreter start and
imports included), the median of --repeat runs.

    python benchmarks/build_time.py [--repeat 3] [robots ...]
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHILD = """
import json, sys, time
t0 = time.perf_counter()
from generator import exact_model
t1 = time.perf_counter()
m = exact_model(sys.argv[1])
t2 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "build": t2 - t1, "p": m.p}))
"""


def run(name: str, cache: str) -> dict:
    env = dict(os.environ, ZETAGEN_CACHE_DIR=cache, PYTHONPATH=str(ROOT))
    start = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", CHILD, name], env=env, capture_output=True, text=True, check=True)
    total = time.perf_counter() - start
    data = json.loads(out.stdout)
    data["process"] = total
    return data


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("robots", nargs="*", default=["puma560", "bartoszewicz3"])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, {platform.processor() or platform.platform()}, Python {platform.python_version()}")
    print(f"{'robot':<16}{'cold build s':>14}{'cold process s':>16}{'warm build s':>14}{'warm process s':>16}")
    for name in args.robots:
        cold, warm = [], []
        for _ in range(args.repeat):
            d = tempfile.mkdtemp(prefix="zetagen-bench-")
            try:
                cold.append(run(name, d))
                warm.append(run(name, d))
            finally:
                shutil.rmtree(d)
        med = lambda rows, key: statistics.median(r[key] for r in rows)  # noqa: E731
        print(f"{name:<16}{med(cold, 'build'):>14.3f}{med(cold, 'process'):>16.3f}{med(warm, 'build'):>14.3f}{med(warm, 'process'):>16.3f}")


if __name__ == "__main__":
    main()
