"""The generated folder's README.md: what the controller is, its interface, gains, validity region, build and a
firmware loop, written from report.json's data (`readme`) through templates/package.md.j2.

The values are computed here and the template only lays them out. Everything comes from the report, so the same
report gives the same bytes (verify's `regenerate` check compares this file too). The README is written by
`generate`, before anything is verified, so it holds no verify table and tells the reader to run `zetagen verify`.
"""
from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from .report import environment

# The C forms a step can be lowered to (`lowering`), as the header, the CLI and the package README name them.
FORMS = {"slotine-li": "Slotine–Li recursion", "recursive": "Newton–Euler recursion with the Christoffel C",
         "lagrange": "Lagrange–Euler expressions", "lagrange-regressor": "Lagrange–Euler regressor",
         "basis-direct": "basis expansion, each function by its own cos and sin",
         "basis-recurrence": "basis expansion, the functions by angle-sum recurrences",
         "basis-table": "basis expansion as loops over constant tables"}


def evaluates_basis(form: str) -> bool:
    """Whether a step of this form evaluates the basis functions phi_l(q): only the basis expansion's forms do; the
    recursions and the Lagrange-Euler expressions take sin and cos of the joints and never form phi."""
    return form.startswith("basis-")


def describe(report: dict) -> str:
    """The controller of a report.json in one phrase naming its law and the form its step takes, e.g. "exact law,
    Slotine–Li recursion" or "robust law, zeta = 2, 6 functions evaluated (the 2 selected and 4 that the coefficients
    of at most zeta terms keep exactly), basis expansion, ...". Why more functions than zeta: a coefficient with at most zeta terms is not
    simplified (Eq. 8's set a has only those with more), so its own functions stay."""
    law, form = report["law"], report["form"]
    name = FORMS.get(form, form)
    if not evaluates_basis(form):
        return f"{law} law, {name}"
    used = report["basis_evaluated"]
    if law in ("exact", "exact-adaptive"):
        return f"{law} law, all p = {len(used)} basis functions, {name}"
    chosen = len(set(report["selected"]) & set(used))
    if chosen == 0:
        return f"{law} law, zeta = {report['zeta']}, {len(used)} functions evaluated (no coefficient has more than zeta terms, so none is simplified), {name}"
    why = f"the {chosen} selected" + (f" and {len(used) - chosen} that the coefficients of at most zeta terms keep exactly"
                                      if len(used) > chosen else "")
    return f"{law} law, zeta = {report['zeta']}, {len(used)} functions evaluated ({why}), {name}"


# The paper's equations each law implements (Bartoszewicz 1992), for the README's first line.
_EQUATIONS = {"exact": "Eq. 16", "exact-adaptive": "Eqs. 21 and 25", "simplified": "Eq. 34 with the Eq. 10 bounds",
              "robust": "Eq. 34 with the Eq. 44 bounds over the payload range", "adaptive": "Eqs. 46 and 49"}


def _num(x: float) -> str:
    return f"{float(x):.6g}"


def _times_i(x: float) -> str:
    return "I" if x == 1 else f"{_num(x)} I"


def _matrix(a, key: str = "") -> str:
    """A gain as "40 I", "diag(40, 20, 10)", or for a full matrix its diagonal and where its entries are."""
    a = np.asarray(a, dtype=float)
    if a.ndim == 0:
        return _times_i(float(a))
    if a.ndim == 1:
        return f"diag({', '.join(_num(x) for x in a)})"
    if np.count_nonzero(a - np.diag(np.diag(a))) == 0:
        d = np.diag(a)
        return _times_i(float(d[0])) if np.all(d == d[0]) else f"diag({', '.join(_num(x) for x in d)})"
    n = a.shape[0]
    return (f"a full {n} × {n} matrix (report.json's `gains.{key}`), diagonal ({', '.join(_num(x) for x in np.diag(a))})")


def _units(joints: list[dict]) -> dict[str, str]:
    """The units of q, qd, qdd and tau for these joints: rad and N m, with the prismatic joints' m and N named."""
    prism = [str(i) for i, j in enumerate(joints) if j["kind"] == "prismatic"]
    if not prism:
        return {"q": "rad", "qd": "rad/s", "qdd": "rad/s²", "tau": "N m"}
    if len(prism) == len(joints):
        return {"q": "m", "qd": "m/s", "qdd": "m/s²", "tau": "N"}
    at = f" for joint{'s' if len(prism) > 1 else ''} {', '.join(prism)}"
    return {"q": f"rad (m{at})", "qd": f"rad/s (m/s{at})", "qdd": f"rad/s² (m/s²{at})", "tau": f"N m (N{at})"}


