"""The paper's Section 4 on bartoszewicz3: the runs, Figs. 2-6, and a table of its claims against what we measure.

Set-up as in the paper: W = 40I, P_qq = 4I, Omega = I (P_12 = 0.25I), P_theta = I,
0.2 rad initial error on every joint, RK4 plant, 10 ms control sampling, the
shipped default trajectory (held at its end after t_f), last-link mass 0.8 to
1.2 of nominal for the robust and adaptive runs (the figures show 1.2). Nothing
is tuned: where the 10 ms loop is unstable, the same runs are also shown at the
largest sampling period the sampled-data check predicts stable for all four
laws, labelled as such; and a last set shows what gains it takes to converge
in the paper's 1.5 s.
"""
from __future__ import annotations

import csv
import json
import math
import shutil
import tempfile
from pathlib import Path

import numpy as np

import generator
from generator.control import make_gains
from generator.control.factory import default_zeta, make_law

from . import plots
from .plant import Plant
from .runs import CONVERGED, run
from .sampled import check, stability_limit

ROBOT = "bartoszewicz3"
PAPER_TS = 0.01
FIGURE_LAWS = (("exact", 1.0), ("simplified", 1.0), ("robust", 1.2), ("adaptive", 1.2))
TABLE_EXTRA = (("robust", 0.8), ("adaptive", 0.8))
# boundary-layer widths tried (rad/s, on s = qd_e + P12 q_e): the smallest the sampled-data check accepts is used
LAYERS = (0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0)


def boundary_layer_for(m, gains, traj, name: str, payload: float, zeta: int) -> float | None:
    """The narrowest boundary layer in LAYERS with which the sampled-data check predicts a stable loop."""
    for eps in LAYERS:
        law = make_law(name, m, gains, traj, zeta, boundary_layer=eps)
        if check(Plant(m, payload), law, traj, gains.dt, points=11).stable:
            return eps
    return None


def _ms(ts: float) -> str:
    return f"{ts * 1e3:g} ms"


# the CSV files keep one sample per CSV_STEP s (the figures use every sample)
CSV_STEP = 0.05


def _write_csv(path: Path, cl) -> None:
    n = cl.q.shape[1]
    every = max(1, int(round(CSV_STEP / (cl.t[1] - cl.t[0])))) if len(cl.t) > 1 else 1
    head = ["t"] + [f"{k}{j + 1}" for k in ("q", "qr", "qe", "tau") for j in range(n)]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(head)
        for k in range(0, len(cl.t), every):
            w.writerow([f"{cl.t[k]:.6g}"] + [f"{v:.6g}" for v in np.concatenate([cl.q[k], cl.qr[k], cl.qe[k], cl.tau[k]])])


def decay_rate(cl, start: float = 2.0, floor: float = 1e-4) -> float | None:
    """Slope (1/s) of log max|q_e| after `start` s, while above `floor` rad (None if too few points)."""
    worst = np.abs(cl.qe).max(axis=1)
    keep = (cl.t >= start) & (worst > floor)
    if keep.sum() < 20:
        return None
    return float(np.polyfit(cl.t[keep], np.log(worst[keep]), 1)[0])


