"""`zetagen demo`: the whole job on the paper's arm, with progress on the terminal.

bartoszewicz3, the robust law (Eq. 34 with the Eq. 44 bounds for a last-link mass of
0.8 to 1.2 of nominal) at zeta = 2, on gains designed for the measurement chain a drive has
(`control.design` with `control.sensing.Sensing()`: one sample of delay, the filtered encoder
difference; with integral action, `control.integral`) at 2 ms, or 1 ms if the sampled-data check through that chain finds 2 ms unstable;
`--gains paper` takes the paper's printed gains at its 10 ms, or the largest of 5, 2, 1 ms that
the ideal loop's check finds stable. Generates the C, verifies it host-in-the-loop, runs it
in closed loop against the plant with the last link at 1.2 of its mass (and, when mujoco is
installed, against MuJoCo too: firmware_sim.mujoco_plant), then on the realistic loop
(`firmware_sim.realistic`: quantized encoder, the filter, the delay, unmodelled Coulomb
friction, ripple, noise) with its tolerance, and writes everything into the output folder.
What `verify` could not run is named with how to install it; the demo's status is
verify's (`verify.summary`): 1 when a check failed or was not run for want of a tool
not named in `allow`. The realistic loop's tracking is a figure the demo prints and writes
(summary.json "realistic"), with whether it is within the tolerance; it does not set the status.
"""
from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import numpy as np

import generator
from generator.control import make_gains
from generator.control.factory import INITIAL_ERROR
from generator.control.sensing import Sensing
from generator.errors import InputError
from generator.emit import write
from generator.outputs import staged, write_file
from generator.package import VERIFICATION, verification_text

from firmware_sim import mujoco_plant, plots, realistic, realistic_report
from firmware_sim.cbuild import CController
from firmware_sim.loop import simulate
from firmware_sim.plant import Plant, plant_step
from firmware_sim.runs import summarize
from firmware_sim.sampled import check
from . import pipeline
from .spec import ControllerSpec
from .verify import summary as verdict_of
from .verify import table, verify

ROBOT, LAW, ZETA, PAYLOAD = "bartoszewicz3", "robust", 2, 1.2
PERIODS = (0.01, 0.005, 0.002, 0.001)
# designed gains: 2 ms (500 Hz, a drive's rate; the chain's design is stable there), then 1 ms
DESIGNED_PERIODS = (0.002, 0.001)


