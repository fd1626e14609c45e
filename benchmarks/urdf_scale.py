"""Scale of the pipeline on imported arms: the UR5 (6 joints) and the Franka Panda (7 joints).

    python benchmarks/urdf_scale.py      # needs example-robot-data (pip install example-robot-data)

Each measurement runs in a fresh process (cold: no model cache) under a 4 GB address-space
limit and a time limit, and prints the wall time and the peak resident memory:
- the exact model and its basis (`exact_model`, uncached): p and the largest term count;
- the full zeta sweep of the trajectory simplifier along the arm's shipped trajectory;
- one simplification at the default zeta (`default_zeta`, the demo's rule), along the
  trajectory and over the workspace.
"""
from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LIMIT_BYTES = 4 * 1024**3
TIMEOUT = 600

_PRELUDE = """
import json, resource, sys, sysconfig, tempfile, time, os, pathlib
resource.setrlimit(resource.RLIMIT_AS, ({limit}, {limit}))
os.environ["ZETAGEN_CACHE_DIR"] = tempfile.mkdtemp()
sys.path.insert(0, {root!r})
import numpy as np
import generator
from generator.robot import load_robot
DATA = pathlib.Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix/share/example-robot-data/robots"
ARMS = {{"ur5": ("ur_description/urdf/ur5_robot.urdf", "tool0"), "panda": ("panda_description/urdf/panda.urdf", "panda_link8")}}
rss = lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
"""

MODEL = _PRELUDE + """
f, tip = ARMS[{arm!r}]
robot = load_robot(str(DATA / f), tip=tip)
t = time.perf_counter()
m = generator.exact_model(robot, use_cache=False)
print(json.dumps({{"seconds": time.perf_counter() - t, "rss_mb": rss(), "p": m.p,
                  "largest_term_count": int(np.count_nonzero(m.K, axis=1).max()), "coefficients": len(m.coefficients)}}))
"""

SWEEP = _PRELUDE + """
from generator.simplify import sweep
m = generator.exact_model({arm!r})
traj = generator.load_trajectory(generator.default_trajectory({arm!r}), m.robot)
t = time.perf_counter()
out = sweep(m, traj)
print(json.dumps({{"seconds": time.perf_counter() - t, "rss_mb": rss(), "zetas": len(out),
                  "selection_ends_at": max(len(s.selected) for s in out)}}))
"""

ONE = _PRELUDE + """
from generator.control.factory import default_zeta
from generator.simplify import simplify
m = generator.exact_model({arm!r})
zeta = default_zeta(m)
t = time.perf_counter()
if {workspace!r}:
    s = simplify(m, zeta, workspace=True)
else:
    s = simplify(m, zeta, generator.load_trajectory(generator.default_trajectory({arm!r}), m.robot))
print(json.dumps({{"seconds": time.perf_counter() - t, "rss_mb": rss(), "zeta": int(zeta), "simplified": len(s.simplified),
                  "functions": len(s.selected), "largest_bound": float(s.bounds["alpha"].max())}}))
"""


def run(code: str) -> dict:
    try:
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=TIMEOUT)
    except subprocess.TimeoutExpired:
        return {"error": f"did not finish within {TIMEOUT} s"}
    if r.returncode != 0:
        last = (r.stderr.strip().splitlines() or ["?"])[-1]
        return {"error": "MemoryError (over the 4 GB limit)" if "MemoryError" in r.stderr or "bad_alloc" in r.stderr else last}
    return json.loads(r.stdout.strip().splitlines()[-1])


def main() -> int:
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; limit 4 GB, {TIMEOUT} s")
    fmt = {"limit": LIMIT_BYTES, "root": str(ROOT)}
    results = {}
    for arm in ("ur5", "panda"):
        results[f"{arm} model + basis (cold)"] = run(MODEL.format(**fmt, arm=arm))
        results[f"{arm} zeta sweep along the trajectory"] = run(SWEEP.format(**fmt, arm=arm))
        for ws in (False, True):
            results[f"{arm} simplify at the default zeta, {'workspace' if ws else 'trajectory'}"] = run(ONE.format(**fmt, arm=arm, workspace=ws))
    for k, v in results.items():
        print(f"{k}: {json.dumps(v)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
