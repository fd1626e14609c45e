"""The one pipeline: a `ControllerSpec` to its model, simplification or pruning, law, IR and printed sources.

`build(spec)` runs every stage; `stages(spec)` stops at the law (what a closed loop needs). Each stage is a
function of the spec and of the content of the files it names (the robot's and the trajectory's, by digest),
and the two costly ones are memoised in the process by that: the pruned controllers' front (all of
`--budget`'s and `--max-ops`' candidates, shared by every pick and scalar type of the same motion) and the
law (shared by the C forms of one law). A rebuild for `verify` (fresh=True) builds the model from the robot
file, never from the cache, and shares no memo entry with a build that read the cache.
"""
from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from .. import cache
from ..control.factory import make_law
from ..control.gains import Gains
from ..emit import Generated, exact_ops, render
from ..errors import InputError
from ..lowering import Built, cheapest_exact
from ..model import ExactModel, exact_model
from ..robot import load_robot
from ..trajectory import load_trajectory
from .spec import ControllerSpec, parse_budget

MEMO = 16  # entries per memoised stage (0 turns the memos off)
_MODELS: OrderedDict = OrderedDict()
_FRONTS: OrderedDict = OrderedDict()
_LAWS: OrderedDict = OrderedDict()


@dataclass(frozen=True)
class Stages:
    """A spec's stages up to the law: the spec as resolved (the pick's threshold, rho and zeta; the exact law's C),
    the model, the trajectory (None over the workspace), the gains, the law, the lowered step when the stage
    lowered it already (the exact law's cheapest form), and how a pruned controller was picked (for report.json)."""

    spec: ControllerSpec
    model: ExactModel
    trajectory: object | None
    gains: Gains
    law: object
    built: Built | None
    selection: dict | None


@dataclass(frozen=True)
class Build(Stages):
    """`Stages` and the printed sources (`emit.Generated`: the files, report.json's content and the IR)."""

    generated: Generated | None = None


def clear() -> None:
    """Empty the stages' memos (a caller that counts the work, or frees the memory)."""
    _MODELS.clear()
    _FRONTS.clear()
    _LAWS.clear()


def _memo(table: OrderedDict, key, make, size: int | None = None):
    """table[key], made by make() the first time; the table keeps the `size` (default MEMO) most recent entries."""
    size = MEMO if size is None else min(size, MEMO)  # models are the largest entries (the Panda's: hundreds of MiB)
    if key in table:
        table.move_to_end(key)
        return table[key]
    value = make()
    if size > 0:
        table[key] = value
        while len(table) > size:
            table.popitem(last=False)
    return value


def model_of(robot, fresh: bool = False) -> ExactModel:
    """The exact model of a robot (a shipped name, a file, or a Robot; fresh: built from the file, not read from the disk
    cache), memoised in the process by the robot's content (`cache.key`): the stages, the command line and `verify`'s
    checks of one process build it once (a model holds no mutable state; the disk cache is read once per process)."""
    r = robot if hasattr(robot, "digest") else load_robot(robot)
    return _memo(_MODELS, (cache.key(r), fresh), lambda: exact_model(r, use_cache=not fresh), size=4)


def model(spec: ControllerSpec, fresh: bool = False) -> ExactModel:
    """The exact model of the spec's robot (`model_of`), with zeta checked against p."""
    m = model_of(spec.robot, fresh)
    if spec.zeta is not None and not 1 <= spec.zeta <= m.p:
        raise InputError(spec.source, "--zeta", spec.zeta, f"an integer in 1..{m.p} (p for {m.robot.name})")
    return m


def trajectory(spec: ControllerSpec, m: ExactModel):
    return None if spec.trajectory is None else load_trajectory(spec.trajectory, m.robot)


