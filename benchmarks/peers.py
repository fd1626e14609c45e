"""zetagen against its peers, measured in one run: writes docs/performance.md and docs/performance.png.

    python benchmarks/peers.py          # needs gcc and valgrind (apt install gcc valgrind), and pin for Pinocchio

For bartoszewicz3, puma560_3 and puma560, the exact law (Eq. 16) with the paper's
gains at T_s = 2 ms is generated four ways: CasADi's `Function.generate` of the
law written directly from the CasADi model (the Lagrange-Euler D, the Christoffel
C, G), with and without `casadi.cse`, and zetagen's generated controller (the
form it emits, and its cheapest form with the same Christoffel C). Each is
compiled with `gcc -O2` and measured by
- static operations per step (CasADi's algorithm counted like zetagen's IR),
- x86-64 instructions per step: `valgrind --tool=callgrind --toggle-collect` on
  the step function alone (repeatable, unlike seconds),
- nanoseconds per step from a C timing loop (the fastest of 7 runs),
each as a ratio to the CasADi-generated controller of the same run. The
simplified law (Eq. 34) is measured the same way against zeta, Pinocchio
(CRBA for D, its Coriolis matrix, RNEA for G) gives the same law's torque as a
numerical cross-check and a per-call time from Python, and the published PUMA
560 figures are reference rows.
"""
from __future__ import annotations

import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import casadi as ca  # noqa: E402
import numpy as np  # noqa: E402

import generator  # noqa: E402
from generator import ir  # noqa: E402
from generator.control import ExactLaw, make_gains  # noqa: E402
from generator.control.exact import model_terms  # noqa: E402
from generator.control.factory import default_zeta, make_law  # noqa: E402
from generator.lowering import build, cheapest_exact  # noqa: E402
from generator.emit import render, write  # noqa: E402
from generator.app.pareto import AKB_EXPLICIT, AKB_RECURSIVE, AKB_SIMPLIFIED  # noqa: E402

ROBOTS = ("bartoszewicz3", "puma560_3", "puma560")
PIN_STATES, CORIOLIS_STATES, LOOP_STEPS = 1000, 100, 997  # random states of the Pinocchio checks, steps of the C loops
DT = 0.002
# Armstrong, Khatib and Burdick (1986), the PUMA 560: operations of the dynamics alone
PUBLISHED = (("recursive Newton-Euler", AKB_RECURSIVE), ("explicit model", AKB_EXPLICIT), ("1 %-significance simplified model", AKB_SIMPLIFIED))
CFLAGS = ["-O2", "-std=c99"]

_LOOP = """
#define _POSIX_C_SOURCE 199309L /* clock_gettime under -std=c99 */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
{include}
int main(int argc, char **argv) {{
    long count = strtol(argv[1], 0, 10), k;
    int i;
    double q[{n}], qd[{n}], qr[{n}], qdr[{n}], qddr[{n}], tau[{n}], acc = 0.0;
    struct timespec t0, t1;
    {setup}
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (k = 0; k < count; ++k) {{
        for (i = 0; i < {n}; ++i) {{  /* a new state every step, inside the joint limits */
            double x = 1e-3 * (double)(k % 1000) + 0.1 * i;
            q[i] = x; qd[i] = 0.5 - x; qr[i] = x + 0.01; qdr[i] = 0.4; qddr[i] = x - 0.2;
        }}
        {call}
        for (i = 0; i < {n}; ++i) acc += tau[i];
    }}
    clock_gettime(CLOCK_MONOTONIC, &t1);
    printf("%.17g %.6g\\n", acc, ((t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec)) / (double)(count ? count : 1));
    return 0;
}}
"""


def casadi_law(m, gains, cse: bool) -> ca.Function:
    """law(q, qd, qr, qdr, qddr) -> tau: Eq. 16 from the CasADi model, Lagrange-Euler with the Christoffel C."""
    n = m.n
    q, qd, qr, qdr, qddr = (ca.SX.sym(k, n) for k in ("q", "qd", "qr", "qdr", "qddr"))
    expr, sq, sqd, sa, sv, _ = model_terms(m, m.theta)
    P12 = ca.DM(gains.P12)
    qe, qde = q - qr, qd - qdr
    s, a, v = qde + P12 @ qe, qddr - P12 @ qde, qdr - P12 @ qe
    tau = ca.substitute([expr], [sq, sqd, sa, sv], [q, qd, a, v])[0] - ca.DM(gains.feedback) @ s + ca.DM(gains.Pqq) @ qe
    return ca.Function("law_cse" if cse else "law", [q, qd, qr, qdr, qddr], [ca.cse(tau) if cse else tau])


