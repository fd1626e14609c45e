"""`ControllerSpec`: one immutable description of a controller, its defaults in one place.

Everything `zetagen generate` is told (robot, trajectory or workspace, law, zeta or pruning, gains,
T_s, scalar type, trig and table forms, boundary layer, payload range, prefix) is a field here. A
spec validates itself at construction with the command line's one-line errors; `pipeline.build`
turns it into the C sources; report.json carries it whole (`as_dict`, with its `digest`), and
`verify` rebuilds from `ControllerSpec.from_report`. Field names are the command line's options.
"""
from __future__ import annotations

import hashlib
import json
import numbers
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from .. import cache
from ..control import registry
from ..control.factory import INITIAL_ERROR
from ..control.gains import INTEGRAL_LIMIT, Gains, check_period, make_gains
from ..emit import check_prefix, default_prefix
from ..errors import InputError
from ..lowering import TABLES
from ..drive import check_velocity_filter

SCALARS = ("double", "float", "q")
TRIGS = ("libm", "lut")
DC1 = ("k", "alternative")
RHO = ("state", "constant")
CORIOLIS = ("christoffel", "slotine-li")
FORMAT = 1  # of the spec in report.json


def _matrix(a) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(float(x) for x in row) for row in np.asarray(a, dtype=float))


def _ptheta(spec):
    """P_theta as given (a number, a diagonal, or rows), as nested tuples of floats."""
    a = np.asarray(spec, dtype=float)
    return float(a) if a.ndim == 0 else tuple(float(x) for x in a) if a.ndim == 1 else _matrix(a)


def _listed(v):
    return [_listed(x) for x in v] if isinstance(v, tuple) else v


def _tupled(v):
    return tuple(_tupled(x) for x in v) if isinstance(v, list) else v


_GAIN_FIELDS = ("W", "Pqq", "Omega", "Ptheta", "dt", "payload_range", "integral", "integral_limit")


def check_options(law: str, trajectory=None, workspace: bool = False, zeta=None, budget=None, max_ops=None,
                  per_coefficient: bool = False, threshold=None, rho: str = "state", coriolis=None, scalar: str = "double",
                  trig=None, tables: str = "auto", dc1: str | None = "k", prefix=None, boundary_layer=None,
                  initial_error: float = INITIAL_ERROR, reference: bool = False, velocity_filter=None,
                  source: str = "command line") -> None:
    """The one-line error of the first option of a spec that is bad alone or with the others (the gains are
    `make_gains`'), before any work: the checks a spec runs at construction, for the command line to run first."""
    src = source
    trig = trig if trig is not None else ("lut" if scalar == "q" else "libm")
    kind = registry.kind(law, src)
    pruned = budget is not None or max_ops is not None
    if pruned and not kind.prunable:
        prunable = [k for k in registry.names() if registry.kind(k).prunable]
        raise InputError(src, "--law", law, f"{' or '.join(prunable)} with --budget or --max-ops")
    if per_coefficient and not pruned:
        raise InputError(src, "--per-coefficient", "(given)", "--budget or --max-ops with it (the pruning's starting point)")
    if pruned and workspace:
        raise InputError(src, "--workspace", "(given)", "a trajectory with --budget or --max-ops (pruning measures along it)")
    if kind.simplified and zeta is None and not pruned:
        raise InputError(src, "--zeta", "(missing)", f"an integer in 1..p (the basis size: zetagen inspect) for the {law} law")
    if zeta is not None and not (isinstance(zeta, numbers.Integral) and not isinstance(zeta, bool) and zeta >= 1):
        raise InputError(src, "--zeta", zeta, "an integer >= 1")
    if budget is not None:
        parse_budget(budget, src)
    if max_ops is not None and not (isinstance(max_ops, numbers.Integral) and not isinstance(max_ops, bool) and max_ops >= 1):
        raise InputError(src, "--max-ops", max_ops, "a positive number of operations per step")
    if workspace and trajectory:
        raise InputError(src, "--trajectory", trajectory, "no trajectory with --workspace")
    if scalar not in SCALARS:
        raise InputError(src, "--scalar", scalar, "double, float or q (fixed point)")
    if trig not in TRIGS:
        raise InputError(src, "--trig", trig, "libm or lut")
    if scalar == "q" and trig == "libm":
        raise InputError(src, "--trig", "libm", "lut with --scalar q (fixed point has no libm)")
    if scalar == "q" and workspace:
        raise InputError(src, "--scalar", "q", "a trajectory with fixed point (its range analysis runs on it)")
    if tables not in TABLES:
        raise InputError(src, "--tables", tables, " or ".join(TABLES))
    if scalar == "q" and tables == "always":
        raise InputError(src, "--tables", "always", "auto or never with --scalar q (fixed point is straight-line)")
    if dc1 is not None and dc1 not in DC1:  # None: the gains' (a spec always holds one)
        raise InputError(src, "--dc1", dc1, "k (the paper's k I) or alternative (the form below Eq. 40)")
    if rho not in RHO:
        raise InputError(src, "rho", rho, "state or constant")
    if coriolis is not None and coriolis not in CORIOLIS:
        raise InputError(src, "coriolis", coriolis, "christoffel or slotine-li")
    if boundary_layer is not None and not (boundary_layer > 0 and np.isfinite(boundary_layer)):
        raise InputError(src, "--boundary-layer", boundary_layer, "a positive width (rad/s)")
    if not 0 <= initial_error < float("inf"):
        raise InputError(src, "--initial-error", initial_error, "a number >= 0 (rad)")
    if prefix is not None:
        check_prefix(prefix, src)
    if velocity_filter is not None:
        check_velocity_filter(velocity_filter, src)
        if scalar == "q":
            raise InputError(src, "--velocity-filter", velocity_filter, "off with --scalar q (the filter runs in double or "
                             "float; a fixed-point part passes qd to P_step)")
    if reference:
        from ..reference import check as reference_applies

        reference_applies(None if workspace else "the trajectory", scalar)


