"""Operations per step against zeta, with the bound and the closed-loop tracking each zeta gives.

For every zeta the simplified law (Eq. 34 with the Eq. 9 bounds of the
trajectory simplification) is lowered to the IR and counted, and run in closed
loop against the nominal plant from 0.2 rad initial error. Zetas past the
largest term count give the exact model, so they repeat the last row.

The exact law is the one `zetagen generate --law exact` emits (`pipeline.stages` of its spec, `lowering.cheapest_exact`:
the Christoffel or the Slotine-Li form, whichever lowers to fewer estimated cycles), and its
count and its closed loop are both of that law.

With `imp` (a `firmware_sim.realistic.Imperfections`, `zetagen ops --realistic`) each closed loop is the realistic
one instead (quantized encoder, the filtered difference, the delay, the robot file's torque limits, unmodelled
Coulomb friction and ripple, noise), and every row also gives the torque's chattering (total variation per second,
`runs.summarize`) and the saturation time.
"""
from __future__ import annotations

import numpy as np

from generator.control import SimplifiedLaw
from generator.control.factory import INITIAL_ERROR, integrated, make_law
from generator.lowering import build
from generator.progress import task
from generator.simplify import sweep

from firmware_sim import realistic
from firmware_sim.loop import References, simulate
from firmware_sim.plant import Plant, plant_step
from firmware_sim.runs import summarize

from . import pipeline
from .spec import ControllerSpec


def loop_figures(m, law, traj, gains, t_final: float, qe0: float, imp=None) -> dict:
    """The closed loop of `law` from qe0 (rad) to t_final (s): rms_error, max_error_last_second (rad), chattering
    (N m / s), saturation_time (s), diverged; on the ideal loop (`loop.simulate`, the nominal plant) or, with `imp`,
    the realistic one (`realistic.simulate` on `realistic.plant`)."""
    h = plant_step(gains.dt)
    if imp is None:
        cl = simulate(Plant(m), law.step, traj, t_final, gains.dt, h, qe0, state=law.initial_state())
        saturated = 0.0
    else:
        imp = imp.at(gains.dt)
        cl = realistic.simulate(realistic.plant(m, traj, imp), law.step, traj, imp, t_final, gains.dt, h, qe0,
                                state=law.initial_state())
        saturated = cl.saturation_time
    if cl.diverged:
        return {"rms_error": float("inf"), "max_error_last_second": float("inf"), "chattering": float("inf"),
                "saturation_time": saturated, "diverged": True}
    s = summarize(law.name, cl, m, gains, gains.dt, 1.0)
    return {"rms_error": s.rms_error, "max_error_last_second": s.max_error_final_second, "chattering": s.chattering,
            "saturation_time": saturated, "diverged": False}


def ops_sweep(m, traj, gains, zetas=None, t_final: float | None = None, say=None, dc1: str = "k",
              all_candidates: bool = False, imp=None) -> dict:
    """{"rows": [...], "exact": {...}}: per zeta the ops (by kind), cycles, largest bound, RMS and final max |q_e|.

    "exact" is the emitted exact law (what `generate --law exact` writes): its form, ops, cycles,
    the candidates of its own factorisation of C and its closed loop. all_candidates: also build
    the other factorisation, so that "candidates" lists every form both were lowered to (the
    Christoffel build of a large arm takes as long as the emitted one). imp: the realistic loop's imperfections
    (module docstring), None for the ideal loop."""
    zetas = list(range(1, m.p + 1)) if zetas is None else list(zetas)
    t_final = float(traj.tf) if t_final is None else t_final
    h = plant_step(gains.dt)
    plant = Plant(m)
    refs = References(traj)  # every closed loop below samples the same instants

    def closed_loop(law) -> dict:
        if imp is not None:
            return loop_figures(m, law, traj, gains, t_final, INITIAL_ERROR, imp)
        cl = simulate(plant, law.step, refs, t_final, gains.dt, h, INITIAL_ERROR, state=law.initial_state())
        if cl.diverged:
            return {"rms_error": float("inf"), "max_error_last_second": float("inf")}
        last = cl.t >= cl.t[-1] - 1.0
        return {"rms_error": float(np.sqrt(np.mean(cl.qe**2))), "max_error_last_second": float(np.abs(cl.qe[last]).max())}

    top = int(np.count_nonzero(m.K, axis=1).max())
    rows, cache = [], None
    with task("ζ sweep: simplifying every ζ"):
        simplified = sweep(m, traj, zetas=zetas)
    with task("ζ sweep: lowering and closed loop", total=len(simplified)) as t:
        for s in simplified:
            if s.zeta > top and cache is not None:
                rows.append(dict(cache, zeta=s.zeta))
                t.advance()
                continue
            law = integrated(SimplifiedLaw(s, gains, dc1=dc1), gains)
            b = build(law)
            loop = closed_loop(law)
            rms = loop["rms_error"]
            row = {"zeta": s.zeta, "form": b.form, "ops": b.program.ops(), "cycles": b.program.cycles(),
                   "largest_bound": float(s.bounds["alpha"].max()), "functions": len(s.used_functions()), **loop}
            rows.append(row)
            if s.zeta >= top:
                cache = row
            if say:
                say(f"zeta {s.zeta}: {row['ops']['total']} operations, bound {row['largest_bound']:.3g}, RMS q_e {rms:.4g} rad")
            t.advance()
    with task("ζ sweep: the exact law and its closed loop"):
        st = pipeline.stages(ControllerSpec.create(m.robot, "exact", gains, traj))  # the law `generate --law exact` emits
        ex, b = st.law, st.built
        candidates = dict(b.candidates)
        if all_candidates:
            other = "christoffel" if ex.coriolis == "slotine-li" else "slotine-li"
            candidates.update(build(make_law("exact", m, gains, None, coriolis=other)).candidates)
        exact = {"form": b.form, "coriolis": ex.coriolis, "ops": b.program.ops(), "cycles": b.program.cycles(),
                 "candidates": candidates, **closed_loop(ex)}
    return {"robot": m.robot.name, "trajectory": traj.name, "dt": gains.dt, "t_final": t_final, "rows": rows, "exact": exact,
            "loop": "ideal" if imp is None else "realistic",
            "imperfections": None if imp is None else {k: getattr(imp.at(gains.dt), k) for k in imp.__dataclass_fields__}}
