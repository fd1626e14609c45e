"""The paper's Section 4 on bartoszewicz3: the runs, Figs. 2-6, and a table of its claims against what we measure.

Set-up as in the paper: W = 40I, P_qq = 4I, Omega = I (P_12 = 0.25I), P_theta = I,
0.2 rad initial error on every joint, RK4 plant, 10 ms control sampling, the
shipped default trajectory (held at its end after t_f), last-link mass 0.8 to
1.2 of nominal for the robust and adaptive runs (the figures show 1.2). Nothing
is tuned: where the 10 ms loop is unstable, the same runs are also shown at the
largest sampling period the sampled-data check predicts stable for all four
laws and payloads, labelled as such; and a last set (P_12 = 4I) shows what gains it
takes to converge in the paper's 1.5 s. Each claim is judged at every period and
gain set, with the choices it rests on stated beside it (`choices`).
"""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

import generator
from generator.control import make_gains
from generator.control.factory import INITIAL_ERROR, default_zeta
from generator.progress import task

from firmware_sim import plots
from firmware_sim.plant import PLANT_STEP, Plant
from firmware_sim.runs import CONVERGED, run
from firmware_sim.sampled import check, stability_limit

from . import pipeline
from .spec import ControllerSpec

ROBOT = "bartoszewicz3"
PAPER_TS = 0.01
FIGURE_LAWS = (("exact", 1.0), ("simplified", 1.0), ("robust", 1.2), ("adaptive", 1.2))
TABLE_EXTRA = (("robust", 0.8), ("adaptive", 0.8))
# boundary-layer widths tried (rad/s, on s = qd_e + P12 q_e): the smallest the sampled-data check accepts is used
LAYERS = (0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0)


def _law(name: str, m, gains, traj, zeta: int, eps: float | None = None):
    """The law `name` as the pipeline builds it (the exact law with the Christoffel C of Eq. 1, as the paper writes it)."""
    spec = ControllerSpec.create(m.robot, name, gains, traj, zeta=zeta, boundary_layer=eps,
                                 coriolis="christoffel" if name == "exact" else None)
    return pipeline.stages(spec).law


def boundary_layer_for(m, gains, traj, name: str, payload: float, zeta: int) -> float | None:
    """The narrowest boundary layer in LAYERS with which the sampled-data check predicts a stable loop."""
    for eps in LAYERS:
        law = _law(name, m, gains, traj, zeta, eps)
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


def estimate_error_left(law, cl, payload: float) -> float | None:
    """|theta_hat(end) - theta| / |theta_hat(0) - theta| of an adaptive run, theta the plant's true parameters
    (`true_parameters` at its payload); None for a law without estimates or a run without steps."""
    if not hasattr(law, "true_parameters") or not cl.states or cl.states[-1] is None:
        return None
    true = law.true_parameters(payload)
    start = float(np.linalg.norm(law.initial_state() - true))
    return float(np.linalg.norm(cl.states[-1] - true)) / start if start > 0 else None


