"""Generate docs/operation-counts.md (and docs/operation-counts.png, docs/pruning-puma560.png): the zeta sweeps
of planar2, bartoszewicz3, puma560, the UR5 and the Panda, the fixed-point and on-target counts, and the pruning.

    python benchmarks/operation_counts.py        # rewrites the whole page and the plots

It also writes docs/firmware.md's `examples` block (benchmarks/docgen.py) from the on-target table,
when QEMU and arm-none-eabi-gcc are installed.

`robot_section(name)` and `fixed_rows(names)` are what tests/test_docs.py recomputes for the small
robots and compares with the committed page (the page holds no timing inside them).

For each zeta, the simplified law (Eq. 34 with the Eq. 9 bounds) is lowered to
the IR and its operations per control step counted by kind; it is then run in
closed loop (the Python reference, which the generated C equals to 1e-15) from
0.2 rad initial error. The paper's gains; T_s = 2 ms, where the sampled-data
check finds both arms stable (the paper's 10 ms is not, see
docs/paper-reproduction.md).
"""
from __future__ import annotations

import os
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import generator  # noqa: E402
import numpy as np  # noqa: E402
from generator.app.ops import ops_sweep  # noqa: E402
from generator.control import make_gains  # noqa: E402
from generator.lowering import TABLE  # noqa: E402
from generator.ir import KINDS  # noqa: E402

ROBOTS = ("planar2", "bartoszewicz3", "puma560", "ur5", "panda")
# the imported arms' light wrists need gains scaled to their inertia and the Delta C_1 form below Eq. 40 (docs/examples)
GAINS_FILE = {"ur5": ROOT / "docs" / "examples" / "ur5_gains.toml", "panda": ROOT / "docs" / "examples" / "panda_gains.toml"}
DC1 = {"ur5": "alternative", "panda": "alternative"}
# The Panda's laws are counted at a few zetas (each of the largest takes a minute to lower): along its
# trajectory the selection has taken every independent function by zeta ~ 30, and the default zeta
# (half the largest term count, the demo's rule) is added below.
ZETAS = {"panda": [1, 2, 4, 8, 16, 32, 64]}


def gains_for(name: str, n: int):
    from generator.control import load_gains

    if name in GAINS_FILE:
        g = load_gains(str(GAINS_FILE[name]), n)
        return make_gains(n, g.W, g.Pqq, g.Omega, g.ptheta_spec, DT, g.boundary_layer, g.payload_range, g.source)
    return make_gains(n, dt=DT)
DT = 0.002


def regrouping_gain(m) -> tuple[int, int]:
    """Operations of the bare Slotine-Li recursion on the file's inertias and on the regrouped ones."""
    import casadi as ca

    from generator.ir import lower
    from generator.recursive import slotine_li_terms

    ins = [(k, ca.SX.sym(k, m.n)) for k in ("q", "qd", "a", "v")]
    syms = [x for _, x in ins]
    full = slotine_li_terms(m.robot, m.B, *syms, bodies=m.robot.bodies())
    return tuple(lower("f", ins, [("tau", e)]).ops()["total"] for e in (full, slotine_li_terms(m.robot, m.B, *syms)))


def table(result: dict) -> list[str]:
    lines = ["| ζ | " + " | ".join(KINDS) + " | total | est. cycles | functions | largest δα (Eq. 9) | RMS q_e (rad) | max \\|q_e\\| last 1 s (rad) |",
             "|" + "---|" * (len(KINDS) + 7)]
    top = None
    for r in result["rows"]:
        if r["largest_bound"] == 0.0 and top is not None:
            continue  # past the largest term count the model is exact: one row says it
        o = r["ops"]
        lines.append(f"| {r['zeta']} | " + " | ".join(str(o[k]) for k in KINDS) + f" | {o['total']} | {r['cycles']} | {r['functions']} | "
                     f"{r['largest_bound']:.3g} | {r['rms_error']:.4g} | {r['max_error_last_second']:.4g} |")
        if r["largest_bound"] == 0.0:
            top = r["zeta"]
    if top is not None:
        lines.append(f"\nFrom ζ = {top} on nothing is simplified: the simplified law is the exact model in basis form.")
    return lines