def parse_budget(text: str, source: str = "command line") -> tuple[str, float]:
    """"1%" -> ("relative", 0.01); "2.5Nm", "2.5N" or "2.5" -> ("absolute", 2.5)."""
    t = text.strip()
    kind, num = ("relative", t[:-1]) if t.endswith("%") else ("absolute", t.removesuffix("Nm").removesuffix("N"))
    try:
        value = float(num)
    except ValueError:
        value = float("nan")
    if not (value > 0 and np.isfinite(value)):
        raise InputError(source, "--budget", text, "a positive torque error: a percentage of each joint's peak "
                         "torque (1%) or N m (2.5Nm; N for prismatic joints)")
    return kind, value / 100 if kind == "relative" else value


@dataclass(frozen=True)
class ControllerSpec:
    """A controller, as `zetagen generate` is asked for it (field = option; None = the option's default).

    robot: a shipped robot's name or a robot file's absolute path, robot_digest the sha256 of its file;
    trajectory: a shipped trajectory's name or a file's absolute path (None with workspace); law: a
    registered law (`control.registry`); zeta: the simplified laws' basis size; budget / max_ops: pick the
    cheapest pruned controller (`app.front`), and threshold / rho the pick (the resolved spec records them);
    per_coefficient: the per-coefficient selection; coriolis: the exact law's C (None: the cheaper form);
    W, Pqq, Omega (n, n) and Ptheta: the gains (Eqs. 12, 16, 25), dt: T_s in s, boundary_layer: eps of
    Eq. 35's saturation (None: sign), payload_range: the last link's mass scales of Eq. 44; scalar: double,
    float or q; trig: libm or lut (None: lut for q); tables: auto, always or never; dc1: k or alternative;
    prefix: the C prefix (None: from the robot's name); reference: also the trajectory in C (`P_reference`);
    initial_error: |q_e(0)| in rad that E_q is built for; velocity_filter: also P_step_encoder, qd from the
    encoder's q by a first-order filter at this cutoff in Hz ("none": the raw difference; None: off, `sensing`).
    """

    robot: str
    law: str
    W: tuple
    Pqq: tuple
    Omega: tuple
    Ptheta: object = 1.0
    dt: float = 0.01
    boundary_layer: float | None = None
    payload_range: tuple[float, float] = (0.8, 1.2)
    trajectory: str | None = None
    workspace: bool = False
    zeta: int | None = None
    budget: str | None = None
    max_ops: int | None = None
    per_coefficient: bool = False
    threshold: float | None = None
    rho: str = "state"
    coriolis: str | None = None
    scalar: str = "double"
    trig: str | None = None
    tables: str = "auto"
    dc1: str = "k"
    prefix: str | None = None
    reference: bool = False
    robot_digest: str = ""
    initial_error: float = INITIAL_ERROR
    velocity_filter: float | str | None = None
    integral: float = 0.0  # 1/s, k_i (`control.integral`); 0: none
    integral_limit: float = INTEGRAL_LIMIT  # rad
    source: str = field(default="command line", compare=False)  # where it came from, for its errors; not what it describes

    def __post_init__(self) -> None:
        if self.trig is None:
            object.__setattr__(self, "trig", "lut" if self.scalar == "q" else "libm")
        object.__setattr__(self, "velocity_filter", check_velocity_filter(self.velocity_filter, self.source))
        for name in ("zeta", "max_ops"):  # numpy's integers too, held as int (the spec goes to JSON)
            v = getattr(self, name)
            if isinstance(v, numbers.Integral) and not isinstance(v, bool):
                object.__setattr__(self, name, int(v))
        check_options(**{f.name: getattr(self, f.name) for f in fields(self) if f.name not in _GAIN_FIELDS + ("robot", "robot_digest")})
        lo, hi = self.payload_range
        if not 0 < lo <= 1 <= hi < float("inf"):
            raise InputError(self.source, "--payload-range", list(self.payload_range), "LO HI with 0 < LO <= 1 <= HI")
        check_period(self.dt, self.source, "--dt")

    @classmethod
    def create(cls, robot, law: str, gains: Gains, trajectory=None, **options) -> "ControllerSpec":
        """The spec of `law` for a robot (a Robot, or its shipped name or file) and a trajectory (a Trajectory or its
        name or file; None over the workspace), with the gains' W, P_qq, Omega, P_theta, T_s, boundary layer and
        payload range, and the other fields from `options`. A file is recorded by its absolute path."""
        from ..robot import load_robot

        r = robot if hasattr(robot, "digest") else load_robot(robot)
        where = lambda thing: thing.name if thing.source.endswith("(shipped)") else str(Path(thing.source).resolve())  # noqa: E731
        if r is robot and cache.key(r) != cache.key(load_robot(where(r))):
            # a spec names its robot by file; one changed in memory (dataclasses.replace) is not what the file says
            raise ValueError(f"ControllerSpec.create: robot {r.name} differs from its file {r.source} (changed in memory)")
        if trajectory is None and not options.get("workspace"):
            if not r.source.endswith("(shipped)"):
                raise InputError(options.get("source", "command line"), "--trajectory", "(missing)",
                                 "a trajectory file for a robot that is not shipped")
            from ..trajectory import default_trajectory

            trajectory = default_trajectory(r.name)
        elif trajectory is not None and not isinstance(trajectory, str):
            trajectory = where(trajectory)
        elif trajectory is not None and not trajectory.endswith("(shipped)") and Path(trajectory).suffix:
            trajectory = str(Path(trajectory).resolve())
        g = {"W": _matrix(gains.W), "Pqq": _matrix(gains.Pqq), "Omega": _matrix(gains.Omega), "Ptheta": _ptheta(gains.ptheta_spec),
             "dt": float(gains.dt), "boundary_layer": gains.boundary_layer, "payload_range": tuple(float(x) for x in gains.payload_range),
             "dc1": gains.dc1, "integral": float(gains.integral), "integral_limit": float(gains.integral_limit)}
        g.update({k: v for k, v in options.items() if k in g and v is not None})
        rest = {k: v for k, v in options.items() if k not in g}
        if rest.get("prefix") is None:
            rest["prefix"] = default_prefix(r.name)
        return cls(robot=where(r), law=law, trajectory=trajectory, robot_digest=r.digest, **g, **rest)

    @property
    def pruned(self) -> bool:
        """Picked from the pruned controllers' front (--budget or --max-ops)."""
        return self.budget is not None or self.max_ops is not None

    def gains(self, n: int) -> Gains:
        """The validated gains of the spec for an n-joint arm."""
        return make_gains(n, _listed(self.W), _listed(self.Pqq), _listed(self.Omega), _listed(self.Ptheta), self.dt,
                          self.boundary_layer, self.payload_range, self.source, self.dc1, self.integral, self.integral_limit)

    def as_dict(self) -> dict:
        """The spec as JSON-ready values (what report.json's "spec" holds); `source` is left out."""
        d = {k: _listed(v) for k, v in asdict(self).items() if k != "source"}
        if d["velocity_filter"] is None:  # off: the spec (and report.json) of a controller without it stays what it was
            del d["velocity_filter"]
        if not d["integral"]:  # none: the spec (and report.json, the memo keys) of the paper's laws stays what it was
            del d["integral"], d["integral_limit"]
        return {"format": FORMAT, **d}

    @property
    def digest(self) -> str:
        """sha256 of `as_dict`: two specs with the same digest describe the same controller."""
        return hashlib.sha256(json.dumps(self.as_dict(), sort_keys=True).encode()).hexdigest()

    def resolved(self, **picked) -> "ControllerSpec":
        """The spec with what the pipeline decided (the pick's threshold, rho and zeta; the exact law's C)."""
        return replace(self, **picked)

    def law_key(self) -> str:
        """What the law depends on (not the C's scalar type, trig and table forms or prefix): the law stage's memo key."""
        skip = {"scalar", "trig", "tables", "prefix", "source", "budget", "max_ops", "reference", "velocity_filter"}
        return json.dumps({k: v for k, v in self.as_dict().items() if k not in skip}, sort_keys=True)

    @classmethod
    def from_dict(cls, d: dict, source: str = "report.json") -> "ControllerSpec":
        names = {f.name for f in fields(cls)} - {"source"}
        if d.get("format") != FORMAT or not set(d) - {"format"} <= names:
            raise InputError(source, "spec", d.get("format"), f"a spec of format {FORMAT} (generate again with this zetagen)")
        return cls(**{k: _tupled(v) for k, v in d.items() if k != "format"}, source=source)

    @classmethod
    def from_report(cls, report: dict, source: str = "report.json") -> "ControllerSpec":
        """The spec report.json was generated from: its "spec", or for a report written before specs were recorded,
        the same read from its other fields."""
        if "spec" in report:
            return cls.from_dict(report["spec"], source)
        gd, pruning = report["gains"], report.get("pruning") or {}
        return cls(robot=report.get("robot_file") or report["robot"], law=report["law"], W=_tupled(gd["W"]),
                   Pqq=_tupled(gd["Pqq"]), Omega=_tupled(gd["Omega"]), Ptheta=_tupled(gd["Ptheta"]), dt=report["dt"],
                   boundary_layer=gd["boundary_layer"], payload_range=tuple(gd["payload_range"]),
                   trajectory=report["trajectory"], workspace=report.get("domain") == "workspace",
                   zeta=report["zeta"] if report["law"] not in ("exact", "exact-adaptive") else None,
                   threshold=pruning.get("threshold"), rho=pruning.get("rho", "state"),
                   per_coefficient=pruning.get("per_coefficient", False),
                   coriolis=("slotine-li" if report["form"] == "slotine-li" else "christoffel") if report["law"] == "exact" else None,
                   scalar=report["scalar"], trig=report.get("trig", "libm"), tables=report.get("tables", "auto"),
                   dc1=report.get("dc1") or "k", prefix=report["prefix"], reference=bool(report.get("reference")), source=source)
