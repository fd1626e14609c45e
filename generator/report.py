"""Text and JSON reports of a model, rendered from the Jinja2 templates in templates/."""
from __future__ import annotations

import json
from pathlib import Path

import jinja2
import numpy as np

from .model import ExactModel


def environment() -> jinja2.Environment:
    """The template environment: StrictUndefined, so a missing name fails instead of printing nothing."""
    # Installed: templates/ is package data at generator/templates; in a source
    # checkout it sits beside generator/.
    here = Path(__file__).resolve().parent
    root = here / "templates"
    if not root.is_dir():
        root = here.parent / "templates"
    loader = jinja2.FileSystemLoader(str(root))
    return jinja2.Environment(loader=loader, undefined=jinja2.StrictUndefined, keep_trailing_newline=True)


def inspect_data(m: ExactModel) -> dict:
    """Everything `zetagen inspect` shows, as plain data (the JSON form)."""
    r = m.robot
    counts = m.term_counts
    return {
        "robot": r.name,
        "description": r.description,
        "source": r.source,
        "n": r.n,
        "joints": [
            {
                "index": i + 1,
                "name": j.name,
                "type": j.kind,
                "position_limits": list(j.position_limits),
                "velocity_limit": j.velocity_limit,
                "acceleration_limit": j.acceleration_limit,
                "armature": j.armature,
            }
            for i, j in enumerate(r.joints)
        ],
        "p": m.p,
        "basis": m.basis,
        "coefficients": [{"name": c, "terms": counts[c]} for c in m.coefficients],
        "total_terms": int(sum(counts.values())),
        "max_terms": int(max(counts.values())),
        "n_theta": int(len(m.theta)),
        "default_trajectory": _default_trajectory(m),
    }


def _default_trajectory(m: ExactModel) -> str | None:
    from .trajectory import default_trajectory, shipped_trajectories

    name = f"{m.robot.name}_default"
    if m.robot.source.endswith("(shipped)") and name in shipped_trajectories():
        return default_trajectory(m.robot.name)
    return None


def inspect_text(m: ExactModel) -> str:
    data = inspect_data(m)
    # Lay the coefficient table out in columns here, not in the template.
    cells = [f"{c['name']:<6}{c['terms']:>4}" for c in data["coefficients"]]
    per_row = 6
    rows = ["   ".join(cells[k : k + per_row]) for k in range(0, len(cells), per_row)]
    width = len(str(len(data["basis"])))
    basis_rows = [f"{k + 1:>{width}}  {b}" for k, b in enumerate(data["basis"])]
    joint_rows = [
        f"{j['index']:>2}  {j['name']:<10} {j['type']:<9} [{j['position_limits'][0]:+.4g}, {j['position_limits'][1]:+.4g}]"
        f"  {j['velocity_limit']:.4g}  {j['acceleration_limit']:.4g}  {j['armature']:.4g}"
        for j in data["joints"]
    ]
    return environment().get_template("inspect.txt.j2").render(
        data=data, coefficient_rows=rows, basis_rows=basis_rows, joint_rows=joint_rows
    )


def inspect_json(m: ExactModel) -> str:
    return json.dumps(inspect_data(m), indent=2, default=_plain) + "\n"


def _plain(x):
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(type(x))


def simplify_data(s, traj, errors=None, payload=None, friction_uncertainty=0.0) -> dict:
    """Everything `zetagen simplify` shows, as plain data."""
    m = s.model
    b = s.bounds
    extra = [key for key in ("Dalpha", "payload", "payload_shortcut") if key in b]
    fits = dict(zip(s.simplified, s.fits))
    rows = []
    for r, name in enumerate(m.coefficients):
        terms = {m.basis[l]: float(s.K[r, l]) for l in np.flatnonzero(s.K[r])}
        # "bound": Eq. 9's proved upper bound, "found": the largest value its search evaluated (likewise
        # "Dalpha"/"Dalpha_found", "payload"/"payload_found"); "payload_shortcut" is the k_m factor's bound
        row = {"name": name, "simplified": r in s.simplified, "terms": terms, "bound": float(b["alpha"][r]),
               "found": float(b["alpha_found"][r])}
        if r in fits:
            row["fitted_on"] = [m.basis[l] for l in fits[r]]
        row.update({key: float(b[key][r]) for key in extra})
        row.update({key + "_found": float(b[key + "_found"][r]) for key in extra if key + "_found" in b})
        rows.append(row)
    data = {
        "robot": m.robot.name,
        "domain": s.domain,
        "trajectory": traj.name if traj is not None else None,
        "tf": float(traj.tf) if traj is not None else None,
        "zeta": s.zeta,
        "p": m.p,
        "per_coefficient": s.per_coefficient is not None,
        "selected": [{"index": int(l), "function": m.basis[l]} for l in s.selected],
        "coefficients": rows,
        "simplified_count": len(s.simplified),
        "functions_evaluated": len(s.used_functions()),
        # why more than zeta: a coefficient of at most zeta terms is not simplified (Eq. 8), so its functions stay
        "functions_kept_exact": len(set(s.used_functions()) - {int(l) for l in s.selected}),
        "terms": int(np.count_nonzero(s.K)),
        "exact_terms": int(np.count_nonzero(m.K)),
        "largest_bound": float(b["alpha"].max()),
        "largest_found": float(b["alpha_found"].max()),
        "matrices_from": b["source"],
        "friction_uncertainty": float(friction_uncertainty),
        "matrices": {key: b[key].tolist() for key in ("D", "G", "C", "B")},
        "h": b["h"].tolist(),
    }
    if errors is not None:
        data["error_set"] = {"V_max": errors.V_max, "Pqq": errors.Pqq.tolist(), "radius": errors.radius.tolist(), "eq43_ratio": errors.margin}
        data["largest_tracking_bound"] = float(b["Dalpha"].max())
    if payload is not None:
        data["payload"] = {"low": payload[0], "high": payload[1]}
    return data