def sweep_for(name: str) -> dict:
    """ops_sweep of the robot along its default trajectory, at the zetas the page shows."""
    m = generator.exact_model(name)
    traj = generator.load_trajectory(generator.default_trajectory(name))
    zetas = ZETAS.get(name)
    if zetas is not None:
        from generator.control.factory import default_zeta

        zetas = sorted(set(zetas) | {default_zeta(m)})
    return ops_sweep(m, traj, gains_for(name, m.n), zetas=zetas, say=lambda s: print(name, s, flush=True),
                     dc1=DC1.get(name, "k"), all_candidates=True)


def robot_section(name: str, res: dict | None = None) -> list[str]:
    """The page's section of one robot: the emitted exact law (its count and its own closed loop) and the zeta table."""
    res = sweep_for(name) if res is None else res
    e = res["exact"]
    return [f"## {name}", "",
            f"Exact law (Eq. 16), as `zetagen generate --law exact` emits it: **{e['ops']['total']} operations** "
            f"({e['form']}; candidates: " + ", ".join(f"{k} {v['total']}" for k, v in e["candidates"].items())
            + f"), RMS q_e {e['rms_error']:.4g} rad in closed loop with that same law.", ""] + table(res) + [""]


MAX_OPS, BUDGET, NEAR = 300, 0.01, 0.1  # the pruning's two targets (--max-ops, --budget), "near the exact law's RMS"


def pruning_section() -> list[str]:
    """Issue 6's figures: the front of pruned robust PUMA 560 controllers, and the two targets."""
    import time

    from generator.app.pareto import AKB_SIMPLIFIED, markdown, pareto, plot
    from generator.app.front import pick

    m = generator.exact_model("puma560")
    traj = generator.load_trajectory(generator.default_trajectory("puma560"))
    g = make_gains(m.n, dt=DT)
    t0 = time.perf_counter()
    res = pareto(m, traj, g, "robust", say=lambda s: print("pareto", s, flush=True))
    took = time.perf_counter() - t0
    plot(res, ROOT / "docs" / "pruning-puma560.png")
    ex = res["exact"]
    cands = res["candidates"]
    small = pick(cands, res["peak"], max_ops=MAX_OPS)
    within = [c for c in cands if c.threshold is not None and c.ops["total"] <= MAX_OPS
              and c.rms <= (1 + NEAR) * ex["rms"] and c.rms_from_rest <= (1 + NEAR) * ex["rms_from_rest"]]
    one = pick(cands, res["peak"], BUDGET * res["peak"])
    lo, hi = g.payload_range
    lines = ["## Cost-aware pruning (puma560, robust law)", "",
             "Generated by the same script (`generator.app.pareto.pareto`, what `zetagen pareto puma560` runs; "
             f"{took:.0f} s here). Every term of the exact expansion whose largest torque contribution over the trajectory "
             f"and its tube E_q ({res['qe0']:g} rad initial error) is below a threshold is dropped; the dropped part is bounded by Eq. 10 "
             f"and the robust law (Eq. 34, Eq. 44 payload bounds over {lo:g}–{hi:g}) compensates it. Each candidate is counted by "
             "the code generator's own counter, in two forms of Eq. 34's braces: state-dependent (`state`) or their bound "
             "along the motion under Eq. 30's velocity limits (`constant`, n multiplications). "
             f"RMS |q_e| over the {traj.tf:g} s "
             f"trajectory, all joints, from {res['qe0']:g} rad initial error and from rest.", "",
             "![operations against bound and tracking](pruning-puma560.png)", "",
             f"| | operations | certified torque error (worst joint, % of peak) | RMS q_e from {res['qe0']:g} rad (rad) | RMS q_e from rest (rad) |",
             "|---|---|---|---|---|",
             f"| exact law (Eq. 16, {ex['form']}, the emitted one, counted and run in closed loop) | {ex['ops']['total']} | 0 | "
             f"{ex['rms']:.4g} | {ex['rms_from_rest']:.3g} |"]
    for label, c in ((f"smallest bound within {MAX_OPS} operations (`--max-ops {MAX_OPS}`)", small),
                     (f"cheapest with certified bound <= {100 * BUDGET:g} % of each joint's peak torque (`--budget {100 * BUDGET:g}%`)", one)):
        lines.append(f"| {label}: pruned at {c.threshold:g}, {c.terms} terms, rho {c.rho} | {c.ops['total']} | "
                     f"{100 * c.relative_bound:.3g} | {c.rms:.4g} | {c.rms_from_rest:.3g} |")
    lines += [f"| Armstrong, Khatib and Burdick's 1 %-significance model (dynamics only, no control law) | {AKB_SIMPLIFIED} | "
              "(not certified) | – | – |", "",
              f"Robust controllers within {MAX_OPS} operations whose RMS tracking error is within {100 * NEAR:g} % of the exact law's (both starts): "
              f"{len(within)}" + (f"; the cheapest takes {min(c.ops['total'] for c in within)} operations." if within else "."),
              "", "### Every candidate", ""]
    lines += markdown(res).splitlines()
    return lines