def casadi_ops(f: ca.Function) -> dict:
    """Operations by kind (ir.KINDS) of a CasADi SX Function's algorithm, counted as zetagen counts its IR."""
    out = dict.fromkeys(ir.KINDS, 0)
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        if op in ir._OPS:
            name, kind = ir._OPS[op]
            out[kind] += ir._COUNT.get(name, 1)
    out["total"] = sum(out[k] for k in ir.KINDS)
    return out


def _compile(d: Path, sources: list[str], exe: str) -> Path:
    cmd = ["gcc", *CFLAGS, *sources, "-o", exe, "-lm"]
    r = subprocess.run(cmd, cwd=d, capture_output=True, text=True)
    if r.returncode:
        raise RuntimeError(f"gcc failed in {d}: {r.stderr[:500]}")
    return d / exe


def bench_casadi(f: ca.Function, n: int, d: Path) -> tuple[Path, str]:
    """The CasADi-generated law in the timing loop: (executable, step function name)."""
    d.mkdir(parents=True, exist_ok=True)
    name = f.name()
    f.generate(f"{name}.c", {"with_header": True})
    shutil.move(f"{name}.c", d / f"{name}.c")
    shutil.move(f"{name}.h", d / f"{name}.h")
    setup = (f"static const casadi_real *arg[{max(f.sz_arg(), 5)}]; static casadi_real *res[{max(f.sz_res(), 1)}]; "
             f"static casadi_int iw[{max(f.sz_iw(), 1)}]; static casadi_real w[{max(f.sz_w(), 1)}]; "
             "arg[0] = q; arg[1] = qd; arg[2] = qr; arg[3] = qdr; arg[4] = qddr; res[0] = tau;")
    src = _LOOP.format(include=f'#include "{name}.h"', n=n, setup=setup, call=f"{name}(arg, res, iw, w, 0);")
    (d / "main.c").write_text(src)
    return _compile(d, ["main.c", f"{name}.c"], "bench"), name


def bench_zetagen(law, law_name: str, n: int, d: Path, built=None, exact_ops=None) -> tuple[Path, str]:
    """zetagen's generated controller (double) in the timing loop."""
    prefix = "zg"
    gen = render(law, law_name, "double", prefix, None, exact_ops, built=built)
    write(gen, d)
    setup = "zg_state s; zg_init(&s);"
    src = _LOOP.format(include='#include "zg.h"', n=n, setup=setup, call="zg_step(&s, q, qd, qr, qdr, qddr, tau);")
    (d / "main.c").write_text(src)
    return _compile(d, ["main.c", "zg.c"], "bench"), "zg_step"


def instructions(exe: Path, fn: str, steps: int = 200) -> float:
    """x86-64 instructions per call of `fn` (its callees included), by callgrind."""
    out = exe.parent / "callgrind.out"
    r = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", f"--toggle-collect={fn}",
                        str(exe), str(steps)], capture_output=True, text=True)
    if r.returncode:
        raise RuntimeError(f"valgrind failed: {r.stderr[-500:]}")
    m = re.search(r"^(?:summary|totals):\s+(\d+)", out.read_text(), re.M)
    return int(m.group(1)) / steps


def nanoseconds(exe: Path, budget: float = 0.2, repeats: int = 7) -> float:
    """ns per step of the timing loop, the fastest of `repeats` runs of about `budget` s each (on a shared
    machine the others measure the neighbours too)."""
    per = float(subprocess.run([str(exe), "1000"], capture_output=True, text=True, check=True).stdout.split()[1])
    steps = max(1000, int(budget / max(per * 1e-9, 1e-12)))
    runs = [float(subprocess.run([str(exe), str(steps)], capture_output=True, text=True, check=True).stdout.split()[1])
            for _ in range(repeats)]
    return float(np.min(runs))


def run_outputs(exe: Path, steps: int) -> float:
    """The loop's checksum (the sum of every torque) for `steps` steps."""
    return float(subprocess.run([str(exe), str(steps)], capture_output=True, text=True, check=True).stdout.split()[0])


