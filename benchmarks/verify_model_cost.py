"""What verify's fresh model costs (issue 18): `zetagen verify` builds the exact model with the cache off
(`exact_model(..., use_cache=False)`), so that a wrong cache entry cannot be in both the C and what it is
compared against. This prints, per robot, the CPU time of that fresh build against a build from a warm
cache, and of the basis decomposition alone against `cache.load` and `cache.compare` (the model check).

CPU seconds of this process (`time.process_time`), the median of --repeat runs: on a shared machine
the wall time mostly measures the other processes. verify builds the model once in its own process and
once in the sanitizer process that runs alongside (a third time with --target).

    python benchmarks/verify_model_cost.py [--repeat 5] [robots ...]   (default: bartoszewicz3 puma560)

Prints only; no page of docs/ holds these figures.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def cpu(f, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.process_time()
        f()
        times.append(time.process_time() - t)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("robots", nargs="*", default=["bartoszewicz3", "puma560"])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="zetagen-cost-") as d:
        os.environ["ZETAGEN_CACHE_DIR"] = d  # never the user's cache
        measure(args.robots, args.repeat)


def measure(robots: list[str], repeat: int) -> None:
    import generator
    from generator import basis, cache
    from generator.dynamics import build_symbolic, parameter_layout

    print("robot | fresh ExactModel (s) | warm-cache ExactModel (s) | decompose (s) | cache.load (s) | cache.compare (s)")
    for name in robots:
        robot = generator.load_robot(name)
        m = generator.exact_model(robot)  # fills the cache
        sym = build_symbolic(robot)
        _, theta, _ = parameter_layout(robot)
        row = [cpu(lambda: generator.exact_model(robot, use_cache=False), repeat),
               cpu(lambda: generator.exact_model(robot), repeat),
               cpu(lambda: basis.decompose(sym, robot.revolute, theta), repeat),
               cpu(lambda: cache.load(robot), repeat),
               cpu(lambda: cache.compare(robot, m.decomposition), repeat)]
        print(f"{name} | " + " | ".join(f"{v:.4f}" for v in row))


if __name__ == "__main__":
    main()
