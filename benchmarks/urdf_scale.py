"""Scale of the pipeline on imported arms: the UR5 (6 joints) and the Franka Panda (7 joints).

    python benchmarks/urdf_scale.py      # needs example-robot-data (pip install example-robot-data)

Each measurement runs in a fresh process (cold: no model cache) under a 4 GB address-space
limit and a time limit, and prints the wall time and the peak resident memory:
- the exact model and its basis (`exact_model`, uncached): p and the largest term count;
- the full zeta sweep of the trajectory simplifier (UR5: along its shipped trajectory);
- for the Panda, the first stage of the basis alone (the transform of D), which gives the
  size of the basis even where the whole build does not fit.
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
m = generator.exact_model("ur5")
traj = generator.load_trajectory("ur5_default")
t = time.perf_counter()
from generator.simplify import sweep
out = sweep(m, traj)
print(json.dumps({{"seconds": time.perf_counter() - t, "rss_mb": rss(), "zetas": len(out)}}))
"""

TRANSFORM = _PRELUDE + """
import casadi as ca
from generator import basis, dynamics
f, tip = ARMS["panda"]
robot = load_robot(str(DATA / f), tip=tip)
n = robot.n
t = time.perf_counter()
sym = dynamics.build_symbolic(robot)
upper = [(i, j) for i in range(n) for j in range(i, n)]
d = ca.vertcat(*[sym.D[i, j] for i, j in upper])
jd = ca.Function("jd", [sym.q], [ca.vec(ca.jacobian(d, sym.theta).T)])
raw = basis.sample_and_transform(jd, [0] + [2] * (n - 1), np.ones(n, bool), len(upper) * sym.theta.shape[0])
series = basis.canonical_terms(raw, n)
print(json.dumps({{"seconds": time.perf_counter() - t, "rss_mb": rss(), "fourier_terms_of_D": len(raw),
                  "cos_sin_functions_of_D": len(series)}}))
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
    results = {"ur5 model + basis": run(MODEL.format(limit=LIMIT_BYTES, root=str(ROOT), arm="ur5")),
               "ur5 zeta sweep": run(SWEEP.format(limit=LIMIT_BYTES, root=str(ROOT))),
               "panda D transform": run(TRANSFORM.format(limit=LIMIT_BYTES, root=str(ROOT))),
               "panda model + basis": run(MODEL.format(limit=LIMIT_BYTES, root=str(ROOT), arm="panda"))}
    for k, v in results.items():
        print(f"{k}: {json.dumps(v)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