def _period(out: Path, tag: str, m, traj, gains_kw: dict, Ts: float, t_final: float, zeta: int, extra: bool = True) -> dict:
    g = make_gains(m.n, dt=Ts, **gains_kw)
    runs, rows = {}, []
    cases = [(name, payload, None) for name, payload in (FIGURE_LAWS + TABLE_EXTRA if extra else FIGURE_LAWS)]
    if extra:
        for name, payload in FIGURE_LAWS[1:]:  # the paper's remedy for chattering: a boundary layer
            eps = boundary_layer_for(m, g, traj, name, payload, zeta)
            if eps is not None:  # else no width in LAYERS keeps the sampled loop stable
                cases.append((name, payload, eps))
    for name, payload, eps in cases:
        law = make_law(name, m, g, traj, zeta, boundary_layer=eps)
        c = check(Plant(m, payload), law, traj, Ts, points=21)
        cl, summ = run(name, m, g, traj, t_final, zeta=zeta, payload=payload, law=law)
        key = f"{name}@{payload:g}" + ("" if eps is None else f"+bl{eps:g}")
        runs[key] = cl
        row = summ.row()
        row.update({"run": key, "boundary_layer": eps, "spectral_radius": c.spectral_radius, "slow": c.slow,
                    "fast": c.fast, "decay_rate": decay_rate(cl)})
        rows.append(row)
        _write_csv(out / f"{tag}_{key.replace('@', '_').replace('+', '_')}.csv", cl)
    label = f"T_s = {_ms(Ts)}" + {"stable": " (largest stable)", "fine": " (fine sampling)"}.get(tag.rstrip("0123456789.ms"), "")
    figs = {}
    ex, si, ro, ad = runs["exact@1"], runs["simplified@1"], runs["robust@1.2"], runs["adaptive@1.2"]
    figs["fig2"] = f"{tag}_fig2.png"
    plots.trajectory(si, out / figs["fig2"], f"Fig. 2: desired (dashed) and actual, simplified model, {label}")
    figs["fig3"] = f"{tag}_fig3.png"
    plots.torques({"exact": ex, "simplified": si}, out / figs["fig3"], f"Fig. 3: joint torques, {label}")
    figs["fig5"] = f"{tag}_fig5.png"
    plots.torques({"robust": ro, "adaptive": ad}, out / figs["fig5"], f"Fig. 5: torques, last-link mass 1.2x, {label}")
    bl = {k.split("@")[0]: r for k, r in runs.items() if "+bl" in k}
    if "robust" in bl and "adaptive" in bl:
        figs["fig5bl"] = f"{tag}_fig5bl.png"
        plots.torques({"robust, boundary layer": bl["robust"], "adaptive, boundary layer": bl["adaptive"]}, out / figs["fig5bl"],
                      f"Fig. 5 with boundary layers, mass 1.2x, {label}")
        figs["fig6bl"] = f"{tag}_fig6bl.png"
        plots.error({"robust, boundary layer": bl["robust"], "adaptive, boundary layer": bl["adaptive"]}, 1, out / figs["fig6bl"],
                    f"Fig. 6b with boundary layers, mass 1.2x, {label}")
    for j, letter in enumerate("abc"[: m.n]):
        figs[f"fig4{letter}"] = f"{tag}_fig4{letter}.png"
        plots.error({"simplified": si, "exact": ex}, j, out / figs[f"fig4{letter}"], f"Fig. 4{letter}: q_e{j + 1}, {label}")
        figs[f"fig6{letter}"] = f"{tag}_fig6{letter}.png"
        plots.error({"robust": ro, "adaptive": ad}, j, out / figs[f"fig6{letter}"], f"Fig. 6{letter}: q_e{j + 1}, mass 1.2x, {label}")
    return {"Ts": Ts, "label": label, "rows": rows, "figures": figs, "gains": gains_kw}


def _claims(periods: list[dict], slow_pred: float) -> list[dict]:
    def by(p, key):
        return next(r for r in p["rows"] if r["run"] == key)

    out = []
    for p in periods:
        ex, si = by(p, "exact@1"), by(p, "simplified@1")
        ro, ad = by(p, "robust@1.2"), by(p, "adaptive@1.2")

        def conv(r):
            return "diverged" if r["diverged"] else ("never" if r["converged_at"] is None else f"{r['converged_at']:.2f} s")

        out += [
            {"claim": "convergence in about 1.5 s (exact, simplified)", "where": p["label"],
             "measured": f"exact {conv(ex)}, simplified {conv(si)}",
             "holds": all(r["converged_at"] is not None and r["converged_at"] <= 2.0 for r in (ex, si))},
            {"claim": "simplified tracks as well as or better than exact", "where": p["label"],
             "measured": f"RMS q_e: simplified {si['rms_error']:.3g} rad, exact {ex['rms_error']:.3g} rad",
             "holds": (not si["diverged"]) and si["rms_error"] <= ex["rms_error"] * 1.0001},
            {"claim": "small chattering with the simplified model", "where": p["label"],
             "measured": f"torque variation: simplified {si['chattering']:.3g} N m/s, exact {ex['chattering']:.3g} N m/s",
             "holds": (not si["diverged"]) and si["chattering"] <= 2.0 * ex["chattering"]},
            {"claim": "robust converges faster than adaptive", "where": p["label"],
             "measured": f"robust {conv(ro)}, adaptive {conv(ad)}; RMS {ro['rms_error']:.3g} vs {ad['rms_error']:.3g} rad",
             "holds": (not ro["diverged"]) and ro["rms_error"] < ad["rms_error"]},
            {"claim": "robust chatters much more than adaptive", "where": p["label"],
             "measured": f"torque variation: robust {ro['chattering']:.3g}, adaptive {ad['chattering']:.3g} N m/s",
             "holds": (not ro["diverged"]) and (not ad["diverged"]) and ro["chattering"] > 1.5 * ad["chattering"]},
        ]
    ex = next(r for r in periods[1]["rows"] if r["run"] == "exact@1") if len(periods) > 1 else None
    if ex is not None and ex["decay_rate"] is not None:
        out.append({"claim": f"slow mode -(P12 - Pqq/K) = {slow_pred:.3f} 1/s (our prediction)", "where": periods[1]["label"],
                    "measured": f"decay of max|q_e| {ex['decay_rate']:.3f} 1/s; linearised slow mode {ex['slow']:.3f} 1/s",
                    "holds": abs(ex["decay_rate"] - slow_pred) <= 0.1 * abs(slow_pred)})
    return out