def _period(out: Path, tag: str, m, traj, gains_kw: dict, Ts: float, t_final: float, zeta: int, extra: bool = True) -> dict:
    g = make_gains(m.n, dt=Ts, **gains_kw)
    runs, rows = {}, []
    cases = [(name, payload, None) for name, payload in (FIGURE_LAWS + TABLE_EXTRA if extra else FIGURE_LAWS)]
    if extra:
        for name, payload in FIGURE_LAWS[1:]:  # the paper's remedy for chattering: a boundary layer
            eps = boundary_layer_for(m, g, traj, name, payload, zeta)
            if eps is not None:  # else no width in LAYERS keeps the sampled loop stable
                cases.append((name, payload, eps))
    with task(f"paper: the runs at T_s = {_ms(Ts)} ({tag})", total=len(cases)) as t:
        for name, payload, eps in cases:
            law = _law(name, m, g, traj, zeta, eps)
            c = check(Plant(m, payload), law, traj, Ts, points=21)
            cl, summ = run(name, m, g, traj, t_final, zeta=zeta, payload=payload, qe0=INITIAL_ERROR, h=PLANT_STEP, law=law)
            key = f"{name}@{payload:g}" + ("" if eps is None else f"+bl{eps:g}")
            runs[key] = cl
            row = summ.row()
            row.update({"run": key, "boundary_layer": eps, "spectral_radius": c.spectral_radius, "slow": c.slow,
                        "fast": c.fast, "decay_rate": decay_rate(cl), "estimate_error_left": estimate_error_left(law, cl, payload)})
            rows.append(row)
            _write_csv(out / f"{tag}_{key.replace('@', '_').replace('+', '_')}.csv", cl)
            t.advance()
    label = f"T_s = {_ms(Ts)}" + {"stable": " (largest stable)", "fine": " (fine sampling)", "fast": ", P_12 = 4I"}.get(tag.rstrip("0123456789.ms"), "")
    figs = {}
    ex, si, ro, ad = runs["exact@1"], runs["simplified@1"], runs["robust@1.2"], runs["adaptive@1.2"]
    figs["fig2"] = f"{tag}_fig2.png"
    plots.trajectory(si, out / figs["fig2"], f"Fig. 2: desired (dashed) and actual, simplified model, {label}")
    figs["fig3"] = f"{tag}_fig3.png"
    plots.torques({"exact": ex, "simplified": si}, out / figs["fig3"], f"Fig. 3: joint torques, {label}", None)
    figs["fig5"] = f"{tag}_fig5.png"
    plots.torques({"robust": ro, "adaptive": ad}, out / figs["fig5"], f"Fig. 5: torques, last-link mass 1.2x, {label}")
    bl = {k.split("@")[0]: r for k, r in runs.items() if "+bl" in k}
    if "robust" in bl and "adaptive" in bl:
        figs["fig5bl"] = f"{tag}_fig5bl.png"
        plots.torques({"robust, boundary layer": bl["robust"], "adaptive, boundary layer": bl["adaptive"]}, out / figs["fig5bl"],
                      f"Fig. 5 with boundary layers, mass 1.2x, {label}", "a wider boundary layer smooths it further")
        figs["fig6bl"] = f"{tag}_fig6bl.png"
        plots.error({"robust, boundary layer": bl["robust"], "adaptive, boundary layer": bl["adaptive"]}, 1, out / figs["fig6bl"],
                    f"Fig. 6b with boundary layers, mass 1.2x, {label}")
    for j, letter in enumerate("abc"[: m.n]):
        figs[f"fig4{letter}"] = f"{tag}_fig4{letter}.png"
        plots.error({"simplified": si, "exact": ex}, j, out / figs[f"fig4{letter}"], f"Fig. 4{letter}: q_e{j + 1}, {label}")
        figs[f"fig6{letter}"] = f"{tag}_fig6{letter}.png"
        plots.error({"robust": ro, "adaptive": ad}, j, out / figs[f"fig6{letter}"], f"Fig. 6{letter}: q_e{j + 1}, mass 1.2x, {label}")
    return {"Ts": Ts, "label": label, "rows": rows, "figures": figs, "gains": gains_kw}


# Verdicts on a claim. "neither converged" is its own: two loops that never settle say nothing about which
# converges faster or tracks better (their RMS errors measure the failure). A diverged run's torque
# variation measures the divergence, so a chattering claim on it is not assessed.
YES, NO, NEITHER, DIVERGED = "yes", "no", "neither converged", "not assessed (a run diverged)"
# "about 1.5 s" read as: every |q_e| within CONVERGED by this time and from then on
ABOUT_1_5_S = 2.0


def converged(r: dict) -> bool:
    """The run entered |q_e| < CONVERGED on every joint and stayed there to its end (runs.summarize)."""
    return (not r["diverged"]) and r["converged_at"] is not None


def converges_within(runs: list[dict], limit: float) -> str:
    """Verdict on "each of these runs converges within `limit` s"."""
    if not any(converged(r) for r in runs):
        return NEITHER if len(runs) > 1 else NO
    return YES if all(converged(r) and r["converged_at"] <= limit for r in runs) else NO


def _compare(a: dict, b: dict, better: bool) -> str:
    """Verdict on "a beats b": neither converged, a loop that converges beats one that does not, else `better`."""
    if not converged(a) and not converged(b):
        return NEITHER
    if not converged(b):
        return YES
    if not converged(a):
        return NO
    return YES if better else NO


