"""`zetagen pareto`: operations per step against the certified bound and the closed-loop tracking.

Every pruned controller of `generator.app.front.candidates` (and the paper's plain
zeta selections, for comparison) is run in closed loop against the nominal
plant twice: from the initial error its bounds assume (the E_q of Eq. 42) and
from rest on the trajectory, where what remains is the model error and the
sampling alone. Both are RMS |q_e| over the trajectory, all joints. The
tracking front is on the second: from 0.2 rad the initial transient, the same
for every law (about 0.13 rad on the PUMA 560), dominates the first.

With `imp` (`zetagen pareto --realistic`) both runs are on the realistic loop
(`firmware_sim.realistic`: quantized encoder, filtered difference, delay, the torque
limits, unmodelled Coulomb friction and ripple, noise), and each candidate also gets
the torque's chattering from the initial error (total variation per second), the
third column issue 20 asks the pruning to be judged on.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from generator.control.factory import INITIAL_ERROR, make_law
from generator.lowering import cheapest_exact
from generator.progress import task
from generator.app.front import candidates, front
from generator.app.ops import loop_figures

from firmware_sim.loop import simulate
from firmware_sim.plant import Plant, plant_step

# Armstrong, Khatib and Burdick (1986), published counts for the PUMA 560 (dynamics only): the explicit
# model (739 multiplications and 426 additions), its 1 %-significance simplification, and their
# recursive Newton-Euler formulation. Cited, not computed: every page quotes them from here.
AKB_EXPLICIT_MUL, AKB_EXPLICIT_ADD = 739, 426
AKB_EXPLICIT, AKB_SIMPLIFIED, AKB_RECURSIVE = AKB_EXPLICIT_MUL + AKB_EXPLICIT_ADD, 305, 1560


def paper_zetas(m) -> list[int]:
    """A spread of the paper's zeta up to the largest term count (past it nothing is simplified)."""
    top = int(np.count_nonzero(m.K, axis=1).max())
    return sorted({z for z in (1, 2, 4, 8, 16, 32) if z < top} | {top})


def pareto(m, trajectory, gains, law: str = "robust", zeta: int | None = None, qe0: float = INITIAL_ERROR, thresholds=None,
           zetas=None, per_coefficient: bool = False, say=None, imp=None) -> dict:
    """{"candidates", "front_bound", "front_rms", "exact", "peak", ...}: see the module docstring; imp the realistic
    loop's `Imperfections` (None: the ideal loop)."""
    from generator.app.front import THRESHOLDS

    mo, cands = candidates(m, trajectory, gains, law, zeta, qe0, thresholds=THRESHOLDS if thresholds is None else thresholds,
                           paper_zetas=paper_zetas(m) if zetas is None else zetas, per_coefficient=per_coefficient, say=say)
    plant = Plant(m)
    h = plant_step(gains.dt)

    def rms(lw, e0: float) -> float:
        cl = simulate(plant, lw.step, trajectory, trajectory.tf, gains.dt, h, e0, state=lw.initial_state())
        return float("inf") if cl.diverged else float(np.sqrt(np.mean(cl.qe**2)))

    def runs(lw) -> tuple[float, float, float | None]:  # RMS from qe0, RMS from rest, chattering from qe0 (realistic)
        if imp is None:
            return rms(lw, qe0), rms(lw, 0.0), None
        a = loop_figures(m, lw, trajectory, gains, float(trajectory.tf), qe0, imp)
        b = loop_figures(m, lw, trajectory, gains, float(trajectory.tf), 0.0, imp)
        return a["rms_error"], b["rms_error"], a["chattering"]

    with task("Pareto front: closed loops per candidate", total=len(cands)) as t:
        for c in cands:
            c.rms, c.rms_from_rest, c.chattering = runs(c.law)
            if say:
                say(f"{c.ops['total']} operations: RMS q_e {c.rms:.4g} rad from {qe0:g} rad, {c.rms_from_rest:.3g} rad from rest")
            t.advance()
    with task("Pareto front: the exact law and its closed loops"):
        exact_law, built = cheapest_exact(m, gains)
        e_rms, _, e_tv = runs(exact_law)
        exact = {"ops": dict(built.program.ops(), cycles=built.program.cycles()), "form": built.form,
                 "rms": e_rms, "rms_from_rest": runs(make_law("exact", m, gains, None, coriolis=exact_law.coriolis))[1], "chattering": e_tv}
    return {"robot": m.robot.name, "trajectory": trajectory.name, "law": law, "dt": gains.dt, "qe0": qe0,
            "peak": mo.peak, "candidates": cands, "front_bound": front(cands, "relative_bound"),
            "front_rms": front(cands, "rms_from_rest"), "exact": exact, "loop": "ideal" if imp is None else "realistic"}


def _row(c, on_bound: bool, on_rms: bool) -> dict:
    return {"threshold": c.threshold, "zeta": c.zeta, "rho": c.rho, "terms": c.terms, "form": c.form,
            "ops": {k: int(v) for k, v in c.ops.items()}, "torque_bound": c.torque_bound.tolist(),
            "relative_bound": c.relative_bound, "rms": c.rms, "rms_from_rest": c.rms_from_rest, "chattering": c.chattering,
            "front_bound": on_bound, "front_rms": on_rms}


