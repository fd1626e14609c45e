"""Laws by name, with the simplified model and the bounds each needs."""
from __future__ import annotations

import numpy as np

from .. import bounds as eqs
from ..model import ExactModel
from ..simplify import simplify
from . import LAWS, ExactAdaptiveLaw, ExactLaw, Gains, SimplifiedAdaptiveLaw, SimplifiedLaw


def make_law(name: str, m: ExactModel, gains: Gains, trajectory, zeta: int | None = None, qe0: float = 0.2,
             qde0: float = 0.0, boundary_layer: float | None = None, workspace: bool = False, coriolis: str = "christoffel"):
    """The law `name` (one of LAWS) for the model, with the simplified model and bounds the simplified laws need.

    simplified: Eq. 34 with the Eq. 10 bounds over the E_q of the initial errors (Eqs. 41-43);
    robust: the same with the Eq. 44 bounds over gains.payload_range (nominal estimates);
    adaptive: Eqs. 46/49 with the Eq. 44 bounds of a model re-estimated per payload.
    workspace=True simplifies over the joint-limit box instead, whose bounds hold at every
    position in it (no tracking-error set is needed). trajectory may then be None.
    """
    if name not in LAWS:
        raise ValueError(f"law = {name!r}: expected one of {', '.join(LAWS)}")
    if name == "exact":
        return ExactLaw(m, gains, coriolis)
    if name == "exact-adaptive":
        return ExactAdaptiveLaw(m, gains)
    zeta = zeta if zeta is not None else default_zeta(m)
    errors = None if workspace else eqs.error_set(m, trajectory.sample(0.0)[0], qe0, qde0, gains.Pqq, gains.Omega)
    bl = boundary_layer if boundary_layer is not None else gains.boundary_layer
    where = {"workspace": True} if workspace else {"trajectory": trajectory}
    if name == "simplified":
        s = simplify(m, zeta, errors=errors, **where)
        return SimplifiedLaw(s, gains, boundary_layer=bl)
    s = simplify(m, zeta, **where)
    low, high = gains.payload_range
    alpha = eqs.payload_search(s, low, high, refit=(name == "adaptive"), errors=errors)
    b = eqs.model_bounds(s, alpha)
    if name == "robust":
        return SimplifiedLaw(s, gains, bounds=b, boundary_layer=bl, name="robust")
    return SimplifiedAdaptiveLaw(s, gains, bounds=b, boundary_layer=bl)


def default_zeta(m: ExactModel) -> int:
    """A middle zeta: half of the largest term count (2 for the paper's arm: d11 and four h's simplified)."""
    return max(1, max(np.count_nonzero(m.K, axis=1)) // 2)