def pick(spec: ControllerSpec, m: ExactModel, traj, g: Gains, say=None) -> tuple[ControllerSpec, dict]:
    """The cheapest pruned controller within spec.budget (and spec.max_ops): the spec resolved to it, and how it was
    picked (its place on the front of operations against certified bound)."""
    from .front import candidates, front, pick as best

    kind_value = parse_budget(spec.budget, spec.source) if spec.budget is not None else None
    if say:
        say(f"pruning {m.robot.name} along {traj.name}: counting every candidate ...")
    key = (spec.law_key(), m.robot.digest, traj.digest)
    mo, cands = _memo(_FRONTS, key, lambda: candidates(m, traj, g, spec.law, spec.zeta, spec.initial_error,
                                                        boundary_layer=g.boundary_layer, per_coefficient=spec.per_coefficient))
    budget = None
    if kind_value is not None:
        kind, value = kind_value
        budget = value * mo.peak if kind == "relative" else np.full(m.n, value)
    try:
        c = best(cands, mo.peak, budget, spec.max_ops)
    except ValueError as e:
        field, value = ("--budget", spec.budget) if spec.budget is not None else ("--max-ops", spec.max_ops)
        raise InputError(spec.source, field, value, str(e)) from None
    fr = front(cands)
    place = next((k for k, f in enumerate(fr) if f is c), None)
    where = (f"point {place + 1} of {len(fr)} on the front of operations against certified bound" if place is not None
             else "not on the front (a cheaper point has a bound as small)")
    if say:
        say(f"picked {c.describe()}; {where}")
    selection = {"budget": spec.budget, "max_ops": spec.max_ops, "threshold": c.threshold, "rho": c.rho,
                 "torque_bound": c.torque_bound.tolist(), "peak_torque": mo.peak.tolist(), "relative_bound": c.relative_bound,
                 "front_position": None if place is None else place + 1, "front_size": len(fr),
                 "front": [{"ops": f.ops["total"], "relative_bound": f.relative_bound, "threshold": f.threshold, "rho": f.rho} for f in fr]}
    return spec.resolved(zeta=c.zeta, threshold=c.threshold, rho=c.rho), selection


def _law(spec: ControllerSpec, m: ExactModel, traj, g: Gains) -> tuple[object, Built | None]:
    if spec.law == "exact" and spec.coriolis is None:  # the cheaper of its two C forms, as lowered
        return cheapest_exact(m, g, "never" if spec.scalar == "q" else spec.tables)
    # A pruned law is made from the pick's threshold and rho by the call a rebuild makes, not taken from the
    # front: the front's bounds come from searches batched across its thresholds, whose BLAS products round
    # by the batch's shape, so the front's law can sit an ulp from a rebuild's and "regenerate" would differ.
    law = make_law(spec.law, m, g, traj, spec.zeta, spec.initial_error, boundary_layer=g.boundary_layer,
                   workspace=spec.workspace, coriolis=spec.coriolis or "christoffel", threshold=spec.threshold, rho=spec.rho,
                   per_coefficient=spec.per_coefficient, dc1=spec.dc1)
    return law, None


def stages(spec: ControllerSpec, fresh: bool = False, selection: dict | None = None, say=None) -> Stages:
    """The spec's stages up to the law. selection: how a resolved pruned spec was picked (report.json's), kept."""
    m = model(spec, fresh)
    traj = trajectory(spec, m)
    g = spec.gains(m.n)
    if spec.pruned and spec.threshold is None:
        spec, selection = pick(spec, m, traj, g, say)
    forms = (spec.tables if spec.scalar != "q" else "never") if spec.law == "exact" and spec.coriolis is None else None
    key = (spec.law_key(), forms, m.robot.digest, None if traj is None else traj.digest, fresh)
    law, built = _memo(_LAWS, key, lambda: _law(spec, m, traj, g))
    if spec.law == "exact" and spec.coriolis is None:
        spec = spec.resolved(coriolis=law.coriolis)
    return Stages(spec, m, traj, g, law, built, selection)


def build(spec: ControllerSpec, fresh: bool = False, ops_exact: dict | None = None, selection: dict | None = None,
          say=None) -> Build:
    """Every stage: the spec's controller printed (nothing is written; `emit.write` writes it).

    ops_exact: the exact law's counts with the same gains (report.json's "ops_exact") when known: they are a
    function of the spec, and lowering the exact law again costs seconds on the six- and seven-joint arms."""
    st = stages(spec, fresh, selection, say)
    s = st.spec
    record = {"spec": s.as_dict(), "spec_digest": s.digest}
    if s.law == "exact":
        gen = render(st.law, s.law, s.scalar, s.prefix, st.trajectory, ops_exact, built=st.built, trig=s.trig,
                     tables=s.tables, reference=s.reference, record=record, velocity_filter=s.velocity_filter)
    else:
        gen = render(st.law, s.law, s.scalar, s.prefix, st.trajectory, ops_exact if ops_exact is not None else exact_ops(st.law),
                     selection=st.selection, trig=s.trig, tables=s.tables, reference=s.reference, record=record,
                     velocity_filter=s.velocity_filter)
    return Build(*(getattr(st, f) for f in Stages.__dataclass_fields__), generated=gen)

