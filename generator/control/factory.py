"""Laws by name, with the simplified model and the bounds each needs; the built-in laws' registration."""
from __future__ import annotations

import numpy as np

from .. import bounds as eqs
from ..model import ExactModel
from ..simplify import simplify
from . import adaptive, exact_adaptive, registry
from .adaptive import SimplifiedAdaptiveLaw
from .exact import ExactLaw
from .exact_adaptive import ExactAdaptiveLaw
from .gains import Gains
from .integral import IntegralLaw, widened
from .robust import SimplifiedLaw

# |q_e(0)| in rad: the initial error a law's E_q (Eqs. 41-43) is built for unless told otherwise, and the
# closed-loop checks' and the sweeps' initial error
INITIAL_ERROR = 0.2


def make_law(name: str, m: ExactModel, gains: Gains, trajectory, zeta: int | None = None, qe0: float = INITIAL_ERROR,
             qde0: float = 0.0, boundary_layer: float | None = None, workspace: bool = False, coriolis: str = "christoffel",
             threshold: float | None = None, rho: str = "state", per_coefficient: bool = False, dc1: str | None = None):
    """The law `name` (a registered one, `registry.names()`) for the model, with the simplified model and bounds
    the simplified laws need.

    simplified: Eq. 34 with the Eq. 10 bounds over the E_q of the initial errors (Eqs. 41-43);
    robust: the same with the Eq. 44 bounds over gains.payload_range (nominal estimates);
    adaptive: Eqs. 46/49 with the Eq. 44 bounds of a model re-estimated per payload.
    workspace=True simplifies over the joint-limit box instead, whose bounds hold at every
    position in it (no tracking-error set is needed). trajectory may then be None.
    threshold: prune the simplified model's terms below this fraction of peak torque
    (`generator.prune`, along the trajectory). rho: "state" for Eq. 34's braces, "constant"
    for their bound along the motion (`bounds.rho_bound`). per_coefficient: the paper's
    per-coefficient selection (each coefficient its own zeta functions). dc1: None (the gains' dc1), "k" (the
    paper's k I) or "alternative" (the form below Eq. 40, for arms whose light links a
    large k I would make fast). coriolis: the exact law's C, "christoffel" or "slotine-li".
    """
    if name not in registry.names():
        raise ValueError(f"law = {name!r}: expected one of {', '.join(registry.names())}")
    return registry.kind(name).make(m, gains, trajectory, zeta=zeta, qe0=qe0, qde0=qde0, boundary_layer=boundary_layer,
                                    workspace=workspace, coriolis=coriolis, threshold=threshold, rho=rho,
                                    per_coefficient=per_coefficient, dc1=dc1)


def integrated(law, gains: Gains):
    """`law` with the gains' integral action (`control.integral`) when they have one: every built-in law is made
    through this, so the shift is the gains' whatever builds the law (its E_q: `error_set_for`)."""
    return IntegralLaw(law) if gains.integral > 0 else law


def _make_exact(m, gains, trajectory, coriolis="christoffel", **_):
    return integrated(ExactLaw(m, gains, coriolis), gains)


def _make_exact_adaptive(m, gains, trajectory, **_):
    return integrated(ExactAdaptiveLaw(m, gains), gains)


def _make_simplified(name: str, m: ExactModel, gains: Gains, trajectory, zeta=None, qe0=INITIAL_ERROR, qde0=0.0,
                     boundary_layer=None, workspace=False, threshold=None, rho="state", per_coefficient=False, dc1=None, **_):
    """The simplified, robust and adaptive laws: the simplified (or pruned) model, its E_q and bounds, the law."""
    if threshold is not None and workspace:
        raise ValueError("make_law: pruning measures the terms along a trajectory; it has no workspace form")
    zeta = zeta if zeta is not None else (m.p if threshold is not None else default_zeta(m))
    q0 = None if workspace else trajectory.sample(0.0)[0]
    bl = boundary_layer if boundary_layer is not None else gains.boundary_layer
    where = {"workspace": True} if workspace else {"trajectory": trajectory}
    mo = None  # the motion (prune.motion) once made, for the constant rho too
    if threshold is not None:
        from ..prune import motion, prune, significance

        base = simplify(m, zeta, per_coefficient=per_coefficient, **where)
        mo = motion(m, trajectory)
        # which terms to keep is measured over the tube of the initial state errors (the adaptive
        # law's parameter term depends on the kept terms, so it comes after)
        errors = error_set_for("robust" if name == "adaptive" else name, m, gains, q0, qe0, qde0)
        sig = significance(m, base.K, mo, errors)
        if name == "adaptive":
            errors = error_set_for(name, m, gains, q0, qe0, qde0, s=prune(base, threshold, sig))
        s = prune(base, threshold, sig, errors)
    elif name == "adaptive":  # its estimates, hence its E_q, are those of the model simplified without E_q
        s = simplify(m, zeta, per_coefficient=per_coefficient, **where)
        errors = None if workspace else error_set_for(name, m, gains, q0, qe0, qde0, s=s)
    else:
        errors = None if workspace else error_set_for(name, m, gains, q0, qe0, qde0)
        s = simplify(m, zeta, per_coefficient=per_coefficient, **where)
        if name == "simplified":
            s = eqs.attach(s, errors=errors)
    b = law_bounds(name, s, gains, errors)
    rho_max = None
    if rho == "constant":
        if trajectory is None:
            raise ValueError("make_law: rho = 'constant' bounds the braces along a trajectory")
        from ..prune import motion

        mo = motion(m, trajectory) if mo is None else mo
        rho_max = eqs.rho_bound(b, gains.P12, m.robot.velocity_limits, mo.qd_hi, mo.qdd_hi, gains.integral,
                                None if errors is None else errors.radius)
    elif rho != "state":
        raise ValueError(f"make_law: rho = {rho!r}: expected 'state' or 'constant'")
    law = simplified_law(name, s, gains, b, bl, rho_max, dc1)
    law.errors = errors  # the E_q its bounds hold over (None: the workspace box), for what it covers
    return law