def reproduce(out: Path, t_final: float = 25.0, zeta: int | None = None) -> dict:
    """Run everything and write the figures (PNG), the runs (CSV) and summary.json into `out` (replaced whole)."""
    out = Path(out)
    m = generator.exact_model(ROBOT)
    traj = generator.load_trajectory(generator.default_trajectory(ROBOT))
    zeta = zeta or default_zeta(m)
    paper_gains = {"W": 40.0, "Pqq": 4.0, "Omega": 1.0, "Ptheta": 1.0}
    fast_gains = {"W": 40.0, "Pqq": 4.0, "Omega": 16.0, "Ptheta": 1.0}  # P_12 = 4I
    tmp = Path(tempfile.mkdtemp(prefix=out.name + ".", dir=out.parent if out.parent.exists() else None))
    try:
        limits = {}
        for gains_name, gkw in (("paper", paper_gains), ("fast", fast_gains)):
            g = make_gains(m.n, dt=PAPER_TS, **gkw)
            limits[gains_name] = {f"{name}@{pl:g}": stability_limit(Plant(m, pl), make_law(name, m, g, traj, zeta), traj, points=11)
                                  for name, pl in FIGURE_LAWS}
        periods = [_period(tmp, "ts10ms", m, traj, paper_gains, PAPER_TS, t_final, zeta)]
        stable = math.floor(min(limits["paper"].values()) * 1e3) / 1e3
        if stable < PAPER_TS and stable > 0:
            periods.append(_period(tmp, f"stable{stable * 1e3:g}ms", m, traj, paper_gains, stable, t_final, zeta))
        periods.append(_period(tmp, "fine1ms", m, traj, paper_gains, 0.001, t_final, zeta, extra=False))
        fast = math.floor(min(limits["fast"].values()) * 1e3) / 1e3
        extra = _period(tmp, f"fast{fast * 1e3:g}ms", m, traj, fast_gains, fast, t_final, zeta) if fast > 0 else None
        K = 40.0 + 4.0 * 4.0 / 1.0
        slow_pred = -(0.25 - 4.0 / K)
        result = {"robot": ROBOT, "trajectory": traj.name, "zeta": zeta, "t_final": t_final, "converged_below": CONVERGED,
                  "paper_gains": paper_gains, "fast_gains": fast_gains, "limits": limits, "periods": periods,
                  "fast": extra, "slow_predicted": slow_pred, "claims": _claims(periods, slow_pred)}
        (tmp / "summary.json").write_text(json.dumps(result, indent=2, default=float) + "\n")
        if out.exists():
            shutil.rmtree(out)
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return result


def _fmt(v, unit: str = "", digits: str = ".3g") -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    return f"{v:{digits}}{unit}"


def markdown(result: dict, prefix: str = "") -> str:
    """docs/paper-reproduction.md from reproduce()'s result; figure links are `prefix` + file name."""
    from generator.report import environment

    periods = []
    for p in result["periods"] + ([result["fast"]] if result["fast"] else []):
        rows = []
        for r in p["rows"]:
            conv = "diverged" if r["diverged"] else _fmt(r["converged_at"], " s", ".2f") if r["converged_at"] is not None else "not within the run"
            rows.append([r["run"], f"{r['spectral_radius']:.4f}", conv, _fmt(r["max_error_after"], " rad"),
                         _fmt(r["max_error_final_second"], " rad"), _fmt(r["rms_error"], " rad"), _fmt(r["chattering"]),
                         _fmt(r["max_torque"]), _fmt(r["decay_rate"], "", ".3f")])
        figs = [(k, prefix + f) for k, f in sorted(p["figures"].items())]
        periods.append({"label": p["label"], "gains": p["gains"], "rows": rows, "figures": figs})
    claims = [[c["claim"], c["where"], c["measured"], "yes" if c["holds"] else "**no**"] for c in result["claims"]]
    limits = [[g, run, f"{v * 1e3:.2f} ms"] for g, d in result["limits"].items() for run, v in d.items()]
    return environment().get_template("paper.md.j2").render(r=result, periods=periods, claims=claims, limits=limits,
                                                            explanations=explanations(result))