EMBEDDED_ZETA, EMBEDDED_THRESHOLD = 2, 0.003  # bartoszewicz3's robust law, the pruned PUMA 560's threshold (of peak torque)


def embedded_controllers(names=("bartoszewicz3", "puma560")):
    """(robot, label, model, trajectory, law) of the controllers the fixed-point and target tables measure."""
    from generator.control.factory import make_law
    from generator.lowering import cheapest_exact

    for name, label, law_of in (
            ("bartoszewicz3", "exact", lambda m, g, t: cheapest_exact(m, g)[0]),
            ("bartoszewicz3", f"robust, ζ = {EMBEDDED_ZETA}", lambda m, g, t: make_law("robust", m, g, t, EMBEDDED_ZETA)),
            ("puma560", "exact", lambda m, g, t: cheapest_exact(m, g)[0]),
            ("puma560", f"robust, pruned at {100 * EMBEDDED_THRESHOLD:g} %, constant rho",
             lambda m, g, t: make_law("robust", m, g, t, threshold=EMBEDDED_THRESHOLD, rho="constant"))):
        if name not in names:
            continue
        m = generator.exact_model(name)
        traj = generator.load_trajectory(generator.default_trajectory(name))
        yield name, label, m, traj, law_of(m, make_gains(m.n, dt=DT), traj)


def fixed_rows(names=("bartoszewicz3", "puma560")) -> list[str]:
    """The fixed-point table's rows of the named robots' controllers."""
    from generator.fixed import FIXED_KINDS
    from generator.emit import render

    rows = []
    for name, label, m, traj, law in embedded_controllers(names):
        gen = render(law, "exact" if label == "exact" else "robust", "q", None, traj)
        fx = gen.report["fixed"]
        rows.append(f"| {name} | {label} | {gen.report['ops']['total']} | " + " | ".join(str(fx["ops"][k]) for k in FIXED_KINDS)
                    + f" | {fx['ops']['total']} | {max(fx['error_bound']['tau']):.2g} |")
    return rows


def fixed_section() -> list[str]:
    """Operation counts of the fixed-point builds (--scalar q): integer operations per step by kind."""
    from generator.fixed import FIXED_KINDS

    rows = fixed_rows()
    return ["## Fixed-point builds (`--scalar q`)", "",
            "Integer operations per step of the same laws as int32 fixed point ([fixed-point.md](fixed-point.md)): `mul` "
            "32×32→64-bit products (the phase and the interpolation of each sine included), `shift` alignments and rounding "
            "shifts, `add` additions, subtractions and rounding biases, `sat` saturating stores, `cmp` comparisons (sign, "
            "abs), `lut` table look-ups. The largest torque-error bound is the generator's, from the formats.", "",
            "| robot | law | IR operations | " + " | ".join(FIXED_KINDS) + " | total | largest error bound (N m) |",
            "|" + "---|" * (len(FIXED_KINDS) + 5)] + rows + [""]