def pinocchio_check(m, gains, states: int = 1000) -> tuple[float, float]:
    """(max |tau_pin - tau_zetagen| / max |tau|, microseconds per Pinocchio evaluation from Python) for Eq. 16."""
    sys.path.insert(0, str(ROOT / "tests"))
    import pinocchio as pin
    from pinocchio_ref import pinocchio_model

    pm = pinocchio_model(m.robot)
    data = pm.createData()
    law = ExactLaw(m, gains, "christoffel")
    rng = np.random.default_rng(1)
    lim = m.robot.position_limits
    worst, scale, spent = 0.0, 0.0, 0.0
    g = gains
    zero = np.zeros(m.n)
    for _ in range(states):
        q = rng.uniform(lim[:, 0], lim[:, 1])
        qd, qr = rng.uniform(-1, 1, m.n) * m.robot.velocity_limits, q + rng.uniform(-0.1, 0.1, m.n)
        qdr, qddr = rng.uniform(-1, 1, m.n) * m.robot.velocity_limits, rng.uniform(-1, 1, m.n) * m.robot.acceleration_limits
        qe, qde = q - qr, qd - qdr
        s, a, v = qde + g.P12 @ qe, qddr - g.P12 @ qde, qdr - g.P12 @ qe
        t0 = time.perf_counter()
        D = pin.crba(pm, data, q)
        D = np.triu(D) + np.triu(D, 1).T
        C = pin.computeCoriolisMatrix(pm, data, q, qd)
        G = pin.rnea(pm, data, q, zero, zero)
        tau_pin = D @ a + C @ v + G + m.robot.viscous_friction @ qd - g.feedback @ s + g.Pqq @ qe
        spent += time.perf_counter() - t0
        tau = law.step(None, q, qd, qr, qdr, qddr)
        worst = max(worst, float(np.abs(tau_pin - tau).max()))
        scale = max(scale, float(np.abs(tau).max()))
    return worst / scale, 1e6 * spent / states


def slotine_li_coriolis(m, states: int = 100) -> float:
    """max |C~ - C_pin| / max |C_pin|: the Slotine-Li recursion's C~ (q, qd), column by column, against Pinocchio's Coriolis matrix.

    Column j is the recursion's response to v = e_j minus its value at v = 0 (with a = 0: the model is
    affine in v), so the comparison needs nothing of zetagen's own Christoffel C."""
    sys.path.insert(0, str(ROOT / "tests"))
    import pinocchio as pin
    from pinocchio_ref import pinocchio_model

    from generator.recursive import slotine_li_terms

    q, qd, a, v = (ca.SX.sym(k, m.n) for k in ("q", "qd", "a", "v"))
    f = ca.Function("sl", [q, qd, a, v], [slotine_li_terms(m.robot, m.B, q, qd, a, v)])
    pm = pinocchio_model(m.robot)
    data = pm.createData()
    rng = np.random.default_rng(2)
    lim, zero, worst = m.robot.position_limits, np.zeros(m.n), 0.0
    for _ in range(states):
        x, xd = rng.uniform(lim[:, 0], lim[:, 1]), rng.uniform(-1, 1, m.n) * m.robot.velocity_limits
        base = np.asarray(f(x, xd, zero, zero)).ravel()
        Ct = np.column_stack([np.asarray(f(x, xd, zero, e)).ravel() - base for e in np.eye(m.n)])
        Cp = pin.computeCoriolisMatrix(pm, data, x, xd)
        worst = max(worst, float(np.abs(Ct - Cp).max() / np.abs(Cp).max()))
    return worst


def zeta_points(m) -> list[int]:
    top = int(np.count_nonzero(m.K, axis=1).max())
    return sorted({z for z in (1, 2, 3, 4, 6, 8, 11, 16, 22, 32) if z < top} | {default_zeta(m), top})