def _matrix_rows(name: str, value) -> list[str]:
    a = np.atleast_2d(np.asarray(value))
    return [f"{name if i == 0 else '':<8}" + " ".join(f"{v:10.3e}" for v in row) for i, row in enumerate(a)]


def simplify_text(s, traj, errors=None, payload=None, friction_uncertainty=0.0) -> str:
    data = simplify_data(s, traj, errors, payload, friction_uncertainty)
    heads = [("bound", "Eq. 9"), ("Dalpha", "Eq. 10"), ("payload", "Eq. 44"), ("payload_shortcut", "Eq. 44 k_m")]
    heads = [(k, h) for k, h in heads if k == "bound" or k in data["coefficients"][0]]
    coefficient_rows = ["name   kind       " + " ".join(f"{h:>11}" for _, h in heads) + "   form"]
    for c in data["coefficients"]:
        form = " ".join(f"{v:+.6g}*{f}" if f != "1" else f"{v:+.6g}" for f, v in c["terms"].items())
        tag = "simplified" if c["simplified"] else "exact"
        coefficient_rows.append(f"{c['name']:<6} {tag:<10} " + " ".join(f"{c[k]:11.3e}" for k, _ in heads) + f"   {form}")
    selected_rows = [f"{k + 1:>3}  phi_{e['index'] + 1} = {e['function']}" for k, e in enumerate(data["selected"])]
    matrix_rows = []
    for key, label in (("D", "Delta D"), ("G", "Delta G"), ("C", "Delta C"), ("B", "Delta B")):
        matrix_rows += _matrix_rows(label, data["matrices"][key])
    where = f"along {data['trajectory']} (tf = {data['tf']} s)" if traj is not None else "over the joint-limit box"
    over = []
    for key, label in (("bound", "Eq. 9"), ("Dalpha", "Eq. 10"), ("payload", "Eq. 44")):
        rows = [c for c in data["coefficients"] if c["simplified"] and c.get(key + "_found" if key != "bound" else "found", 0) > 0]
        if rows:
            ratio = max(c[key] / c[key + "_found" if key != "bound" else "found"] for c in rows)
            over.append(f"{label}'s within {100 * (ratio - 1):.3g} %")
    notes = ["every bound is a proved upper bound, above the largest value its search found: " + ", ".join(over)] if over else []
    if errors is not None:
        e = data["error_set"]
        notes.append(f"tracking errors (Eqs. 41-43): V_max = {e['V_max']:.4g}, |q_e,i| <= {max(e['radius']):.4g} rad, "
                     f"Eq. 43 ratio {e['eq43_ratio']:.3g}; largest Eq. 10 bound {data['largest_tracking_bound']:.3e}")
    if payload is not None:
        notes.append(f"payload set (Eq. 44): last-link mass {payload[0]:g} to {payload[1]:g} of nominal")
    return environment().get_template("simplify.txt.j2").render(
        data=data, where=where, notes=notes, coefficient_rows=coefficient_rows, selected_rows=selected_rows, matrix_rows=matrix_rows)


def simplify_json(s, traj, errors=None, payload=None, friction_uncertainty=0.0) -> str:
    return json.dumps(simplify_data(s, traj, errors, payload, friction_uncertainty), indent=2) + "\n"
