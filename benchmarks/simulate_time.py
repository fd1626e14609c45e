"""Wall time of a closed-loop simulation with the Python reference controller (issue 4's benchmark).

puma560 along its default trajectory for 10 s, plant RK4 at h = 1 ms, controller
at T_s = 10 ms (zero-order hold), the exact law (Eq. 16). The paper's gains
(W = 40I) are past the sampled-data limit of this arm at 10 ms (the check
predicts spectral radius 2.2; the run diverges and stops early), so the timed
run uses W = 10I, which the check predicts stable; both are reported. Target:
<= 2 s on 2 cores. The time excludes building the model (cached) and the law.

    python benchmarks/simulate_time.py [--repeat 3] [--law exact] [--json]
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
from firmware_sim.loop import simulate  # noqa: E402
from firmware_sim.plant import Plant  # noqa: E402
from generator.control.factory import make_law  # noqa: E402
from firmware_sim.sampled import check  # noqa: E402
from generator.control import make_gains  # noqa: E402

TARGET = 2.0


def timed_run(m, traj, law, repeat: int):
    times, cl = [], None
    for _ in range(repeat):
        plant = Plant(m)
        state = law.initial_state()
        t0 = time.perf_counter()
        cl = simulate(plant, law.step, traj, 10.0, 0.01, 0.001, 0.2, state=state)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), cl


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--law", default="exact")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    m = generator.exact_model("puma560")
    traj = generator.load_trajectory("puma560_default")
    report = {"machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.platform()}", "python": platform.python_version(),
              "law": args.law, "t_final": 10.0, "h": 0.001, "Ts": 0.01, "runs": []}
    for W in (10.0, 40.0):
        g = make_gains(6, W=W, dt=0.01)
        law = make_law(args.law, m, g, traj)
        verdict = check(Plant(m), law, traj, 0.01, points=11)
        seconds, cl = timed_run(m, traj, law, args.repeat)
        report["runs"].append({"W": W, "seconds": seconds, "simulated_s": float(cl.t[-1]), "diverged": cl.diverged,
                               "spectral_radius": verdict.spectral_radius, "final_max_error": float(abs(cl.qe[-1]).max())})
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"machine: {report['machine']}, Python {report['python']}")
        for r in report["runs"]:
            end = f"diverged at {r['simulated_s']:.2f} s" if r["diverged"] else f"ran 10 s, final max|q_e| {r['final_max_error']:.3g} rad"
            print(f"puma560, {args.law} law, W = {r['W']:g}I: {r['seconds']:.2f} s wall (target {TARGET} s); "
                  f"sampled-data check spectral radius {r['spectral_radius']:.3f}; {end}")
    return 0 if report["runs"][0]["seconds"] <= TARGET else 1


if __name__ == "__main__":
    sys.exit(main())