def converges_faster(a: dict, b: dict) -> str:
    """Verdict on "a converges faster than b", judged on the time to enter and stay within CONVERGED."""
    return _compare(a, b, converged(a) and converged(b) and a["converged_at"] < b["converged_at"])


def tracks_as_well(a: dict, b: dict, rel: float = 1e-4) -> str:
    """Verdict on "a tracks as well as or better than b": both converged, a's RMS error at most b's
    (rel: relative slack for two loops that differ in rounding only); a loop that converges beats one that does not."""
    return _compare(a, b, converged(a) and converged(b) and a["rms_error"] <= b["rms_error"] * (1.0 + rel))


def _bounded(a: dict, b: dict) -> str | None:
    """The verdict when the torque variation of a or b says nothing about chattering: a run diverged."""
    return DIVERGED if a["diverged"] or b["diverged"] else None


def chatters_more(a: dict, b: dict, factor: float) -> str:
    """Verdict on "a's torques vary more than `factor` times b's" (total variation per second) for two
    bounded runs, converged or not (a sign term that keeps a loop from settling is chattering too)."""
    return _bounded(a, b) or (YES if a["chattering"] > factor * b["chattering"] else NO)


def chatters_at_most(a: dict, b: dict, factor: float) -> str:
    """Verdict on "a's torques vary at most `factor` times b's", for two bounded runs."""
    return _bounded(a, b) or (YES if a["chattering"] <= factor * b["chattering"] else NO)


def _conv(r: dict) -> str:
    return "diverged" if r["diverged"] else ("not converged" if r["converged_at"] is None else f"{r['converged_at']:.2f} s")


def _claims(periods: list[dict], slow_pred: float, slow_period: dict | None) -> list[dict]:
    def by(p, key):
        return next((r for r in p["rows"] if r["run"] == key), None)

    out = []
    for p in periods:
        ex, si = by(p, "exact@1"), by(p, "simplified@1")
        out += [
            {"claim": f"convergence in about 1.5 s (exact, simplified; read as within {ABOUT_1_5_S:g} s)", "where": p["label"],
             "measured": f"exact {_conv(ex)}, simplified {_conv(si)}", "verdict": converges_within([ex, si], ABOUT_1_5_S)},
            {"claim": "simplified tracks as well as or better than exact", "where": p["label"],
             "measured": f"exact {_conv(ex)}, simplified {_conv(si)}; RMS q_e: simplified {si['rms_error']:.3g} rad, "
                         f"exact {ex['rms_error']:.3g} rad", "verdict": tracks_as_well(si, ex)},
            {"claim": "small chattering with the simplified model (at most twice the exact law's)", "where": p["label"],
             "measured": f"torque variation: simplified {si['chattering']:.3g} N m/s, exact {ex['chattering']:.3g} N m/s",
             "verdict": chatters_at_most(si, ex, 2.0)},
        ]
        for payload in (1.2, 0.8):
            ro, ad = by(p, f"robust@{payload:g}"), by(p, f"adaptive@{payload:g}")
            if ro is None or ad is None:
                continue
            where = f"{p['label']}, mass {payload:g}x"
            out += [
                {"claim": "robust converges faster than adaptive", "where": where,
                 "measured": f"robust {_conv(ro)}, adaptive {_conv(ad)}", "verdict": converges_faster(ro, ad)},
                {"claim": "robust chatters much more than adaptive (over 1.5 times)", "where": where,
                 "measured": f"torque variation: robust {ro['chattering']:.3g}, adaptive {ad['chattering']:.3g} N m/s",
                 "verdict": chatters_more(ro, ad, 1.5)},
            ]
    ex = by(slow_period, "exact@1") if slow_period is not None else None
    if ex is not None and ex["decay_rate"] is not None:
        out.append({"claim": f"slow mode -(P12 - Pqq/K) = {slow_pred:.3f} 1/s (our prediction)", "where": slow_period["label"],
                    "measured": f"decay of max|q_e| {ex['decay_rate']:.3f} 1/s; linearised slow mode {ex['slow']:.3f} 1/s",
                    "verdict": YES if abs(ex["decay_rate"] - slow_pred) <= 0.1 * abs(slow_pred) else NO})
    for c in out:
        c["holds"] = c["verdict"] == YES
    return out