def _row(period: dict, key: str) -> dict | None:
    return next((r for r in period["rows"] if r["run"] == key), None)


def explanations(result: dict) -> list[str]:
    """Why the claims that do not reproduce do not, from the measured figures."""
    out = []
    paper = result["periods"][0]
    ex10 = _row(paper, "exact@1")
    lim = result["limits"]["paper"]
    out.append(f"**10 ms sampling is unstable for this arm with the paper's gains.** The linearised sampled loop of the "
               f"exact law has spectral radius {ex10['spectral_radius']:.2f} at 10 ms: the continuous loop's fast mode is "
               f"{ex10['fast']:.0f} 1/s (K = W + Pqq Omega^-1 Pqq = 56 acting on the small inertia of the outer joints), so "
               f"|fast| T_s = {abs(ex10['fast']) * 0.01:.1f}, where the limit below corresponds to "
               f"|fast| T_s = {abs(ex10['fast']) * lim['exact@1']:.2f}. "
               f"The check puts the limit at {lim['exact@1'] * 1e3:.2f} ms for the exact law and "
               f"{min(lim.values()) * 1e3:.2f} ms for the slowest of the four; the 10 ms runs oscillate or diverge.")
    slow = result["slow_predicted"]
    stable = next((p for p in result["periods"] if "largest stable" in p["label"]), None)
    if stable is not None:
        ex = _row(stable, "exact@1")
        out.append(f"**Convergence is slow, not 1.5 s.** On the surface s = 0 the error decays as "
                   f"exp(-P12 t), and the continuous loop's slow mode is -(P12 - Pqq/K) = {slow:.3f} 1/s for the paper's "
                   f"gains whatever the arm: from 0.2 rad to 0.01 rad takes ln(20)/{abs(slow):.3f} = {math.log(20) / abs(slow):.1f} s. "
                   f"Measured ({stable['label']}): decay rate {_fmt(ex['decay_rate'], ' 1/s', '.3f')}, converged at "
                   f"{_fmt(ex['converged_at'], ' s', '.1f')}. The paper's 1.5 s needs a faster surface.")
    fast = result.get("fast")
    if fast:
        fe = _row(fast, "exact@1")
        out.append(f"**With P12 = 4I (Omega = 16I) the exact law converges in {_fmt(fe['converged_at'], ' s', '.2f')}** "
                   f"({fast['label']}): convergence in about 1.5 s takes a surface that fast; the printed gains cannot give it.")
    fine = next((p for p in result["periods"] if "fine" in p["label"]), None)
    if fine is not None and stable is not None:
        rf, rs = _row(fine, "robust@1.2"), _row(stable, "robust@1.2")
        coarse = "converges at %.1f s" % rs["converged_at"] if rs["converged_at"] is not None else "does not converge"
        out.append(f"**The sign term of Eq. 35 needs fine sampling.** It switches at most once per sample, so at a coarse "
                   f"T_s its whole amplitude acts for a whole period. At {stable['label']} the robust law {coarse} "
                   f"(RMS {rs['rms_error']:.3f} rad, chattering {rs['chattering']:.3g} N m/s); at 1 ms it converges at "
                   f"{_fmt(rf['converged_at'], ' s', '.1f')} (RMS {rf['rms_error']:.3f} rad). A boundary layer narrow enough to "
                   f"keep the error small is too stiff for the sampled loop (the check rejects every width below the one "
                   f"listed), and a wide one leaves an error of about eps/P12.")
        af = _row(fine, "adaptive@1.2")
        out.append(f"**Adaptive control chatters less and converges more slowly, as the paper says** (1 ms: chattering "
                   f"{af['chattering']:.3g} vs {rf['chattering']:.3g} N m/s for robust; RMS error {af['rms_error']:.3f} vs "
                   f"{rf['rms_error']:.3f} rad). With P_theta = I the simplified model's parameters adapt slowly: its "
                   f"regressor columns are basis functions of size 1 times velocities and accelerations, so the 20% "
                   f"payload error is still being learned at the end of the run.")
    return out
