"""Record the robust gain design's gains for the test of issue 20's speed-up: tests/data/design_gains.json.

    PYTHONPATH=. python benchmarks/design_reference.py [ROBOT ...] [--out PATH]

Each entry is `control.design.design(m, trajectory, 0.002, law="robust")` (default settle, zeta and measurement
chain) on the robot's shipped default trajectory: W, P_qq, Omega, the boundary layer, dt, dc1 and the numbers the
design placed them from. Floats are written by json (repr, so they read back exactly): tests/test_design_speed.py
compares a fresh design with them by ==. The file records the commit it was produced at.
"""
from __future__ import annotations

import argparse
import json
import subprocess
from pathlib import Path

from generator.control.design import design
from generator.model import exact_model
from generator.trajectory import default_trajectory, load_trajectory

ROOT = Path(__file__).resolve().parent.parent
DT = 0.002


def record(robot: str, law: str = "robust") -> dict:
    """The design's gains and placement numbers for `robot` at DT (floats and nested lists)."""
    m = exact_model(robot)
    d = design(m, load_trajectory(default_trajectory(robot), m.robot), DT, law=law)
    g = d.gains
    return {"law": law, "dt": g.dt, "W": g.W.tolist(), "Pqq": g.Pqq.tolist(), "Omega": g.Omega.tolist(),
            "Ptheta": g.ptheta_spec if isinstance(g.ptheta_spec, float) else list(g.ptheta_spec),
            "boundary_layer": g.boundary_layer, "dc1": g.dc1, "placed": d.placed, "fast": d.fast,
            "tracking_placed": d.tracking_placed, "layer_bound": d.layer_bound, "floor": d.floor}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("robots", nargs="*", default=["bartoszewicz3", "planar2"])
    ap.add_argument("--out", type=Path, default=ROOT / "tests" / "data" / "design_gains.json")
    args = ap.parse_args()
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    doc = {"command": "PYTHONPATH=. python benchmarks/design_reference.py " + " ".join(args.robots), "commit": commit,
           "designs": {r: record(r) for r in args.robots}}
    args.out.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