def with_gains(law, gains: Gains, trajectory, qe0: float = INITIAL_ERROR, qde0: float = 0.0,
               boundary_layer: float | None = None, dc1: str | None = None):
    """The robust or adaptive law `law`, as `make_law` built it along `trajectory` (not pruned, not over the workspace,
    rho "state", with these qe0, qde0), on new gains: its simplified model reused, its E_q (Eqs. 41-43) and bounds
    (Eq. 44) redone for the new gains.

    The simplification depends on the model, zeta and the trajectory, not on the gains, so this is what `make_law`
    would build on `gains`, without simplifying again (seconds on the six-joint arms; `control.design` builds its
    law twice). boundary_layer, dc1: as `make_law`'s (None: the new gains').
    """
    law = getattr(law, "inner", law)  # the law under its integral action, if any: the new gains say whether it has one
    name = law.name
    s = law.simplified
    if name not in ("robust", "adaptive") or "pruning" in s.bounds or law.rho_max is not None or law.errors is None:
        raise ValueError(f"with_gains: {name} law: expected a robust or adaptive law along a trajectory, not pruned, "
                         "rho 'state'")
    q0 = trajectory.sample(0.0)[0]
    # the same calls as _make_simplified's for these laws, on the same s (the robust law's E_q ignores s)
    errors = error_set_for(name, s.model, gains, q0, qe0, qde0, s=s if name == "adaptive" else None)
    new = simplified_law(name, s, gains, law_bounds(name, s, gains, errors), boundary_layer, None, dc1)
    new.errors = errors
    return new


def error_set_for(name: str, m: ExactModel, gains: Gains, q0: np.ndarray, qe0=INITIAL_ERROR, qde0=0.0, s=None,
                  theta0: np.ndarray | None = None) -> eqs.ErrorSet:
    """E_q (Eqs. 41-43) for the law `name` from the initial errors |q_e(0)| <= qe0, |qd_e(0)| <= qde0 at q_r(0) = q0 (n,).

    exact, simplified: the nominal plant. robust: V(0) over the payload set (the plant's D
    at every mass scale in gains.payload_range). adaptive, exact-adaptive: the same plus
    1/2 theta~^T P_theta theta~ (Eq. 48; Section 3.3's extra term in Eq. 41), theta~(0) =
    theta_hat(0) - theta over the payload set: s (the simplified model, adaptive) gives
    theta_hat(0) and theta; theta0 overrides the exact-adaptive law's nominal theta_hat(0).
    """
    if name not in registry.names():
        raise ValueError(f"law = {name!r}: expected one of {', '.join(registry.names())}")
    rule = registry.kind(name).error_set or _nominal_errors
    if gains.integral > 0:  # the law's own error e~ starts at e~'(0) = qd_e(0) + k_i q_e(0); q lies within L of it
        return widened(rule(m, gains, q0, qe0, np.abs(qde0) + gains.integral * np.abs(qe0), s=s, theta0=theta0),
                       gains.integral_limit)
    return rule(m, gains, q0, qe0, qde0, s=s, theta0=theta0)


def _nominal_errors(m, gains, q0, qe0, qde0, **_):
    return eqs.error_set(m, q0, qe0, qde0, gains.Pqq, gains.Omega)


def _payload_errors(m, gains, q0, qe0, qde0, **_):
    return eqs.error_set(m, q0, qe0, qde0, gains.Pqq, gains.Omega, payload=gains.payload_range)


def _parameter_errors(te, m, gains, q0, qe0, qde0):
    return eqs.error_set(m, q0, qe0, qde0, gains.Pqq, gains.Omega, payload=gains.payload_range, theta_errors=te,
                         Ptheta=gains.Ptheta(te.shape[1]))


def _adaptive_errors(m, gains, q0, qe0, qde0, s=None, **_):
    if s is None:
        raise ValueError("error_set_for: the adaptive law's parameter term needs its simplified model s")
    return _parameter_errors(adaptive.parameter_errors(s, *gains.payload_range), m, gains, q0, qe0, qde0)