def choices(m, traj, zeta: int, gains_sets: dict[str, dict], periods: list[dict]) -> dict:
    """The modelling choices the verdicts rest on, measured: the velocity limits (Eq. 30's premise) against the
    runs' speeds, the payload model, the monotone estimates, and the adaptive law's E_q (Eq. 41 with its parameter term)."""
    from generator.control.factory import error_set_for, law_bounds
    from generator.control.robust import DC1_MARGIN
    from generator.simplify import simplify

    v = m.robot.velocity_limits
    over = sorted({f"{r['run']} ({p['label']}): {r['max_speed_ratio']:.3g}x" for p in periods for r in p["rows"]
                   if np.isfinite(r["max_speed_ratio"]) and r["max_speed_ratio"] > 1.0})
    fastest = max((r["max_speed_ratio"] for p in periods for r in p["rows"] if np.isfinite(r["max_speed_ratio"])), default=float("nan"))
    mono = simplify(m, zeta, traj)
    paper = simplify(m, zeta, traj, monotone=False)
    kept = [{"coefficient": m.coefficients[r], "fitted_on": [m.basis[l] for l in f], "bound": float(mono.bounds["alpha"][r]),
             "paper_bound": float(paper.bounds["alpha"][r])}
            for r, f in zip(mono.simplified, mono.fits) if not np.array_equal(mono.K[r], paper.K[r])]
    q0 = traj.sample(0.0)[0]
    qr = traj.sample(np.linspace(0.0, float(traj.tf), 2001))[0]
    tubes = {}
    for name, gkw in gains_sets.items():
        g = make_gains(m.n, dt=PAPER_TS, **gkw)
        state = error_set_for("robust", m, g, q0)
        es = error_set_for("adaptive", m, g, q0, s=mono)
        past = es.beyond_limits(qr.min(axis=0), qr.max(axis=0), m.robot.position_limits)
        # the adaptive law's Eq. 44 bounds over each tube: what the parameter term costs in the law's gains
        narrow, wide = (law_bounds("adaptive", mono, g, e) for e in (state, es))
        tubes[name] = {"V_max_state": state.V_max, "radius_state": float(state.radius.max()), "V_max": es.V_max,
                       "V_theta": es.V_theta, "radius": float(es.radius.max()), "eq43_ratio": es.margin,
                       "beyond_limits": past.tolist(), "Ptheta": gkw.get("Ptheta", 1.0),
                       "dD_state": float(narrow["D"].max()), "dD": float(wide["D"].max()),
                       "k_state": DC1_MARGIN * float(narrow["C"].sum()), "k": DC1_MARGIN * float(wide["C"].sum())}
    return {"velocity_limits": v.tolist(), "runs_over_velocity_limits": over, "fastest_ratio": fastest,
            "payload_range": list(make_gains(m.n).payload_range), "monotone": kept, "adaptive_tube": tubes,
            "position_limits": m.robot.position_limits.tolist()}