MEASURED_ON_TARGET: dict[tuple[str, str, str, str], int] = {}  # (robot, label, target, scalar) -> instructions per step


def firmware_block() -> str:
    """docs/firmware.md's example figures, from the target table just measured."""
    from firmware_sim.firmware import CLOCKS_HZ

    def cell(label, target, scalar):
        w = MEASURED_ON_TARGET[("puma560", label, target, scalar)]
        return w, f"{CLOCKS_HZ[target] / w / 1e3:.0f} kHz"

    pruned = next(lb for (nm, lb, _, _) in MEASURED_ON_TARGET if nm == "puma560" and lb != "exact")
    (a, fa), (b, fb) = cell("exact", "cortex-m4", "float"), cell("exact", "cortex-m3", "q")
    (c, fc), (d, fd) = cell(pruned, "cortex-m4", "float"), cell(pruned, "cortex-m3", "q")
    return ("The table for the shipped arms is in [operation-counts.md](operation-counts.md#on-the-target), "
            f"generated by `python benchmarks/operation_counts.py`. For example, the PUMA 560 exact law takes {a} instructions "
            f"per step in float on the M4F (at most {fa}) and {b} in fixed point on the M3 ({fb}). The robust controller "
            f"{pruned.removeprefix('robust, ')} takes {c} and {d} ({fc} and {fd}).\n")


def target_section() -> list[str]:
    """Instructions per step on the emulated targets (firmware_sim.firmware: exact, from QEMU's trace)."""
    import shutil
    import tempfile

    from firmware_sim.firmware import CLOCK_PARTS, CLOCKS_HZ, build, instructions
    from generator.emit import render, write

    if shutil.which("qemu-system-arm") is None or shutil.which("arm-none-eabi-gcc") is None:
        return ["## On the target", "", "(qemu-system-arm or gcc-arm-none-eabi not installed: not measured)", ""]
    cols = [("cortex-m4", "double"), ("cortex-m4", "float"), ("cortex-m4", "q"), ("cortex-m3", "float"), ("cortex-m3", "q")]
    rows = []
    for name, label, m, traj, law in embedded_controllers():
        qr, qdr, qddr = traj.sample(np.array([0.3, 0.6, 0.9]) * traj.tf)
        samples = [(qr[k] + 0.05, qdr[k], qr[k], qdr[k], qddr[k]) for k in range(3)]
        cells, ops = [], None
        for target, scalar in cols:
            with tempfile.TemporaryDirectory() as tmp:
                gen = render(law, "exact" if label == "exact" else "robust", scalar, None, traj)
                ops = gen.report["ops"]["total"]
                write(gen, tmp)
                frac = {k: int(v) for k, v in (gen.report["fixed"] or {}).get("inputs", {}).items()}
                frac.update((gen.report["fixed"] or {}).get("outputs", {}))
                img = build(tmp, gen.prefix, scalar, m.n, target, out=Path(tmp) / "fw")
                worst = max(instructions(img, frac, samples))
            cells.append(f"{worst} ({CLOCKS_HZ[target] / worst / 1e3:.0f} kHz)")
            MEASURED_ON_TARGET[(name, label, target, scalar)] = worst
            print("target", name, label, target, scalar, worst, flush=True)
        rows.append(f"| {name} | {label} | {ops} | " + " | ".join(cells) + " |")
    return ["## On the target", "",
            "Instructions per control step of the generated controller built as firmware (`firmware_sim.firmware`, "
            "arm-none-eabi-gcc -O2, newlib) and run under QEMU (`mps2-an386` Cortex-M4F, `mps2-an385` Cortex-M3), counted "
            "exactly from the execution trace between two markers around the step (the largest of three steps; libm's sin "
            "and cos included). In brackets: the largest control rate the part would sustain if it ran one "
            f"instruction per cycle, at {CLOCK_PARTS['cortex-m4']} and {CLOCK_PARTS['cortex-m3']} (an assumption: flash wait states and multi-cycle instructions lower it; the M4F's "
            "FPU is single precision, so double runs in software there, as float does on the M3). `zetagen verify DIR "
            "--target cortex-m4` measures the same for any controller.", "",
            "| robot | law | IR operations | " + " | ".join(f"{t} {sc}" for t, sc in cols) + " |",
            "|" + "---|" * (len(cols) + 3)] + rows + [""]


