"""Laws by name, with the simplified model and the bounds each needs."""
from __future__ import annotations

import numpy as np

from .. import bounds as eqs
from ..model import ExactModel
from ..simplify import simplify
from . import LAWS, ExactAdaptiveLaw, ExactLaw, Gains, SimplifiedAdaptiveLaw, SimplifiedLaw


def make_law(name: str, m: ExactModel, gains: Gains, trajectory, zeta: int | None = None, qe0: float = 0.2,
             qde0: float = 0.0, boundary_layer: float | None = None, workspace: bool = False, coriolis: str = "christoffel",
             threshold: float | None = None, rho: str = "state", per_coefficient: bool = False, dc1: str = "k"):
    """The law `name` (one of LAWS) for the model, with the simplified model and bounds the simplified laws need.

    simplified: Eq. 34 with the Eq. 10 bounds over the E_q of the initial errors (Eqs. 41-43);
    robust: the same with the Eq. 44 bounds over gains.payload_range (nominal estimates);
    adaptive: Eqs. 46/49 with the Eq. 44 bounds of a model re-estimated per payload.
    workspace=True simplifies over the joint-limit box instead, whose bounds hold at every
    position in it (no tracking-error set is needed). trajectory may then be None.
    threshold: prune the simplified model's terms below this fraction of peak torque
    (`generator.prune`, along the trajectory). rho: "state" for Eq. 34's braces, "constant"
    for their bound along the motion (`bounds.rho_bound`). per_coefficient: the paper's
    per-coefficient selection (each coefficient its own zeta functions). dc1: "k" (the
    paper's k I) or "alternative" (the form below Eq. 40, for arms whose light links a
    large k I would make fast).
    """
    if name not in LAWS:
        raise ValueError(f"law = {name!r}: expected one of {', '.join(LAWS)}")
    if name == "exact":
        return ExactLaw(m, gains, coriolis)
    if name == "exact-adaptive":
        return ExactAdaptiveLaw(m, gains)
    if threshold is not None and workspace:
        raise ValueError("make_law: pruning measures the terms along a trajectory; it has no workspace form")
    zeta = zeta if zeta is not None else (m.p if threshold is not None else default_zeta(m))
    errors = None if workspace else eqs.error_set(m, trajectory.sample(0.0)[0], qe0, qde0, gains.Pqq, gains.Omega)
    bl = boundary_layer if boundary_layer is not None else gains.boundary_layer
    where = {"workspace": True} if workspace else {"trajectory": trajectory}
    if threshold is not None:
        from ..prune import motion, prune, significance

        base = simplify(m, zeta, per_coefficient=per_coefficient, **where)
        mo = motion(m, trajectory)
        s = prune(base, threshold, significance(m, base.K, mo, errors), errors)
    else:
        s = simplify(m, zeta, errors=errors if name == "simplified" else None, per_coefficient=per_coefficient, **where)
    b = law_bounds(name, s, gains, errors)
    rho_max = None
    if rho == "constant":
        if trajectory is None:
            raise ValueError("make_law: rho = 'constant' bounds the braces along a trajectory")
        from ..prune import motion

        mo = motion(m, trajectory)
        rho_max = eqs.rho_bound(b, gains.P12, m.robot.velocity_limits, mo.qd_hi, mo.qdd_hi)
    elif rho != "state":
        raise ValueError(f"make_law: rho = {rho!r}: expected 'state' or 'constant'")
    return simplified_law(name, s, gains, b, bl, rho_max, dc1)


def law_bounds(name: str, s, gains: Gains, errors, varied: np.ndarray | None = None) -> dict:
    """The bound matrices the simplified law `name` uses on s: its own (Eq. 9/10) for
    simplified, Eq. 44 over the payload set for robust (nominal estimates) and adaptive (refit).

    On a pruned model (`generator.prune`) the robust law's Eq. 44 bound is the triangle
    inequality of `bounds.payload_shortcut`: its Eq. 10 bound plus kappa times the
    maximum of the last link's part of each coefficient (`varied`, the same for every
    pruned model of a robot and tube, so computed once for a whole front).
    """
    if name == "simplified":
        return s.bounds
    low, high = gains.payload_range
    if name == "robust" and "pruning" in s.bounds:
        if varied is None:
            varied = varied_max(s, errors)
        kappa = max(abs(1 - low), abs(high - 1))
        return eqs.model_bounds(s, s.bounds["Dalpha"] + kappa * varied)
    return eqs.model_bounds(s, eqs.payload_search(s, low, high, refit=(name == "adaptive"), errors=errors))


def varied_max(s, errors) -> np.ndarray:
    """(r,) max over the tube of |the last link's part of each coefficient| (Eq. 44's varied part)."""
    return eqs._search(s, errors)(eqs.payload_scaled_K(s, 2.0) - s.model.K)


def simplified_law(name: str, s, gains: Gains, bounds: dict, boundary_layer: float | None = None, rho_max=None,
                   dc1: str = "k"):
    """The simplified law `name` ("simplified", "robust" or "adaptive") on s with the given bounds."""
    bl = boundary_layer if boundary_layer is not None else gains.boundary_layer
    if name == "simplified":
        return SimplifiedLaw(s, gains, bounds=bounds, dc1=dc1, boundary_layer=bl, rho_max=rho_max)
    if name == "robust":
        return SimplifiedLaw(s, gains, bounds=bounds, dc1=dc1, boundary_layer=bl, name="robust", rho_max=rho_max)
    return SimplifiedAdaptiveLaw(s, gains, bounds=bounds, dc1=dc1, boundary_layer=bl, rho_max=rho_max)


def default_zeta(m: ExactModel) -> int:
    """A middle zeta: half of the largest term count (2 for the paper's arm: d11 and four h's simplified)."""
    return max(1, max(np.count_nonzero(m.K, axis=1)) // 2)
