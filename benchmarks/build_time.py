"""Writes the generated blocks of docs/model.md: the model figures of every shipped robot and the
wall time to build the exact model and its basis decomposition (issue 2's benchmark).

Each measurement runs in a fresh Python process, so that nothing is warm
except what the on-disk cache holds: "cold" uses an empty cache directory,
"warm" the same directory after a first build. Reported: the time of
`exact_model(name)` alone, and of the whole process (interpreter start and
imports included), the median of --repeat runs.

    python benchmarks/build_time.py [--repeat 3] [--panda] [--no-write] [robots ...]

Blocks (benchmarks/docgen.py): `figures` (`figures_rows(names)`, what tests/test_docs.py
recomputes for the small robots), `structure`, `build-time`, and with --panda `panda` (the
Panda's cold build in a fresh process under a 4 GB limit, benchmarks/urdf_scale.py's
measurement; without --panda that block is left as it is).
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


PAGE = "model.md"
FIGURE_ROBOTS = ("planar2", "bartoszewicz3", "puma560_3", "puma560", "ur5", "panda")


def figures_rows(names=FIGURE_ROBOTS) -> list[str]:
    """One markdown row per robot: n, p, coefficients, terms in all, the largest term count (what `zetagen inspect` prints)."""
    import numpy as np

    import generator

    rows = []
    for name in names:
        m = generator.exact_model(name)
        counts = np.count_nonzero(m.K, axis=1)
        top = int(counts.argmax())
        rows.append(f"| {name} | {m.n} | {m.p} | {len(m.coefficients)} | {int(counts.sum())} | {int(counts[top])} ({m.coefficients[top]}) |")
    return rows


def figures_block(names=FIGURE_ROBOTS) -> str:
    return "\n".join(["| robot | n | p | distinct nonzero coefficients | terms in all | largest term count |",
                      "|---|---|---|---|---|---|"] + figures_rows(names)) + "\n"


def structure_block() -> str:
    """The functions of each coefficient of bartoszewicz3 and puma560_3's p, from the model."""
    import numpy as np

    import generator

    m = generator.exact_model("bartoszewicz3")
    sets = {c: "{" + ", ".join(m.basis[l] for l in np.flatnonzero(m.K[i])) + "}" for i, c in enumerate(m.coefficients)}
    shown = [c for c in m.coefficients if c[0] in "dg"]
    m3 = generator.exact_model("puma560_3")
    return ("For `bartoszewicz3` (the structure NOTES.md derives): " + ", ".join(f"{c} = {sets[c]}" for c in shown)
            + "; the h_ijk are the derivatives of the d's.\n\n"
            f"For puma560_3 the paper quotes p = 17 for its PUMA parameter set; with the Corke & Armstrong-Hélouvry "
            f"parameters (several products of inertia and centre-of-mass offsets are zero) {m3.p} functions carry "
            "nonzero coefficients.\n")


def panda_block() -> str:
    """The Panda's basis (from the model) and its cold build (a fresh process, benchmarks/urdf_scale.py's measurement)."""
    import numpy as np

    import generator
    from benchmarks import urdf_scale

    m = generator.exact_model("panda")
    built = urdf_scale.run(urdf_scale.MODEL.format(limit=urdf_scale.LIMIT_BYTES, root=str(ROOT), arm="panda"))
    if "error" in built:
        raise RuntimeError(f"the Panda's cold build: {built['error']}")
    rows = [i for i, c in enumerate(m.coefficients) if c.startswith("d")]
    widest = np.abs(m.K[rows]).max(axis=0)  # each function's largest coefficient in D
    above = int(np.count_nonzero(widest > 1e-5 * widest.max()))
    revolute = sum(j.kind == "revolute" for j in m.robot.joints) - 1  # D does not depend on q1
    return ("The Panda's basis is that of a general 7-joint arm: its URDF gives every link a full inertia tensor and "
            f"centre-of-mass offset, so D reaches nearly every combination of q2..q7 with |f_j| <= 2 (5^{revolute} = "
            f"{5 ** revolute} at most; {m.p} carry a coefficient above the rounding level, and {above} a coefficient of D above "
            f"1e-5 of D's largest). It builds in {built['seconds']:.1f} s and {built['rss_mb']:.0f} MB (cold cache, a fresh process); "
            f"transforming once per entry of its θ instead would cost {len(m.theta)} times more.\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("robots", nargs="*", default=["puma560", "bartoszewicz3"])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--panda", action="store_true", help="also measure the Panda's cold build (block `panda`)")
    ap.add_argument("--no-write", action="store_true", help="print, do not rewrite docs/model.md")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    from benchmarks.docgen import write_blocks

    machine = (f"{platform.machine()}, {os.cpu_count()} cores, {platform.processor() or platform.platform()}, "
               f"Python {platform.python_version()}")
    print(f"machine: {machine}")
    print(f"{'robot':<16}{'cold build s':>14}{'cold process s':>16}{'warm build s':>14}{'warm process s':>16}")
    timing = [f"Machine: {machine}; a fresh process per run, the median of {args.repeat}. 1-minute load average at the start: "
        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (above the core count, the times include waiting for other processes).", "",
              "| robot | cold build (s) | cold process (s) | warm build (s) | warm process (s) |", "|---|---|---|---|---|"]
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
        timing.append(f"| {name} | {med(cold, 'build'):.2f} | {med(cold, 'process'):.2f} | {med(warm, 'build'):.2f} | {med(warm, 'process'):.2f} |")
    blocks = {"figures": figures_block(), "structure": structure_block(), "build-time": "\n".join(timing) + "\n"}
    if args.panda:
        blocks["panda"] = panda_block()
    if args.no_write:
        for k, v in blocks.items():
            print(f"--- {k}\n{v}")
    else:
        write_blocks(PAGE, blocks)
        print(f"wrote the generated blocks {', '.join(blocks)} of docs/{PAGE}")


if __name__ == "__main__":
    main()
