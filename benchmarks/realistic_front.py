"""Issue 20's side-by-side: the PUMA 560's exact law, its `--budget 1%` and its `--max-ops 300` controllers on the
realistic loop, as compiled C.

All three on the same gains: `zetagen gains puma560 --dt 0.002 --law robust` (generator.control.design for the robust
law and the default measurement chain: one sample of delay, the encoder's difference through the filter at 50 Hz),
so that the columns differ by the controller alone. Each is built through the pipeline (`generator.app.pipeline`,
what `zetagen generate puma560 --law exact|robust [--budget 1%|--max-ops 300] --gains designed --dt 0.002` writes),
compiled with cffi and run on the realistic loop with every default imperfection (firmware_sim.realistic: 2^18
counts/rev, 1 count of noise, the filter, one sample of delay, the robot file's torque limits, Coulomb friction 5 % of
the peak torque, 2 % ripple) from 0.2 rad, nominal payload, to t_f + 1 s; then the delay, noise and payload margins
(firmware_sim.realistic_report.margins: the largest value at which max |q_e| over the last second stays within the
tolerance). The tolerance is the issue's 1e-3 rad and, for a controller that does not meet it, also a looser
5e-2 rad at which the margins say something.

    python benchmarks/realistic_front.py            # rewrites the block `front` of docs/realistic-loop.md
    python benchmarks/realistic_front.py --no-write # prints it

Deterministic (the noise is seeded); the page holds no timing.
"""
from __future__ import annotations

import re
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import generator  # noqa: E402
from benchmarks.docgen import blocks_main, fmt  # noqa: E402
from firmware_sim import realistic_report as RR  # noqa: E402
from firmware_sim.cbuild import CController  # noqa: E402
from firmware_sim.realistic import Imperfections  # noqa: E402
from generator.app import pipeline  # noqa: E402
from generator.app.spec import ControllerSpec  # noqa: E402
from generator.control.design import design  # noqa: E402
from generator.emit import write  # noqa: E402
from generator.errors import InputError  # noqa: E402

ROBOT, TS = "puma560", 0.002
TOLERANCES = (1e-3, 5e-2)
CONTROLLERS = (("exact law", "exact", {}), ("robust, --budget 1%", "robust", {"budget": "1%"}),
               ("robust, --max-ops 300", "robust", {"max_ops": 300}))


def _margin(mg) -> str:
    """The largest passing value found, and the smallest failing one tried (or that the search ended passing)."""
    if mg.passed is None:
        return "none"
    return f"≥ {fmt(mg.passed)} (search's end)" if mg.failed is None else f"{fmt(mg.passed)} (fails at {fmt(mg.failed)})"


def rows() -> list[str]:
    m = generator.exact_model(ROBOT)
    traj = generator.load_trajectory(generator.default_trajectory(ROBOT), m.robot)
    g = design(m, traj, TS, law="robust").gains
    imp = Imperfections().at(TS)
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for label, law, options in CONTROLLERS:
            try:
                b = pipeline.build(ControllerSpec.create(m.robot, law, g, traj, **options))
            except InputError as e:  # on these gains no pruned controller may be that cheap: take the cheapest, and say so
                cheapest = re.search(r"the cheapest takes (\d+)", str(e))
                if cheapest is None:
                    raise
                options = dict(options, max_ops=int(cheapest.group(1)))
                label = f"robust, --max-ops {cheapest.group(1)} (none within {CONTROLLERS[-1][2]['max_ops']})"
                b = pipeline.build(ControllerSpec.create(m.robot, law, g, traj, **options))
            d = Path(tmp) / f"c{len(out)}"
            write(b.generated, d)
            c = CController(d, b.generated.prefix, "double")
            r = RR.report(m, c, label, g, traj, imp)
            s = r.summary
            cells = [label, str(b.generated.report["ops"]["total"]), fmt(s.rms_error), fmt(s.max_error_final_second),
                     fmt(s.chattering), f"{r.saturation_time:g} s"]
            for tol in TOLERANCES:
                mg = {x.name: x for x in RR.margins(m, c, traj, imp, TS, tol)}
                cells += [_margin(mg["delay"]), _margin(mg["noise"]), _margin(mg["payload"])]
            out.append("| " + " | ".join(cells) + " |")
    return out


def block() -> str:
    head = ["| controller | operations per step | RMS q_e (rad) | max \\|q_e\\| last second (rad) | chattering (N m/s) | "
            "saturated | delay margin at 1e-3 rad (ms) | noise margin (counts) | payload margin (x) | "
            "delay margin at 5e-2 rad (ms) | noise margin (counts) | payload margin (x) |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    return "\n".join(head + rows()) + "\n"


def main() -> int:
    return blocks_main("realistic-loop.md", {"front": block}, __doc__.splitlines()[0])


if __name__ == "__main__":
    sys.exit(main())