def rows(result: dict) -> list[dict]:
    """Every candidate as a plain dict, cheapest first, with its place on the two fronts."""
    fb = {id(c) for c in result["front_bound"]}
    fr = {id(c) for c in result["front_rms"]}
    cands = sorted(result["candidates"], key=lambda c: (c.ops["total"], c.relative_bound))
    return [_row(c, id(c) in fb, id(c) in fr) for c in cands]


def markdown(result: dict) -> str:
    """The table: one line per candidate, the fronts marked."""
    ex = result["exact"]
    real = result.get("loop") == "realistic"
    out = [f"Pareto front of `{result['law']}` controllers for {result['robot']} along `{result['trajectory']}` "
           f"(T_s = {result['dt'] * 1e3:g} ms{', on the realistic loop' if real else ''}). Exact law: {ex['ops']['total']} "
           f"operations, RMS q_e {ex['rms']:.4g} rad from {result['qe0']:g} rad initial error, {ex['rms_from_rest']:.3g} rad "
           f"from rest" + (f", chattering {ex['chattering']:.4g} N m/s." if real else "."), "",
           "| operations | est. cycles | model | rho | terms | certified torque error (% of peak, worst joint) | "
           "RMS q_e from initial error (rad) | RMS q_e from rest (rad) | " + ("chattering (N m/s) | " if real else "") + "front |",
           "|---|---|---|---|---|---|---|---|---|" + ("---|" if real else "")]
    for r in rows(result):
        model = f"pruned at {r['threshold']:g}" if r["threshold"] is not None else f"paper, zeta = {r['zeta']}"
        marks = "/".join(k for k, on in (("bound", r["front_bound"]), ("RMS from rest", r["front_rms"])) if on)
        tv = f"{r['chattering']:.4g} | " if real else ""
        out.append(f"| {r['ops']['total']} | {r['ops']['cycles']} | {model} | {r['rho']} | {r['terms']} | "
                   f"{100 * r['relative_bound']:.3g} | {r['rms']:.4g} | {r['rms_from_rest']:.3g} | {tv}{marks} |")
    return "\n".join(out) + "\n"


def plot(result: dict, path: Path) -> None:
    """Operations against the certified bound (left) and the RMS tracking error (right)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cands = result["candidates"]
    ex = result["exact"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, key, label in ((axes[0], "relative_bound", "certified torque error / peak torque (worst joint)"),
                           (axes[1], "rms_from_rest", "RMS |q_e| from rest on the trajectory [rad]")):
        scale = 100.0 if key == "relative_bound" else 1.0
        for rho, marker in (("state", "o"), ("constant", "s")):
            pts = [c for c in cands if c.threshold is not None and c.rho == rho]
            ax.scatter([c.ops["total"] for c in pts], [scale * getattr(c, key) for c in pts], marker=marker, s=18,
                       facecolors="none" if rho == "state" else "C0", edgecolors="C0", label=f"pruned, rho {rho}")
        paper = [c for c in cands if c.threshold is None]
        ax.scatter([c.ops["total"] for c in paper], [scale * getattr(c, key) for c in paper], marker="^", color="k", s=22,
                   label="paper's zeta sweep")
        fr = front(cands, key)
        ax.step([c.ops["total"] for c in fr], [scale * getattr(c, key) for c in fr], where="post", color="C3", linewidth=1,
                label="front")
        ax.axvline(ex["ops"]["total"], color="C2", linestyle="--", linewidth=0.8, label=f"exact law ({ex['ops']['total']})")
        if result["robot"].startswith("puma560"):
            ax.axvline(AKB_SIMPLIFIED, color="grey", linestyle=":", linewidth=0.8, label=f"Armstrong et al. {AKB_SIMPLIFIED} (dynamics only)")
        if key == "rms_from_rest":
            ax.axhline(ex["rms_from_rest"], color="C2", linewidth=0.8, label="exact law RMS")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("operations per step")
        ax.set_ylabel(("%, " if key == "relative_bound" else "") + label)
        ax.legend(fontsize=7)
    axes[0].set_title(f"{result['robot']}: {result['law']} law")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write(result: dict, out: Path) -> list[Path]:
    """pareto.md, pareto.json and pareto.png into `out` (`generator.outputs.staged`: nothing half-written)."""
    from generator.outputs import staged

    out = Path(out)
    names = ["pareto.md", "pareto.json", "pareto.png"]
    with staged(out) as tmp:
        (tmp / names[0]).write_text(markdown(result))
        summary = {k: result[k] for k in ("robot", "trajectory", "law", "dt", "qe0", "loop")}
        summary.update(peak=result["peak"].tolist(), exact=result["exact"], candidates=rows(result))
        (tmp / names[1]).write_text(json.dumps(summary, indent=2) + "\n")
        plot(result, tmp / names[2])
    return [out / n for n in names]