def panda_figures(res: dict) -> dict:
    """The figures the page quotes about the Panda: p, d11's terms, where its simplified laws diverge, and how large
    the trajectory fits' coefficients grow at the default zeta against the exact model's."""
    from generator.control.factory import default_zeta
    from generator.simplify import simplify

    m = generator.exact_model("panda")
    counts = np.count_nonzero(m.K, axis=1)
    zeta = default_zeta(m)
    s = simplify(m, zeta, generator.load_trajectory(generator.default_trajectory("panda"), m.robot))
    diverged = [r["zeta"] for r in res["rows"] if not np.isfinite(r["rms_error"])]
    rows = list(s.simplified)
    return {"p": m.p, "n": m.n, "tf": float(generator.load_trajectory(generator.default_trajectory("panda")).tf), "d11": int(counts[m.coefficients.index("d11")]), "zeta": zeta,
            "diverge_from": min(diverged) if diverged and all(np.isinf(r["rms_error"]) for r in res["rows"] if r["zeta"] >= min(diverged)) else None,
            # over the simplified coefficients: their estimates' largest coefficient against the exact model's
            "largest_fit": float(np.abs(s.K[rows]).max()), "largest_exact": float(np.abs(m.K[rows]).max()),
            "exact_ops": res["exact"]["ops"]["total"], "default_ops": next(r["ops"]["total"] for r in res["rows"] if r["zeta"] == zeta)}