def measure(name: str, work: Path, say=print) -> dict:
    m = generator.exact_model(name)
    traj = generator.load_trajectory(generator.default_trajectory(name))
    g = make_gains(m.n, dt=DT)
    n = m.n
    rows = []

    def add(label, exe, fn, ops, kind):
        rows.append({"label": label, "kind": kind, "ops": ops["total"], "instructions": instructions(exe, fn),
                     "ns": nanoseconds(exe), "checksum": run_outputs(exe, LOOP_STEPS)})
        say(f"{name}: {label}: {ops['total']} operations, {rows[-1]['instructions']:.0f} instructions, {rows[-1]['ns']:.0f} ns")

    for cse in (False, True):
        f = casadi_law(m, g, cse)
        exe, fn = bench_casadi(f, n, work / name / f.name())
        add(f"CasADi Function.generate{' with cse' if cse else ''} (Lagrange-Euler, Christoffel C)", exe, fn, casadi_ops(f), "casadi")
    law, built = cheapest_exact(m, g)
    exe, fn = bench_zetagen(law, "exact", n, work / name / "exact", built)
    add(f"zetagen exact law, emitted form ({built.form})", exe, fn, built.program.ops(), "zetagen")
    chris = ExactLaw(m, g, "christoffel")
    cb = build(chris, "zg_step")
    if cb.form != built.form:
        exe, fn = bench_zetagen(chris, "exact", n, work / name / "exact-christoffel", cb)
        add(f"zetagen exact law, Christoffel C ({cb.form})", exe, fn, cb.program.ops(), "zetagen-christoffel")
    sweep = []
    for z in zeta_points(m):
        lw = make_law("simplified", m, g, traj, z)
        b = build(lw, "zg_step")
        exe, fn = bench_zetagen(lw, "simplified", n, work / name / f"zeta{z}", b, b.program.ops())
        sweep.append({"zeta": z, "ops": b.program.ops()["total"], "instructions": instructions(exe, fn), "ns": nanoseconds(exe)})
        say(f"{name}: simplified zeta {z}: {sweep[-1]['ops']} operations, {sweep[-1]['instructions']:.0f} instructions")
    z0 = default_zeta(m)
    demo = next(r for r in sweep if r["zeta"] == z0)
    rows.append(dict(demo, label=f"zetagen simplified law (Eq. 34) at zeta = {z0} (demo's rule)", kind="simplified"))
    if name.startswith("puma560"):
        lw = make_law("robust", m, g, traj, threshold=0.01, rho="constant")
        b = build(lw, "zg_step")
        exe, fn = bench_zetagen(lw, "robust", n, work / name / "pruned", b, b.program.ops())
        add("zetagen robust law, pruned at 1 % of peak torque (constant rho)", exe, fn, b.program.ops(), "pruned")
    # the same law three ways must sum to the same torques over the loop's states (the emitted form too:
    # the Slotine-Li C~ is the Christoffel C, measured below)
    same = [x for x in rows if x["kind"] in ("casadi", "zetagen-christoffel", "zetagen")]
    spread = max(abs(x["checksum"] - same[0]["checksum"]) for x in same) / max(abs(same[0]["checksum"]), 1e-300)
    if spread > 1e-9:
        raise RuntimeError(f"{name}: the C controllers of the same law disagree ({spread:.2e} relative)")
    rel, us = pinocchio_check(m, g, PIN_STATES)
    say(f"{name}: Pinocchio agrees to {rel:.2e} of the largest torque; {us:.1f} us per call from Python")
    ctilde = slotine_li_coriolis(m, CORIOLIS_STATES)
    say(f"{name}: the Slotine-Li C~ is Pinocchio's C to {ctilde:.1e} of its largest entry")
    return {"robot": name, "n": n, "p": m.p, "rows": rows, "sweep": sweep, "pinocchio": {"relative": rel, "us": us},
            "demo_zeta": z0, "agreement": spread, "slotine_li_vs_pinocchio_C": ctilde, "emitted": built.form}