def _exact_adaptive_errors(m, gains, q0, qe0, qde0, theta0=None, **_):
    hat = np.array(m.theta if theta0 is None else theta0, dtype=float)
    te = np.array([hat - exact_adaptive.true_parameters(m, c) for c in gains.payload_range])
    return _parameter_errors(te, m, gains, q0, qe0, qde0)


def law_error_set(law, q0: np.ndarray, qe0=INITIAL_ERROR, qde0=0.0) -> eqs.ErrorSet:
    """E_q for a built law (`error_set_for` with its own model, gains and initial estimates)."""
    s = getattr(law, "simplified", None)
    m = law.model if s is None else s.model
    theta0 = law.initial_state() if law.name == "exact-adaptive" else None
    return error_set_for(law.name, m, law.gains, q0, qe0, qde0, s=s, theta0=theta0)


def tube_note(law, trajectory, qe0=INITIAL_ERROR, qde0=0.0) -> str | None:
    """One line when the law's E_q (Eqs. 41-43) is too wide to mean what it should, else None:
    the tube q_r(t) + E_q past the joint limits, or Eq. 43 failing (its ratio, meant to be << 1, at 1 or more)."""
    if trajectory is None:
        return None
    errors = getattr(law, "errors", None) or law_error_set(law, trajectory.sample(0.0)[0], qe0, qde0)
    s = getattr(law, "simplified", None)
    m = law.model if s is None else s.model
    qr = trajectory.sample(np.linspace(0.0, float(trajectory.tf), 2001))[0]
    past = errors.beyond_limits(qr.min(axis=0), qr.max(axis=0), m.robot.position_limits)
    if not np.any(past > 0) and errors.margin < 1.0:
        return None
    where = ", ".join(f"{j + 1} by {past[j]:.3g} rad" for j in np.flatnonzero(past > 0))
    parts = [f"{law.name}: E_q (Eqs. 41-43) has V_max = {errors.V_max:.4g}"]
    if errors.V_theta > 0:
        parts.append(f" ({errors.V_theta:.4g} of it the parameter term 1/2 theta~^T P_theta theta~ over the payload set)")
    parts.append(f", |q_e,i| <= {errors.radius.max():.3g} rad, Eq. 43 ratio {errors.margin:.3g} (should be << 1)")
    if where:
        parts.append(f"; the tube q_r(t) + E_q leaves the joint limits (joint {where})")
    if s is None and errors.V_theta == 0:
        # an exact law has no model-error bounds to be loose: only Eq. 42's guarantee (the error stays in E_q) is
        parts.append("; the exact law uses no bounds over it, so this only widens its guarantee that q_e stays in E_q")
    else:
        parts.append("; the law's bounds are taken over that whole tube" + (": a smaller Ptheta (faster adaptation) shrinks the parameter term" if errors.V_theta > 0 else ""))
    return "".join(parts)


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
    return eqs.search_over(s, errors)(eqs.payload_scaled_K(s, 2.0) - s.model.K)


def simplified_law(name: str, s, gains: Gains, bounds: dict, boundary_layer: float | None = None, rho_max=None,
                   dc1: str | None = None):
    """The simplified law `name` ("simplified", "robust" or "adaptive") on s with the given bounds."""
    bl = boundary_layer if boundary_layer is not None else gains.boundary_layer
    if name == "simplified":
        law = SimplifiedLaw(s, gains, bounds=bounds, dc1=dc1, boundary_layer=bl, rho_max=rho_max)
    elif name == "robust":
        law = SimplifiedLaw(s, gains, bounds=bounds, dc1=dc1, boundary_layer=bl, name="robust", rho_max=rho_max)
    else:
        law = SimplifiedAdaptiveLaw(s, gains, bounds=bounds, dc1=dc1, boundary_layer=bl, rho_max=rho_max)
    return integrated(law, gains)


def default_zeta(m: ExactModel) -> int:
    """A middle zeta: half of the largest term count (2 for the paper's arm: d11 and four h's simplified)."""
    return max(1, max(np.count_nonzero(m.K, axis=1)) // 2)


# The paper's laws, in the order the command line lists them.
registry.register(registry.LawKind("exact", _make_exact, summary="Eq. 16, the exact model"))
registry.register(registry.LawKind("exact-adaptive", _make_exact_adaptive, _exact_adaptive_errors,
                                   summary="Eqs. 21/25, the exact model's parameters adapted"))
registry.register(registry.LawKind("simplified", lambda *a, **k: _make_simplified("simplified", *a, **k), simplified=True,
                                   summary="Eq. 34 with the Eq. 10 bounds"))
registry.register(registry.LawKind("robust", lambda *a, **k: _make_simplified("robust", *a, **k), _payload_errors,
                                   simplified=True, prunable=True, summary="Eq. 34 with the Eq. 44 bounds over the payload set"))
registry.register(registry.LawKind("adaptive", lambda *a, **k: _make_simplified("adaptive", *a, **k), _adaptive_errors,
                                   simplified=True, prunable=True, summary="Eqs. 46/49 on the simplified model"))
