"""What the proved bounds cost, and how tight they are: writes docs/bounds.md.

For each robot at the demo's zeta (half its largest term count), along its default trajectory:
Eq. 9 (the maximum along the trajectory), Eq. 10 (over the tube of E_q for 0.2 rad initial
errors, the paper's gains) and the workspace box. For each: the ratio bound / found per
simplified coefficient (largest and median), and the wall time of the search alone
(`found`, the dense samples and local searches) against the search with its proof (`both`).

    python benchmarks/bounds_cost.py [--robots bartoszewicz3 puma560] [--repeat 1] [--out docs/bounds.md]
"""
from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import generator  # noqa: E402
from generator import bounds, search  # noqa: E402
from generator.control.factory import default_zeta  # noqa: E402
from generator.simplify import simplify  # noqa: E402


def timed(fn, repeat: int):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def measure(name: str, repeat: int) -> list[dict]:
    m = generator.exact_model(name)
    traj = generator.load_trajectory(generator.default_trajectory(name), m.robot)
    zeta = default_zeta(m)
    rows = []
    s = simplify(m, zeta, traj)
    E = bounds.error_set(m, traj.sample(0.0)[0], 0.2)
    w = simplify(m, zeta, workspace=True)
    cases = [("Eq. 9, along the trajectory", s.search, (m.K - s.K)[list(s.simplified)]),
             ("Eq. 10, the tube of E_q", bounds._search(s, E), (m.K - s.K)[list(s.simplified)]),
             ("Eq. 9, the workspace box", w.search, (m.K - w.K)[list(w.simplified)])]
    for label, srch, dk in cases:
        t_found, alone = timed(lambda: srch.found(dk), repeat)
        t_both, mx = timed(lambda: srch.both(dk), repeat)
        tiny = np.finfo(float).tiny
        ratio = mx.bound / np.maximum(mx.found, tiny)
        assert np.all(mx.bound >= mx.found) and np.all(mx.found >= alone)
        rows.append({"robot": name, "zeta": zeta, "case": label, "coefficients": len(dk), "max": float(ratio.max()),
                     "median": float(np.median(ratio)), "t_found": t_found, "t_both": t_both,
                     "missed": float((mx.found / np.maximum(alone, tiny)).max() - 1.0)})
    return rows


def page(rows: list[dict], command: str) -> str:
    machine = f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, numpy {np.__version__}"
    lines = [
        "# Proved bounds: how tight, and what they cost",
        "",
        f"Written by `{command}`; nothing on this page is typed by hand.",
        "",
        "Every maximum the robust and adaptive laws rely on (Eq. 9 along the trajectory, Eq. 10 over",
        "the tube of E_q, the workspace box, and what is built from them: the matrices of Eqs. 26-33,",
        "Eq. 44 over the payload set, the pruning's torque bound and the constant rho) is reported as",
        "`bound`, a proved upper bound, beside `found`, the largest value the search evaluated.",
        "The proof (`generator/remainder.py`, `generator/search.py`) covers the domain with cells; a",
        "cell's bound is Taylor's at its centre, with the exact value, gradient and Hessian there and a",
        "third-order remainder from sum_l |c_l| |k_l|^3 (second order with the gradient bound for bases",
        "with prismatic monomials); the time derivatives of the reference come from the trajectory's",
        "own proved bounds (`Trajectory.sup`: Bernstein coefficients of each quintic piece, harmonic",
        "amplitudes of a Fourier series). Cells whose bound exceeds (1 + tol) found are halved, with",
        f"tol = {search.TOL:g} along the trajectory and {search.CELL_TOL:g} over the tube and the box,",
        f"until none does or {search.BUDGET:.3g} basis-function evaluations ({search.TUBE_BUDGET:.3g} over the tube) are spent; then the bound",
        "stands as it is, looser but still proved, and never above the triangle inequality sum_l |c_l|.",
        "",
        f"Measured on {machine}; times are the median of the runs, the machine shared with other work.",
        "",
        "| robot | zeta | maximum | coefficients | bound / found, largest | median | what the search alone missed | search alone (s) | with the proof (s) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['robot']} | {r['zeta']} | {r['case']} | {r['coefficients']} | {r['max']:.4f} | {r['median']:.4f} | "
                     f"{100 * r['missed']:.3g} % | {r['t_found']:.2f} | {r['t_both']:.2f} |")
    lines += ["", "'What the search alone missed': how far above the search's own largest value (dense samples",
              "and local ascent, what earlier versions reported as the maximum) the cells' centres found one,",
              "largest over the coefficients.", "",
              "A ratio at the tolerance's 1 + tol means the cells stopped there; one above it, that the",
              "budget ran out first (the workspace boxes of six joints: the cells needed grow with the",
              "box's volume in every joint the coefficient depends on).", ""]
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="*", default=["bartoszewicz3", "puma560"])
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--out", default=str(ROOT / "docs" / "bounds.md"))
    args = ap.parse_args()
    rows = [r for name in args.robots for r in measure(name, args.repeat)]
    text = page(rows, "python benchmarks/bounds_cost.py")
    tmp = Path(args.out).with_suffix(".md.tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(args.out)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