def markdown(results: list[dict], took: float) -> str:
    import pinocchio

    pin_version = pinocchio.__version__
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    gcc = subprocess.run(["gcc", "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    vg = subprocess.run(["valgrind", "--version"], capture_output=True, text=True).stdout.strip()
    out = ["# Performance against the peers", "",
           "Generated by `python benchmarks/peers.py` (do not edit by hand); one run, "
           f"{took:.0f} s.", "",
           f"Machine: {cpu}, {os.cpu_count()} cores, {platform.system()} {platform.machine()}; {gcc}, flags "
           f"`{' '.join(CFLAGS)}`; {vg}; CasADi {ca.__version__}; Python {platform.python_version()}.", "",
           "The law is Eq. 16 (exact model) with the paper's gains at T_s = 2 ms, double precision. The CasADi rows are "
           "`Function.generate` of that law written directly from the CasADi model (Lagrange–Euler D, Christoffel C, G), "
           "the same expressions zetagen starts from. Instructions are x86-64 instructions per step inside the step "
           "function (callgrind, `--toggle-collect`, sin/cos included); ns per step from a C timing loop (the fastest of 7 "
           "runs of 0.2 s, including a new state each step). Ratios are to the CasADi controller without `cse` of the same run. "
           "zetagen's emitted exact controller may use the one-pass recursion of Slotine and Li instead of the Christoffel "
           "C by automatic differentiation; its C~(q, qd), measured column by column against Pinocchio's "
           f"`computeCoriolisMatrix` at {CORIOLIS_STATES} random states, is the Christoffel C to rounding (per robot below), "
           "so every zetagen and CasADi row is the same law, factored differently.", ""]
    for r in results:
        base = r["rows"][0]
        out += [f"## {r['robot']} (n = {r['n']}, p = {r['p']})", "",
                "| controller | operations | instructions | ns per step | instructions / CasADi's | ns / CasADi's |",
                "|---|---|---|---|---|---|"]
        for row in r["rows"]:
            out.append(f"| {row['label']} | {row['ops']} | {row['instructions']:.0f} | {row['ns']:.0f} | "
                       f"{row['instructions'] / base['instructions']:.3g} | {row['ns'] / base['ns']:.3g} |")
        pin_ = r["pinocchio"]
        out.append(f"| Pinocchio {pin_version} from Python: CRBA, Coriolis matrix, RNEA for G (includes the Python calls) | – | – | "
                   f"{1e3 * pin_['us']:.0f} | – | {1e3 * pin_['us'] / base['ns']:.3g} |")
        if r["robot"] == "puma560":
            for label, ops in PUBLISHED:
                out.append(f"| Armstrong, Khatib and Burdick 1986, {label} (dynamics only) | {ops} | – | – | – | – |")
        out += ["", f"Pinocchio's torque of the same law equals zetagen's reference law to {pin_['relative']:.1e} of the "
                f"largest torque over {PIN_STATES} random states; the Slotine–Li C~ equals Pinocchio's C to "
                f"{r['slotine_li_vs_pinocchio_C']:.1e} of its largest entry; the compiled CasADi and zetagen controllers "
                f"sum to the same torques over {LOOP_STEPS} loop steps to {r['agreement']:.1e}.", "",
                "Simplified law (Eq. 34, Eq. 10 bounds) against ζ:", "",
                "| ζ | operations | instructions | ns per step | instructions / CasADi's |", "|---|---|---|---|---|"]
        for s in r["sweep"]:
            out.append(f"| {s['zeta']} | {s['ops']} | {s['instructions']:.0f} | {s['ns']:.0f} | {s['instructions'] / base['instructions']:.3g} |")
        out.append("")
    out += published_section(next(x for x in results if x["robot"] == "puma560"))
    out += ["## Targets (puma560)", ""]
    r = next(x for x in results if x["robot"] == "puma560")
    base = r["rows"][0]["instructions"]
    ex = next(x for x in r["rows"] if x["kind"] == "zetagen")
    sim = next(x for x in r["rows"] if x["kind"] == "simplified")
    for label, row, target in (("exact controller", ex, 1 / 5), (f"simplified controller at ζ = {r['demo_zeta']}", sim, 1 / 20)):
        ratio = row["instructions"] / base
        verdict = "met" if ratio <= target else f"missed by a factor {ratio / target:.2f}"
        out.append(f"- {label}: {ratio:.3g} of CasADi's instructions (target ≤ {target:g}): **{verdict}**.")
    pr = next((x for x in r["rows"] if x["kind"] == "pruned"), None)
    if sim["instructions"] / base > 1 / 20:
        full = r["sweep"][-1]
        met = [x["zeta"] for x in r["sweep"] if x["instructions"] / base <= 1 / 20]
        out.append(f"  Why: the demo's rule (half the largest term count) keeps up to ζ terms in each of the "
                   f"{len(generator.exact_model('puma560').coefficients)} coefficients, and the basis form of the model costs "
                   f"more than the recursion the exact controller uses: at ζ = {full['zeta']} (nothing simplified) it takes "
                   f"{full['ops']} operations against the exact law's {ex['ops']}. The plain selection reaches 1/20 only at "
                   + (f"ζ ≤ {max(met)}" if met else "no ζ") + " (see [operation-counts.md](operation-counts.md) for the bounds "
                   "there); the cost-aware pruning of the same law (issue 6) reaches "
                   + (f"{pr['instructions'] / base:.3g} of CasADi's instructions at 1 % significance." if pr else "far fewer."))
    out += ["", "![operations and instructions against ζ](performance.png)", ""]
    return "\n".join(out) + "\n"


def plot(results: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for r in results:
        z = [s["zeta"] for s in r["sweep"]]
        for ax, key in zip(axes, ("ops", "instructions")):
            line, = ax.plot(z, [s[key] for s in r["sweep"]], marker="o", markersize=3, label=f"{r['robot']}, simplified")
            ax.axhline(r["rows"][0][key], color=line.get_color(), linestyle=":", linewidth=0.8, label=f"{r['robot']}, CasADi")
            ex = next(x for x in r["rows"] if x["kind"] == "zetagen")
            ax.axhline(ex[key], color=line.get_color(), linestyle="--", linewidth=0.8, label=f"{r['robot']}, zetagen exact")
    for ax, label in zip(axes, ("operations per step", "x86-64 instructions per step")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("ζ")
        ax.set_ylabel(label)
    axes[1].legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def inverse_dynamics_ops(name: str) -> int:
    """Operations of zetagen's recursion as inverse dynamics alone: D(q) qdd + C(q, qd) qd + G(q) + B qd on the
    regrouped parameters (`slotine_li_terms` with v = qd, a = qdd), no control law, lowered by the code generator's
    counter: what the published counts of the dynamics alone count."""
    from generator.ir import lower
    from generator.recursive import slotine_li_terms

    m = generator.exact_model(name)
    q, qd, qdd = (ca.SX.sym(k, m.n) for k in ("q", "qd", "qdd"))
    tau = slotine_li_terms(m.robot, m.B, q, qd, qdd, qd)
    return lower("f", [("q", q), ("qd", qd), ("qdd", qdd)], [("tau", tau)]).ops()["total"]


def published_section(r: dict) -> list[str]:
    """The PUMA 560's exact-law counts beside the published ones, each with what it counts."""
    ex = next(x for x in r["rows"] if x["kind"] == "zetagen")
    rows = [(f"zetagen exact law as emitted ({ex['label'].split('(')[-1].rstrip(')')})", ex["ops"],
             "the whole law: D(q) a + C(q, qd) v + G(q) + B qd with the rotor inertias, a, v and the feedback of Eq. 16"),
            ("zetagen's recursion as inverse dynamics", inverse_dynamics_ops("puma560"),
             "the dynamics alone: D(q) qdd + C(q, qd) qd + G(q) + B qd with the rotor inertias, regrouped parameters")]
    rows += [(f"Armstrong, Khatib and Burdick 1986, {label}", ops, "the dynamics alone") for label, ops in PUBLISHED]
    return ["## The exact law beside the published counts (puma560)", "",
            "Operations per evaluation, additions and multiplications with the code generator's counter for zetagen's "
            "rows (sin and cos included). The customized Newton–Euler counts of Khalil and Kleinfinger and of Khalil and "
            "Dombre are not among the sources this project holds, so no figure of theirs is quoted here.", "",
            "| model | operations | what it counts |", "|---|---|---|"] + [f"| {a} | {b} | {c} |" for a, b, c in rows] + [""]


def main() -> int:
    for tool in ("gcc", "valgrind"):
        if shutil.which(tool) is None:
            print(f"peers: {tool} is not installed (apt install {tool})", file=sys.stderr)
            return 2
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="zetagen-peers-") as tmp:
        cwd = os.getcwd()
        os.chdir(tmp)  # Function.generate writes into the working directory
        try:
            results = [measure(name, Path(tmp)) for name in ROBOTS]
        finally:
            os.chdir(cwd)
    took = time.perf_counter() - t0
    (ROOT / "docs" / "performance.md").write_text(markdown(results, took))
    (ROOT / "docs" / "performance.json").write_text(json.dumps(results, indent=1, default=lambda o: o.item()) + "\n")
    plot(results, ROOT / "docs" / "performance.png")
    print("wrote docs/performance.md and docs/performance.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