def main() -> int:
    from generator.app.pareto import AKB_EXPLICIT, AKB_EXPLICIT_ADD, AKB_EXPLICIT_MUL, AKB_SIMPLIFIED
    from generator.ir import CYCLES

    t_start = time.perf_counter()
    results = {name: sweep_for(name) for name in ROBOTS}
    fig, ax = plt.subplots(figsize=(7, 4))
    for name, res in results.items():
        z = [r["zeta"] for r in res["rows"]]
        ax.plot(z, [r["ops"]["total"] for r in res["rows"]], label=f"{name}, simplified law")
        ax.axhline(res["exact"]["ops"]["total"], linestyle="--", linewidth=0.8, color=ax.lines[-1].get_color(), label=f"{name}, exact law")
    ax.axhline(AKB_EXPLICIT, color="grey", linewidth=0.6, label="Armstrong et al. 1986, explicit PUMA model (dynamics only)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("ζ")
    ax.set_ylabel("operations per control step")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(ROOT / "docs" / "operation-counts.png", dpi=110)
    pf = panda_figures(results["panda"])
    weights = ", ".join(f"{k} {v}" for k, v in CYCLES.items())
    diverge = (f"Along its trajectory the Panda's simplified laws diverge from ζ = {pf['diverge_from']} on (RMS inf)"
               if pf["diverge_from"] is not None else "Along its trajectory some of the Panda's simplified laws diverge (RMS inf)")
    out = ["# Operation counts", "",
           "Generated by `python benchmarks/operation_counts.py` (do not edit by hand).", "",
           f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}. Operations per control "
           "step of the generated C, counted from the IR (an instrumented build checks that the compiled step executes exactly "
           "these): `add` additions and subtractions (and negations), `mul`, `div`, `sqrt`, `sin`, `cos`, `call` other libm "
           "calls, `cmp` comparisons, sign (2 each) and abs. \"est. cycles\" weighs them for a Cortex-M4F (`generator.ir.CYCLES`: "
           f"{weights}) and is what picks between the candidate forms "
           "(direct cos/sin of each joint combination, or angle-sum recurrences on the single joints; above "
           f"{TABLE} nonzero "
           "coefficients, the same recurrences and alpha = K phi as loops over constant tables, `basis-table`: "
           "docs/c-api.md).", "",
           f"Law: Eq. 34 on the simplified model with the Eq. 9 bounds of the trajectory simplification, the paper's gains "
           f"(W = 40I, P_qq = 4I, Ω = I), T_s = {DT * 1e3:g} ms, from 0.2 rad initial error, nominal payload, along the robot's "
           "default trajectory (the UR5 and the Panda, imported from their URDFs: the gains of `docs/examples/ur5_gains.toml` "
           "and `docs/examples/panda_gains.toml`, the paper's scaled by the inertia matrix, and the Delta C_1 form below "
           "Eq. 40, since their light wrists make the paper's gains and k I unstable at any T_s >= 1 ms). The exact law is "
           "the one `zetagen generate --law exact` emits (the cheapest of its candidate forms), and its count and its "
           "closed loop are of that same law. The Panda at a few "
           f"ζ only: its basis has {pf['p']} functions and d11 alone {pf['d11']} terms, so the basis form costs "
           f"{pf['default_ops']} operations at the default ζ = {pf['zeta']}, against {pf['exact_ops']} for the exact law's "
           "recursion (its robust controller at that ζ over the workspace, generated and verified: docs/panda.md). "
           f"{diverge}: fitted on a {pf['tf']:g} s curve through a {pf['n']}-dimensional box, the "
           "estimates combine functions that are nearly dependent along it (at the default ζ, the simplified coefficients' "
           f"estimates have coefficients up to {pf['largest_fit']:.2g} against {pf['largest_exact']:.2g} in the exact "
           "model), exact on the curve and wrong off it, where the loop starts 0.2 rad away; the workspace simplification "
           "does not do this (docs/simplify.md, large bases). "
           "Use `zetagen ops ROBOT --zeta-sweep` for your own arm and trajectory.", "",
           "![operations against ζ](operation-counts.png)", ""]
    regrouped = {}
    for name, res in results.items():
        regrouped[name] = regrouping_gain(generator.exact_model(name))
        out += robot_section(name, res)
    out += [f"For comparison: Armstrong, Khatib and Burdick (1986) count {AKB_EXPLICIT} operations ({AKB_EXPLICIT_MUL} "
            f"multiplications, {AKB_EXPLICIT_ADD} additions) for "
            f"their explicit PUMA 560 model and {AKB_SIMPLIFIED} for its simplified form at a 1 % threshold; those count the "
            "dynamics alone, "
            "ours the whole control law (with friction and rotor inertia). The exact-law candidates are the Lagrange–Euler "
            "expressions, the basis form (direct or by angle-sum recurrences), Newton–Euler recursions with the Christoffel "
            "C(q, qd) v by automatic differentiation, and the one-pass modified recursion of Slotine and Li (whose "
            "factorisation of C is, measured column by column, the Christoffel C: docs/performance.md); the cheapest in "
            "estimated cycles is emitted. "
            "Both recursions run on the regrouped (base) inertial parameters of Khalil and Kleinfinger "
            "(`generator.recursive.base_bodies`): matter on a joint axis moves to the link before it and the first link keeps "
            "only what its torque sees, which leaves the torques unchanged and drops multiplications by constants: "
            + "; ".join(f"{k}'s bare Slotine-Li recursion takes {a} operations on the file's inertias, {b} on the regrouped ones"
                        for k, (a, b) in regrouped.items()) + "."]
    out += [""] + fixed_section() + target_section() + pruning_section()
    (ROOT / "docs" / "operation-counts.md").write_text("\n".join(out) + "\n")
    if MEASURED_ON_TARGET:  # without QEMU the firmware page keeps its figures, and the table says it was not measured
        from benchmarks.docgen import write_blocks

        write_blocks("firmware.md", {"examples": firmware_block()})
    print(f"wrote docs/operation-counts.md, docs/operation-counts.png and docs/pruning-puma560.png in {time.perf_counter() - t_start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