def run(out: str | Path = "zetagen-demo", say=print, allow: tuple[str, ...] = (), gains: str = "designed") -> dict:
    """The demo into `out`; `say` prints progress; `allow`: tools (keys of verify.TOOLS) whose absence does not
    fail the status; gains: "paper" or "designed" (`control.design` for the robust law at each period tried).
    Returns the summary written to summary.json, with "status" the exit status."""
    out = Path(out)
    if shutil.which("gcc") is None and shutil.which("cc") is None:
        raise InputError("zetagen demo", "C compiler", "(none found)", "gcc on the PATH to build the controller (apt install gcc)")
    # written beside `out` and moved into it at the end: an interrupted demo leaves no half-written folder
    with staged(out) as work:
        t0 = time.perf_counter()

        def step(msg: str) -> None:
            say(f"[{time.perf_counter() - t0:5.1f} s] {msg}")

        step(f"exact model of {ROBOT}")
        m = pipeline.model_of(ROBOT)  # the model its stages build on
        traj = generator.load_trajectory(generator.default_trajectory(ROBOT))
        step(f"p = {m.p} basis functions; simplifying to zeta = {ZETA} along {traj.name}, bounds over the payload set")
        chosen, law, verdicts = None, None, []
        periods = DESIGNED_PERIODS if gains == "designed" else PERIODS
        for ts in periods:
            if gains == "designed":
                from generator.control.design import design

                g = design(m, traj, ts, law=LAW, zeta=ZETA).gains
            else:
                g = make_gains(m.n, dt=ts)
            spec = ControllerSpec.create(m.robot, LAW, g, traj, zeta=ZETA)
            law = pipeline.stages(spec).law
            # the designed gains are checked through the chain they were designed for, the paper's on the ideal loop
            v = check(Plant(m, PAYLOAD), law, traj, ts, points=21, sensing=Sensing() if gains == "designed" else None)
            verdicts.append(v)
            step(v.summary())
            if gains == "designed" and law.gains.integral > 0:
                step(f"integral action k_i = {law.gains.integral:.4g} 1/s (the designed slow rate), the reference shift "
                     f"clamped at {law.gains.integral_limit:g} rad")
            if v.stable:
                chosen = ts
                break
        if chosen is None:
            raise RuntimeError("no sampling period of 10, 5, 2 or 1 ms is stable for the demo")
        if gains == "designed":
            if chosen != periods[0]:
                step(f"the designed loop is unstable at {periods[0] * 1e3:g} ms: using {chosen * 1e3:g} ms")
        elif chosen != PERIODS[0]:
            step(f"the paper's 10 ms is unstable for this arm: using {chosen * 1e3:g} ms, the largest of 5, 2, 1 ms that is stable")
        step("generating C (double)")
        gen = pipeline.build(spec).generated  # the law of the chosen period again: the pipeline's memo has it
        write(gen, work)
        step(f"wrote {', '.join(sorted(gen.files))} into {out}/")
        step("verifying: compilers, Cortex-M4 build, torques, closed loop, sanitizers, operation count")
        checks = verify(work)
        say(table(checks))
        verdict, status = verdict_of(checks, allow, command="verification")
        write_file(work / VERIFICATION, verification_text(work, sorted(gen.files),
                                                          table(checks), verdict, "zetagen demo"))
        step(f"closed loop with the compiled controller, last-link mass {PAYLOAD}x, {traj.tf:g} s")
        c = CController(work, gen.prefix, "double")
        h = plant_step(chosen)
        cl = simulate(Plant(m, PAYLOAD), c.step, traj, float(traj.tf), chosen, h, INITIAL_ERROR, state=c.initial_state())
        summ = summarize(LAW, cl, m, law.gains, chosen, PAYLOAD)
        mj, mj_diff = None, float("nan")
        if mujoco_plant.available():  # the same loop against MuJoCo, the independent plant (docs/mujoco.md)
            step(f"the same closed loop against MuJoCo (RK4 at {mujoco_plant.TIMESTEP:g} s)")
            mj_run = simulate(mujoco_plant.MujocoPlant(m, PAYLOAD), c.step, traj, float(traj.tf), chosen, h, INITIAL_ERROR, state=c.initial_state())
            mj = summarize(LAW, mj_run, m, law.gains, chosen, PAYLOAD)
            if len(mj_run.t) == len(cl.t):
                mj_diff = float(np.abs(mj_run.q - cl.q).max())
        step("the compiled controller on the realistic loop: " + "; ".join(realistic.Imperfections().at(chosen).describe(m.robot)))
        real = realistic_report.report(m, c, LAW, law.gains, traj, realistic.Imperfections(), PAYLOAD, INITIAL_ERROR)
        plots.figures(cl, LAW, work, f"{ROBOT}, generated {LAW} law", plots.remedy(law), real.tolerance)
        ops, ops_exact = gen.report["ops"], gen.report["ops_exact"]
        summary = {
            "robot": ROBOT, "law": LAW, "zeta": ZETA, "dt": chosen, "paper_dt_stable": verdicts[0].stable,
            "spectral_radius": verdicts[-1].spectral_radius, "ops": ops, "ops_exact": ops_exact,
            "largest_bound": float(law.simplified.bounds["alpha"].max()), "payload": PAYLOAD,
            "rms_error": summ.rms_error, "max_error_final_second": summ.max_error_final_second,
            "mujoco": None if mj is None else {"rms_error": mj.rms_error, "max_error_final_second": mj.max_error_final_second,
                                               "diverged": mj.diverged, "max_difference_from_rk4": mj_diff},
            "gains": gains, "integral": float(law.gains.integral), "realistic": {"rms_error": real.summary.rms_error, "diverged": real.summary.diverged,
                                          "max_error_final_second": real.summary.max_error_final_second,
                                          "tolerance": real.tolerance, "within": real.passed,
                                          "chattering": real.summary.chattering, "saturation_time": real.saturation_time},
            "checks": {ch.name: {"outcome": ch.outcome, "detail": ch.detail, "missing": ch.missing} for ch in checks},
            "not_applicable": dict(checks.not_applicable), "status": status, "seconds": time.perf_counter() - t0,
        }
        (work / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        say("")
        say(f"operations per step: simplified {LAW} law {ops['total']} (sin {ops['sin']}, cos {ops['cos']}), "
            f"exact law {ops_exact['total']} (sin {ops_exact['sin']}, cos {ops_exact['cos']})")
        lo, hi = law.gains.payload_range
        if ops["total"] >= ops_exact["total"]:
            # the newcomer's first question: why simplify, if the exact law is the cheaper one here
            say(f"why the simplified law although the exact one is cheaper on this arm: the exact law is exact for the "
                f"nominal last link only, the robust law is built (Eq. 44) to track for every last-link mass from {lo:g} to "
                f"{hi:g} of nominal, here {PAYLOAD}x; on a larger arm it can also be the cheaper one (the PUMA 560's "
                f"pruned robust laws: docs/operation-counts.md)")
        say(f"bounds: largest coefficient error (Eq. 9) {summary['largest_bound']:.3g}; Eq. 44 over the payload set: "
            f"dG = {np.round(law.dG, 3).tolist()} N m")
        say(f"tracking from 0.2 rad with a {PAYLOAD}x last link at T_s = {chosen * 1e3:g} ms: RMS q_e {summ.rms_error:.4f} rad, "
            f"max |q_e| over the last second {summ.max_error_final_second:.4f} rad")
        if mj is not None:
            say(f"against MuJoCo: RMS q_e {mj.rms_error:.4f} rad, max |q_e| over the last second {mj.max_error_final_second:.4f} rad, "
                f"max |q_MuJoCo - q_RK4| {mj_diff:.2e} rad")
        r = real.summary
        say(f"realistic loop from 0.2 rad with a {PAYLOAD}x last link (`zetagen simulate --realistic`): " +
            ("DIVERGED" if r.diverged else f"RMS q_e {r.rms_error:.4f} rad, max |q_e| over the last second "
             f"{r.max_error_final_second:.4f} rad ({'within' if real.passed else 'NOT within'} the tolerance "
             f"{real.tolerance:g} rad), chattering {r.chattering:.4g} N m/s"))
        say(verdict)
        say(f"plots and files in {out}/")
        step("done")
    return summary