def _ops(ops: dict) -> str:
    kinds = ("add", "mul", "div", "sqrt", "sin", "cos", "call", "cmp")
    return ", ".join(f"{ops[k]} {k}" for k in kinds if ops.get(k)) + f"; {ops['total']} in all"


def _validity(r: dict, units: dict[str, str]) -> list[str]:
    """The region the bounds (and the clamp, and fixed point's formats) assume, one bullet each."""
    law, spec, joints = r["law"], r.get("spec") or {}, r["joints"]
    lo, hi = r["gains"]["payload_range"]
    out = []
    if r["bounds"] is None:
        out.append(f"The {law} law uses the exact model: no simplification bound is involved. It assumes the plant is "
                   "the robot file's" + (f", with the last link's mass anywhere in {_num(lo)}–{_num(hi)} times nominal for "
                                         "the estimates' error set (Eq. 48)" if law == "exact-adaptive" else ", at its nominal payload") + ".")
    else:
        if r.get("domain") == "workspace":
            box = ", ".join(f"{j['name']} in [{_num(j['position'][0])}, {_num(j['position'][1])}]" for j in joints)
            out.append(f"Positions: the bounds hold anywhere in the joint-limit box ({box}; "
                       f"{units['q']}).")
        else:
            qe0 = spec.get("initial_error")
            e = r.get("error_set")
            where = f"along the trajectory {r['trajectory']}"
            if e is not None:
                rad = ", ".join(_num(x) for x in e["radius"])
                start = ("" if qe0 is None else f" of an initial error |q_e(0)| ≤ {_num(qe0)} {units['q']} on every joint "
                         "(and q̇_e(0) = 0)")  # a report without the spec (emit.render called alone) does not say
                out.append(f"Positions: the bounds hold {where}, within the tracking-error set E_q (Eqs. 41–43){start}: "
                           f"V_max = {_num(e['V_max'])}, so |q_e,i| ≤ ({rad}) over the motion; Eq. 43's ratio is "
                           f"{_num(e['margin'])} (it should be ≪ 1). A start farther off leaves the set the bounds cover.")
            else:
                out.append(f"Positions: the bounds hold {where}.")
        vel = ", ".join(_num(j["velocity"]) for j in joints)
        out.append(f"Velocities: |q̇_i| ≤ ({vel}) {units['qd']}, the robot file's limits, which ΔC's bound (Δh times "
                   "them) assumes.")
        if law in ("robust", "adaptive"):
            out.append(f"Payload: the last link's mass anywhere in {_num(lo)}–{_num(hi)} times nominal (Eq. 44's set), "
                       "which the robust term covers.")
        else:
            out.append("Payload: the nominal one (the simplified law's Eq. 10 bounds are for the nominal plant).")
    clamped = [(j["name"], j["effort"]) for j in joints if j["effort"] is not None]
    if clamped:
        out.append("Torque: the step clamps " + ", ".join(f"{n} to ±{_num(v)}" for n, v in clamped)
                   + f" {units['tau']} (limits.effort) and sets bit i of `s->torque_saturated` when it clamped joint i.")
    if r.get("fixed"):
        env = r["fixed"]["envelope"]
        parts = [f"{k} from ({', '.join(_num(x) for x in env[k][0])}) to ({', '.join(_num(x) for x in env[k][1])})"
                 for k in ("q", "qd", "qr", "qdr", "qddr") if k in env]  # the arguments' (the estimates' too: report.json)
        out.append("Fixed point: the formats are verified for inputs inside the envelope " + "; ".join(parts)
                   + "; the step clamps each input to it (so no value can wrap) and sets `s->saturation` when one lay outside.")
    return out