def reproduce(out: Path, t_final: float = 25.0, zeta: int | None = None) -> dict:
    """Run everything and write the figures (PNG), the runs (CSV) and summary.json into `out` (replaced whole)."""
    out = Path(out)
    m = pipeline.model_of(ROBOT)  # the model its laws' stages build on
    traj = generator.load_trajectory(generator.default_trajectory(ROBOT))
    zeta = zeta or default_zeta(m)
    paper_gains = {"W": 40.0, "Pqq": 4.0, "Omega": 1.0, "Ptheta": 1.0}
    fast_gains = {"W": 40.0, "Pqq": 4.0, "Omega": 16.0, "Ptheta": 1.0}  # P_12 = 4I
    from generator.outputs import staged

    with staged(out, replace=True) as tmp:
        limits = {}
        table = FIGURE_LAWS + TABLE_EXTRA
        with task("paper: the largest stable T_s of every run", total=2 * len(table)) as t:
            for gains_name, gkw in (("paper", paper_gains), ("fast", fast_gains)):
                g = make_gains(m.n, dt=PAPER_TS, **gkw)
                limits[gains_name] = {}
                # every run of the table, so that "largest stable" holds for the 0.8x runs too
                for name, pl in table:
                    limits[gains_name][f"{name}@{pl:g}"] = stability_limit(Plant(m, pl), _law(name, m, g, traj, zeta), traj, points=11)
                    t.advance()
        periods = [_period(tmp, "ts10ms", m, traj, paper_gains, PAPER_TS, t_final, zeta)]
        stable = math.floor(min(limits["paper"].values()) * 1e3) / 1e3
        if stable < PAPER_TS and stable > 0:
            periods.append(_period(tmp, f"stable{stable * 1e3:g}ms", m, traj, paper_gains, stable, t_final, zeta))
        periods.append(_period(tmp, "fine1ms", m, traj, paper_gains, 0.001, t_final, zeta, extra=False))
        fast = math.floor(min(limits["fast"].values()) * 1e3) / 1e3
        extra = _period(tmp, f"fast{fast * 1e3:g}ms", m, traj, fast_gains, fast, t_final, zeta) if fast > 0 else None
        gp = make_gains(m.n, **paper_gains)  # the gains are multiples of I: the (0, 0) entries are the scalars
        K, P12, Pqq = float(gp.feedback[0, 0]), float(gp.P12[0, 0]), float(gp.Pqq[0, 0])
        slow_pred = -(P12 - Pqq / K)
        assessed = periods + ([extra] if extra else [])
        result = {"robot": ROBOT, "trajectory": traj.name, "zeta": zeta, "t_final": t_final, "converged_below": CONVERGED,
                  "about_1_5_s": ABOUT_1_5_S, "initial_error": INITIAL_ERROR, "plant_step": PLANT_STEP, "figure_payload": FIGURE_LAWS[2][1], "K": K, "P12": P12,
                  "paper_gains": paper_gains, "fast_gains": fast_gains, "limits": limits, "periods": periods,
                  "fast": extra, "slow_predicted": slow_pred,
                  "claims": _claims(assessed, slow_pred, periods[1] if len(periods) > 1 else None),
                  "choices": choices(m, traj, zeta, {"paper": paper_gains, "fast": fast_gains}, assessed)}
        (tmp / "summary.json").write_text(json.dumps(result, indent=2, default=float) + "\n")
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
                         _fmt(r["max_torque"]), _fmt(r["max_speed_ratio"], "", ".3g"), _fmt(r["decay_rate"], "", ".3f"),
                         _fmt(r.get("estimate_error_left"), "", ".3g")])
        figs = [(k, prefix + f) for k, f in sorted(p["figures"].items())]
        periods.append({"label": p["label"], "gains": p["gains"], "rows": rows, "figures": figs})
    claims = [[c["claim"], c["where"], c["measured"], c["verdict"] if c["verdict"] == YES else f"**{c['verdict']}**"]
              for c in result["claims"]]
    tally = {v: sum(c["verdict"] == v for c in result["claims"]) for v in (YES, NO, NEITHER, DIVERGED)}
    limits = [[g, run, f"{v * 1e3:.2f} ms"] for g, d in result["limits"].items() for run, v in d.items()]
    return environment().get_template("paper.md.j2").render(r=result, periods=periods, claims=claims, limits=limits, tally=tally,
                                                            choices=choice_notes(result), explanations=explanations(result))


