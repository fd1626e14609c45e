"""How the exact model's cost grows with the joint count: the basis size p, the peak memory and
the build time of `ExactModel` (basis.decompose) for generic n-joint arms, n = 2..7, each built in
a fresh process without the cache (the build's share: the peak RSS above the interpreter's with numpy and
CasADi loaded); and the estimate `generator.limits.model_memory` makes before
building, which `exact_model` compares with its limit.

The arms are all-revolute with DH twists of 0.7 rad and offsets of 0.1 m, and every inertial
parameter nonzero, so that no term cancels by symmetry: the largest basis an n-joint arm can have.

    python benchmarks/joint_memory.py [--joints 2 3 4 5 6 7] [--write]

--write puts the table into docs/cli.md (its block joint-memory).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def arm(n: int) -> str:
    """A generic n-joint revolute arm in the robot TOML format."""
    lines = [f'name = "generic{n}"', "gravity = [0.0, 0.0, -9.81]", f"viscous_friction = [{', '.join(['0.1'] * n)}]", ""]
    for i in range(1, n + 1):
        lines += ["[[joints]]", f'name = "j{i}"', 'type = "revolute"',
                  "dh = { a = 0.3, alpha = 0.7, d = 0.1, theta = 0.0 }",
                  "limits = { position = [-3.0, 3.0], velocity = 2.0, acceleration = 10.0 }",
                  "link = { mass = 2.0, com = [-0.1, 0.02, 0.03], inertia = [0.03, 0.04, 0.02, 0.001, 0.002, 0.003] }", ""]
    return "\n".join(lines)


CHILD = r"""
import json, resource, sys, time
from generator.robot import load_robot
from generator.limits import model_memory
from generator.model import ExactModel
robot = load_robot(sys.argv[1])
est = model_memory(robot)
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # the interpreter, numpy and CasADi loaded
t0 = time.perf_counter()
m = ExactModel(robot, use_cache=False)
dt = time.perf_counter() - t0
print(json.dumps({"n": robot.n, "p": m.p, "r": len(m.coefficients), "seconds": dt, "estimate": est,
                  "base_rss": base, "peak_rss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024}))
"""


def measure(n: int) -> dict:
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / f"generic{n}.toml"
        path.write_text(arm(n))
        env = dict(os.environ, PYTHONPATH=str(ROOT), ZETAGEN_MAX_MEMORY="1e15")
        out = subprocess.run([sys.executable, "-c", CHILD, str(path)], env=env, capture_output=True, text=True, check=True)
        return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--joints", type=int, nargs="+", default=[2, 3, 4, 5, 6, 7])
    ap.add_argument("--write", action="store_true", help="write the table into docs/cli.md")
    args = ap.parse_args()
    lines = ["| joints n | basis size p | p / 5^(n-1) | coefficients r | build (s) | peak RSS (MiB) | of which the build (MiB) | estimate (MiB) |",
             "|---|---|---|---|---|---|---|---|"]
    print("\n".join(lines), flush=True)
    measure_cache = {}
    for n in args.joints:
        r = measure_cache[n] = measure(n)
        lines.append(f"| {r['n']} | {r['p']} | {r['p'] / 5 ** (r['n'] - 1):.4f} | {r['r']} | {r['seconds']:.1f} | {r['peak_rss'] / 2**20:.0f} | "
                     f"{(r['peak_rss'] - r['base_rss']) / 2**20:.0f} | {r['estimate'] / 2**20:.0f} |")
        print(lines[-1], flush=True)
    rows = [measure_cache[n] for n in args.joints]
    tail = []
    if len(rows) >= 2:
        a, b = rows[-2], rows[-1]
        tail.append(f"From {a['n']} to {b['n']} joints the build's memory grows {(b['peak_rss'] - b['base_rss']) / (a['peak_rss'] - a['base_rss']):.1f}-fold "
                    f"and its time {b['seconds'] / a['seconds']:.1f}-fold.")
    sys.path.insert(0, str(ROOT))
    from generator.limits import model_memory
    from generator.robot import parse_robot

    more = [(k, model_memory(parse_robot(arm(k).encode(), "x")) / 2**30) for k in range(args.joints[-1] + 1, args.joints[-1] + 4)]
    tail.append("Estimated without building: " + ", ".join(f"{k} joints {gib:.3g} GiB" for k, gib in more) + ".")
    print("\n".join(tail))
    lines += ["", " ".join(tail)]
    if args.write:
        sys.path.insert(0, str(ROOT))
        from benchmarks.docgen import write_blocks

        cpu = os.cpu_count()
        write_blocks("cli.md", {"joint-memory": "\n".join(lines) + f"\n\nMeasured on {cpu} cores shared with other jobs (the times vary with the load), one arm at a time, "
                                f"{platform.python_implementation()} {platform.python_version()}.\n"})


if __name__ == "__main__":
    main()