def readme(r: dict) -> str:
    """The folder's README.md for the report.json `r` (every value from it: the same report, the same bytes)."""
    P, n = r["prefix"], r["n"]
    M = P.upper()
    units = _units(r["joints"])
    fixed = bool(r.get("fixed"))
    drive = r.get("drive") or {}
    vf = drive.get("velocity_filter")
    g = r["gains"]
    real = f"{P}_real"
    kind = "int32_t fixed point" if fixed else r["scalar"]
    frac = (r["fixed"] or {}).get("inputs", {}) if fixed else {}
    ofrac = (r["fixed"] or {}).get("outputs", {}) if fixed else {}

    def arg(name: str, what: str, unit: str) -> list[str]:
        q = f", Q format {M}_FRAC_{name.upper()} = {frac.get(name, ofrac.get(name))}" if fixed else ""
        return [f"`{name}[{M}_N]`", what, f"{unit}{q}"]

    rows = [arg("q", "measured joint positions", units["q"]), arg("qd", "measured joint velocities", units["qd"]),
            arg("qr", "reference positions, at the same instant", units["q"]), arg("qdr", "reference velocities", units["qd"]),
            arg("qddr", "reference accelerations", units["qdd"]), arg("tau", "out: joint torques (forces)", units["tau"])]
    gains = [("T_s (`" + M + "_DT`)", f"{_num(r['dt'])} s: call the step every T_s (the law was designed and checked for it)"),
             ("W", _matrix(g["W"], "W")), ("P_qq", _matrix(g["Pqq"], "Pqq")), ("Ω", _matrix(g["Omega"], "Omega"))]
    if r["law"] in ("exact-adaptive", "adaptive"):
        gains.append(("P_θ", _matrix(g["Ptheta"], "Ptheta")))
    if g.get("integral"):
        gains.append(("integral action", f"k_i = {_num(g['integral'])} 1/s; the step tracks q_r − w, w += k_i T_s (q − q_r) "
                      f"clamped to ±{_num(g['integral_limit'])} rad, kept in the state (`theta`)"))
    if r["bounds"] is not None:
        gains.append(("boundary layer", "none (sign)" if g["boundary_layer"] is None else f"{_num(g['boundary_layer'])} rad/s"))
        gains.append(("ΔC₁ form", "k I, k = " + _num(r["bounds"]["k"]) if r.get("dc1") != "alternative"
                      else "the alternative below Eq. 40 (−S G(s) ΔC |s|)"))
    why = None
    if r["law"] in ("robust", "adaptive") and r["ops"]["total"] >= r["ops_exact"]["total"]:
        why = (f"On this arm the step costs more than the exact law's ({r['ops_exact']['total']} operations): what the "
               f"simplified law buys here is robustness to the payload range, not operations.")
    encoder = bool(vf)
    ctx = {
        "P": P, "M": M, "n": n, "real": real, "version": r["zetagen"], "robot": r["robot"], "describe": describe(r),
        "equation": _EQUATIONS.get(r["law"], r["law"]), "kind": kind, "ops": _ops(r["ops"]), "ops_exact": r["ops_exact"]["total"],
        "why": why, "rows": rows, "gains": gains, "validity": _validity(r, units), "encoder": encoder,
        "filter": None if not vf else ("the raw backward difference (q − q_prev)/T_s" if vf["cutoff_hz"] == "none" else
                                       f"the backward difference through a first-order filter at {_num(vf['cutoff_hz'])} Hz "
                                       f"(`{M}_VELOCITY_A` = {_num(vf['a'])})"),
        "reference": r.get("reference"), "fixed": fixed, "state": r["state_size"],
        "joints": ", ".join(f"{j['name']} ({j['kind']})" for j in r["joints"]),
        "files": [f for f in r["files"]],
    }
    return environment().get_template("package.md.j2").render(**ctx)


# What `zetagen verify` leaves in the folder: the table it printed, and the SHA-256 of every file it checked, so
# that the record is only taken as the folder's while those files are unchanged (`verification_current`).
VERIFICATION = "verification.txt"


def _digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def verification_text(folder, files: list[str], table: str, summary: str, command: str) -> str:
    """The text of the folder's verification record: `command` as run, the checks' table and summary, and the SHA-256
    of each of `files` (names in `folder`) as the check saw them."""
    d = Path(folder)
    lines = [f"Written by `{command}`: the checks these files passed, failed or could not run. `zetagen generate`",
             "removes this file when it writes files other than the ones hashed below.", "", table, "", summary, "",
             "Files checked (SHA-256):"]
    lines += [f"  {_digest(d / n)}  {n}" for n in sorted(files) if (d / n).is_file()]
    return "\n".join(lines) + "\n"


def verification_current(folder) -> bool:
    """Whether the folder's verification record exists and every file it hashes is still there with those bytes."""
    d = Path(folder)
    try:
        text = (d / VERIFICATION).read_text(encoding="utf-8")
    except OSError:
        return False
    rows = [ln.split() for ln in text.split("Files checked (SHA-256):", 1)[-1].splitlines() if ln.strip()]
    if "Files checked (SHA-256):" not in text or not rows:
        return False
    return all(len(r) == 2 and (d / r[1]).is_file() and _digest(d / r[1]) == r[0] for r in rows)
