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


def simplify_data(s, traj) -> dict:
    """Everything `zetagen simplify` shows, as plain data."""
    m = s.model
    rows = []
    for r, name in enumerate(m.coefficients):
        terms = {m.basis[l]: float(s.K[r, l]) for l in np.flatnonzero(s.K[r])}
        rows.append({"name": name, "simplified": r in s.simplified, "terms": terms, "bound": float(s.bounds["alpha"][r])})
    return {
        "robot": m.robot.name,
        "trajectory": traj.name,
        "tf": float(traj.tf),
        "zeta": s.zeta,
        "p": m.p,
        "selected": [{"index": int(l), "function": m.basis[l]} for l in s.selected],
        "coefficients": rows,
        "simplified_count": len(s.simplified),
        "functions_evaluated": len(s.used_functions()),
        "terms": int(np.count_nonzero(s.K)),
        "exact_terms": int(np.count_nonzero(m.K)),
        "largest_bound": float(s.bounds["alpha"].max()),
    }


def simplify_text(s, traj) -> str:
    data = simplify_data(s, traj)
    coefficient_rows = []
    for c in data["coefficients"]:
        form = " ".join(f"{v:+.6g}*{f}" if f != "1" else f"{v:+.6g}" for f, v in c["terms"].items())
        tag = "simplified" if c["simplified"] else "exact"
        coefficient_rows.append(f"{c['name']:<6} {tag:<10} |err| <= {c['bound']:.3e}   {form}")
    selected_rows = [f"{k + 1:>3}  phi_{e['index'] + 1} = {e['function']}" for k, e in enumerate(data["selected"])]
    return environment().get_template("simplify.txt.j2").render(data=data, coefficient_rows=coefficient_rows, selected_rows=selected_rows)


def simplify_json(s, traj) -> str:
    return json.dumps(simplify_data(s, traj), indent=2) + "\n"