def choice_notes(result: dict) -> list[str]:
    """The choices the verdicts rest on, one line each, with the figures that show how much they matter."""
    c = result["choices"]
    v = np.degrees(c["velocity_limits"])
    lo, hi = c["payload_range"]
    over = "; ".join(c["runs_over_velocity_limits"]) or "none"
    out = [f"**Convergence** is the time from which every |q_e| stays below {result['converged_below']:g} rad to the end of "
           f"the {result['t_final']:g} s run; the paper's \"about 1.5 s\" is read as within {result['about_1_5_s']:g} s. Convergence "
           f"claims are judged on it (not on RMS); where neither loop converges the verdict is \"{NEITHER}\", and a "
           f"chattering claim on a diverged run is \"{DIVERGED}\".",
           f"**Velocity limits** {', '.join(f'{x:g}' for x in v)} deg/s are the max |qd_k| of Eq. 30 in every ΔC, so the "
           f"bounds assume the arm stays within them; the fastest run reached {c['fastest_ratio']:.3g} times its limit. "
           f"Runs over the limits (max |qd_i|/v_i): {over}.",
           f"**The payload** is the last link's Table 1 entries (mass, first and second moments) scaled together by "
           f"{lo:g} to {hi:g}: its mass distribution is unchanged, where the paper's payload at the end of the third "
           f"link would also move its centre of mass outward. The plant, the Eq. 44 bounds and the adaptive law's "
           f"true parameters all use this scaling."]
    if c["monotone"]:
        kept = ", ".join(f"{k['coefficient']} (fitted on {', '.join(k['fitted_on'])}: Eq. 9 bound {k['bound']:.3g} against "
                         f"{k['paper_bound']:.3g} for the paper's estimate)" for k in c["monotone"])
        out.append(f"**Monotone estimates**: at ζ = {result['zeta']} the simplified model keeps, for {kept}, the estimate "
                   f"of ζ − 1, whose maximum error is smaller (`simplify(monotone=True)`, docs/simplify.md); every other "
                   f"estimate is the paper's least-squares fit.")
    else:
        out.append(f"**Monotone estimates**: at ζ = {result['zeta']} every estimate is the paper's least-squares fit "
                   f"(the monotone rule of docs/simplify.md changes none).")
    for name, tb in c["adaptive_tube"].items():
        past = [f"joint {j + 1} by {x:.2f} rad" for j, x in enumerate(tb["beyond_limits"]) if x > 0]
        where = f"; the tube q_r(t) + E_q leaves the joint limits ({', '.join(past)})" if past else "; the tube stays within the joint limits"
        out.append(f"**The adaptive law's E_q** (gains \"{name}\", P_theta = {tb['Ptheta']:g} I): Eq. 41 with Section 3.3's "
                   f"term ½ θ̃ᵀP_θθ̃ over the payload set gives V_max = {tb['V_max']:.4g}, {tb['V_theta']:.4g} of it the "
                   f"parameter term, against {tb['V_max_state']:.4g} for the initial state errors alone: |q_e,i| <= "
                   f"{tb['radius']:.3g} rad instead of {tb['radius_state']:.3g} rad, Eq. 43 ratio {tb['eq43_ratio']:.3g} "
                   f"(should be << 1){where}. The adaptive runs use the Eq. 44 bounds over that tube: largest ΔD entry "
                   f"{tb['dD']:.3g} (it would be {tb['dD_state']:.3g} without the term) and ΔC1 = k I with k = {tb['k']:.3g} "
                   f"(against {tb['k_state']:.3g}). A smaller P_theta (faster adaptation) shrinks the term in proportion.")
    return out


def _row(period: dict, key: str) -> dict | None:
    return next((r for r in period["rows"] if r["run"] == key), None)


def explanations(result: dict) -> list[str]:
    """Why the claims come out as they do, from the measured figures; each headline follows the measurement."""
    out = []
    paper = result["periods"][0]
    ex10 = _row(paper, "exact@1")
    lim = result["limits"]["paper"]
    K = result["K"]
    if ex10["spectral_radius"] > 1.0:
        out.append(f"**{_ms(paper['Ts'])} sampling is unstable for this arm with the paper's gains.** The linearised sampled "
                   f"loop of the exact law has spectral radius {ex10['spectral_radius']:.2f} at {_ms(paper['Ts'])}: the "
                   f"continuous loop's fast mode is {ex10['fast']:.0f} 1/s (K = W + Pqq Omega^-1 Pqq = {K:g} acting on the small "
                   f"inertia of the outer joints), so |fast| T_s = {abs(ex10['fast']) * paper['Ts']:.1f}, where the limit "
                   f"below corresponds to |fast| T_s = {abs(ex10['fast']) * lim['exact@1']:.2f}. The check puts the limit at "
                   f"{lim['exact@1'] * 1e3:.2f} ms for the exact law and {min(lim.values()) * 1e3:.2f} ms for the slowest of "
                   f"the four.")
    slow = result["slow_predicted"]
    stable = next((p for p in result["periods"] if "largest stable" in p["label"]), None)
    if stable is not None:
        ex = _row(stable, "exact@1")
        fast_enough = converged(ex) and ex["converged_at"] <= result["about_1_5_s"]
        head = "Convergence within about 1.5 s" if fast_enough else "Convergence is slow, not 1.5 s"
        out.append(f"**{head}.** On the surface s = 0 the error decays as exp(-P12 t), and the continuous loop's slow mode "
                   f"is -(P12 - Pqq/K) = {slow:.3f} 1/s for the paper's gains whatever the arm: from "
                   f"{result['initial_error']:g} rad to {result['converged_below']:g} rad takes "
                   f"ln({result['initial_error'] / result['converged_below']:g})/{abs(slow):.3f} = "
                   f"{math.log(result['initial_error'] / result['converged_below']) / abs(slow):.1f} s. Measured "
                   f"({stable['label']}): decay rate {_fmt(ex['decay_rate'], ' 1/s', '.3f')}, exact law {_conv(ex)}.")
    fast = result.get("fast")
    if fast:
        rows = {k: _row(fast, k) for k in ("exact@1", "simplified@1", "robust@1.2", "adaptive@1.2")}
        out.append(f"**With P12 = 4I (Omega = 16I)**, at {_ms(fast['Ts'])}: " + ", ".join(f"{k.split('@')[0]} {_conv(r)}" for k, r in rows.items())
                   + f". Convergence within {result['about_1_5_s']:g} s for exact and simplified: "
                   f"{converges_within([rows['exact@1'], rows['simplified@1']], result['about_1_5_s'])}.")
    surprises = [f"{r['run']} at {p['label']} (spectral radius {r['spectral_radius']:.4f}, max |qd_i|/v_i {r['max_speed_ratio']:.3g})"
                 for p in result["periods"] + ([fast] if fast else []) for r in p["rows"]
                 if r["diverged"] and r["spectral_radius"] < 1.0]
    if surprises:
        out.append("**Diverged although the linearised check predicts a stable loop**: " + "; ".join(surprises) + ". The "
                   "check linearises the loop without its sign terms; their amplitude grows with the bounds (the adaptive "
                   "law's ΔD and k over its E_q with the parameter term, above), and at a coarse T_s they act for a "
                   "whole period.")
    fine = next((p for p in result["periods"] if "fine" in p["label"]), None)
    if fine is not None and stable is not None:
        rf, rs = _row(fine, "robust@1.2"), _row(stable, "robust@1.2")
        out.append(f"**The sign term of Eq. 35 and the sampling period.** It switches at most once per sample, so at a coarse "
                   f"T_s its whole amplitude acts for a whole period. Robust law, mass 1.2x: at {stable['label']} {_conv(rs)} "
                   f"(RMS {rs['rms_error']:.3f} rad, chattering {rs['chattering']:.3g} N m/s); at {fine['label']} {_conv(rf)} "
                   f"(RMS {rf['rms_error']:.3f} rad, chattering {rf['chattering']:.3g} N m/s). The boundary-layer runs use the "
                   f"narrowest width in {LAYERS[0]:g}..{LAYERS[-1]:g} rad/s the sampled-data check accepts; a wide layer "
                   f"leaves an error of about eps/P12.")
        af = _row(fine, "adaptive@1.2")
        left = af.get("estimate_error_left")
        lo, hi = result["choices"]["payload_range"]
        out.append(f"**Robust against adaptive at {fine['label']}, mass 1.2x**: converges faster: {converges_faster(rf, af)} "
                   f"(robust {_conv(rf)}, adaptive {_conv(af)}); chatters much more: {chatters_more(rf, af, 1.5)} "
                   f"(torque variation {rf['chattering']:.3g} vs {af['chattering']:.3g} N m/s). "
                   + (f"The adaptive estimates end with {100 * left:.3g} % of their initial error to the true parameters "
                      f"of the {hi:g}x plant (P_theta = {result['paper_gains']['Ptheta']:g} I)." if left is not None else ""))
    return out
