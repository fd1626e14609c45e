"""Robot description: the TOML file format, its validation, and the immutable `Robot`.

Every joint is held internally as a constant placement and an axis, whatever
the file used (standard DH, modified DH, or xyz + rpy + axis), so that other
importers (URDF) only have to produce the same structure:

    B_i = B_{i-1} . placement_i . Motion(axis_i, q_i)

where B_i is the body frame of link i.  The file gives a link's inertial
parameters in the link's own frame F_i (for standard DH: the DH frame i at
the distal end of the link); ``link_frame_i`` is F_i expressed in B_i.

Inertial parameters are kept as the pseudo-inertia matrix of the Lagrange-Euler
formulation (the paper's Table 1):

    J = [[Sigma, h], [h^T, m]],  Sigma = int r r^T dm,  h = int r dm = m c,

which transforms exactly under a constant frame change (J_B = T J_F T^T).
"""
from __future__ import annotations

import hashlib
import math
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from . import geometry, validate
from .errors import InputError

__all__ = ["Joint", "Body", "Robot", "load_robot", "shipped_robots"]

JOINT_TYPES = ("revolute", "prismatic")
# Read at most this many joints: the friction matrix is checked as n x n (eigenvalues, O(n^3)); the exact
# model's memory estimate (generator.limits, $ZETAGEN_MAX_MEMORY) refuses arms far smaller than this.
MAX_JOINTS = 100
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
# m: the largest offset or centre of mass a link may have (concrete-pump booms and cranes reach tens of metres); a
# larger one is a unit error, or no arm, and squared by the inertia (m a^2) it overflows or swamps every other term
LENGTH_LIMIT = 1e3
POSITION_LIMIT = 1e3  # m for a prismatic joint (as LENGTH_LIMIT), rad for a revolute one (159 turns)


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class Body:
    """Inertial parameters of a rigid body as a 4x4 pseudo-inertia matrix J (SI units)."""

    pseudo: np.ndarray  # (4, 4)

    @property
    def mass(self) -> float:
        return float(self.pseudo[3, 3])

    @property
    def first_moment(self) -> np.ndarray:
        """(3,) int r dm = m c, kg m."""
        return self.pseudo[:3, 3].copy()

    @property
    def second_moment(self) -> np.ndarray:
        """(3, 3) int r r^T dm about the frame origin, kg m^2."""
        return self.pseudo[:3, :3].copy()

    @property
    def inertia_origin(self) -> np.ndarray:
        """(3, 3) rotational inertia tensor about the frame origin, kg m^2."""
        s = self.pseudo[:3, :3]
        return np.trace(s) * np.eye(3) - s

    def transformed(self, t: np.ndarray) -> "Body":
        """The same body described in a frame A, given t = (this frame expressed in A)."""
        return Body(_frozen(t @ self.pseudo @ t.T))

    def __add__(self, other: "Body") -> "Body":
        return Body(_frozen(self.pseudo + other.pseudo))

    def parameters(self) -> np.ndarray:
        """(10,) [m, mx, my, mz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz], inertia about the origin.

        Same order as Pinocchio's dynamic parameters.
        """
        i = self.inertia_origin
        h = self.pseudo[:3, 3]
        return np.array([self.mass, h[0], h[1], h[2], i[0, 0], i[0, 1], i[1, 1], i[0, 2], i[1, 2], i[2, 2]])


@dataclass(frozen=True)
class Joint:
    """One joint: a constant placement in the previous body frame, then motion along/about an axis."""

    name: str
    kind: str  # "revolute" | "prismatic"
    placement: np.ndarray  # (4, 4) joint frame in the previous body frame
    axis: np.ndarray  # (3,) unit vector in the joint frame
    position_limits: tuple[float, float]  # rad or m
    velocity_limit: float  # rad/s or m/s
    acceleration_limit: float  # rad/s^2 or m/s^2
    armature: float  # reflected rotor inertia J_m G^2 (kg m^2 or kg), added to D_ii
    effort_limit: float | None = None  # N m (N for prismatic) the drive can give, `limits.effort`; None: unlimited


@dataclass(frozen=True)
class Robot:
    """A validated serial arm. Immutable; build models from it, never modify it."""

    name: str
    description: str
    source: str  # where it was read from (shown in error messages)
    joints: tuple[Joint, ...]
    links: tuple[Body, ...]  # inertia of link i in its body frame B_i (payload not included)
    link_frames: tuple[np.ndarray, ...]  # (4, 4) F_i in B_i, the frame the file used for link i
    payload: Body | None  # on the last link, in its body frame B_n
    gravity: np.ndarray  # (3,) m/s^2 in the base frame
    viscous_friction: np.ndarray  # (n, n) B, N m s/rad (or N s/m)
    digest: str  # sha256 of the file's bytes

    @property
    def n(self) -> int:
        return len(self.joints)

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def revolute(self) -> np.ndarray:
        """(n,) bool, True for revolute joints."""
        return np.array([j.kind == "revolute" for j in self.joints])

    @property
    def position_limits(self) -> np.ndarray:
        """(n, 2) lower and upper joint limits."""
        return np.array([j.position_limits for j in self.joints])

    @property
    def velocity_limits(self) -> np.ndarray:
        return np.array([j.velocity_limit for j in self.joints])

    @property
    def acceleration_limits(self) -> np.ndarray:
        return np.array([j.acceleration_limit for j in self.joints])

    @property
    def armature(self) -> np.ndarray:
        return np.array([j.armature for j in self.joints])

    @property
    def effort_limits(self) -> np.ndarray:
        """(n,) each joint's torque (N m) or force (N) limit, `limits.effort`; inf where the file gives none."""
        return np.array([np.inf if j.effort_limit is None else j.effort_limit for j in self.joints])

    def bodies(self, payload_scale: float = 1.0) -> list[Body]:
        """Inertia of each link in its body frame, payload (scaled by `payload_scale`) included."""
        out = list(self.links)
        if self.payload is not None:
            out[-1] = out[-1] + Body(_frozen(self.payload.pseudo * payload_scale))
        return out


# --------------------------------------------------------------------------- loading


def shipped_robots() -> list[str]:
    """Names of the robots shipped with zetagen."""
    return sorted(p.name[:-5] for p in resources.files("generator.robots").iterdir() if p.name.endswith(".toml"))


def load_robot(name_or_path: str | Path, base: str | None = None, tip: str | None = None, **urdf) -> Robot:
    """Load a shipped robot by name (see `shipped_robots()`), a robot TOML file, or a URDF file by path.

    For a URDF (`.urdf`), the serial chain from link `base` (default: the root) to link
    `tip` (default: the only leaf) is imported (`generator.urdf`); `urdf` takes its
    `armature` and `acceleration` options. Raises `InputError` (one line: file, field,
    value, expected) on any bad input.
    """
    text = str(name_or_path)
    if text.lower().endswith(".urdf"):
        from .urdf import urdf_to_toml

        toml = urdf_to_toml(text, base, tip, **urdf)
        return parse_robot(toml.encode(), f"{text} (URDF, {base or 'root'} to {tip or 'leaf'})")
    if text in shipped_robots():
        res = resources.files("generator.robots") / f"{text}.toml"
        return parse_robot(res.read_bytes(), f"{text}.toml (shipped)")
    path = Path(text)
    if not path.is_file():
        names = ", ".join(shipped_robots())
        if path.is_dir():
            why = "a robot .toml file (this is a folder)"
        elif path.suffix or len(path.parts) > 1:  # meant as a path: say so first, the shipped names after
            why = f"an existing robot .toml file (no such file: {text}) or a shipped name ({names})"
        else:
            why = f"a shipped name ({names}) or a robot .toml file (no such shipped robot or file: {text})"
        raise InputError(text, "robot", text, why)
    return parse_robot(validate.read_bytes(path, str(path), "robot file"), str(path))


def parse_robot(data: bytes, source: str) -> Robot:
    """Parse and validate the bytes of a robot TOML file (`source` names it in errors)."""
    doc = validate.load_toml(data, source)
    return _Parser(source).robot(doc, hashlib.sha256(data).hexdigest())


class _Parser:
    def __init__(self, source: str) -> None:
        self.src = source
        self.deg = False

    # ---- small typed readers; each names the field it reads
    def err(self, field: str, value: Any, expected: str) -> InputError:
        return InputError(self.src, field, value, expected)

    def table(self, doc: dict, field: str, allowed: set[str], required: set[str]) -> None:
        if not isinstance(doc, dict):
            raise self.err(field, doc, "a table")
        for key in doc:
            if key not in allowed:
                raise self.err(f"{field}.{key}" if field else key, doc[key], f"no such field; allowed: {', '.join(sorted(allowed))}")
        for key in sorted(required):
            if key not in doc:
                raise self.err(f"{field}.{key}" if field else key, "(missing)", "this required field")

    def number(self, value: Any, field: str) -> float:
        return validate.number(self.src, value, field)

    def vector(self, value: Any, field: str, size: int) -> np.ndarray:
        if not isinstance(value, list) or len(value) != size:
            raise self.err(field, value, f"a list of {size} numbers")
        return np.array([self.number(v, f"{field}[{k}]") for k, v in enumerate(value)])

    def matrix(self, value: Any, field: str, size: int) -> np.ndarray:
        """A (size, size) matrix: a list of `size` numbers (the diagonal) or `size` rows."""
        if isinstance(value, list) and len(value) == size and all(not isinstance(v, list) for v in value):
            return np.diag(self.vector(value, field, size))
        if not isinstance(value, list) or len(value) != size or not all(isinstance(r, list) for r in value):
            raise self.err(field, value, f"a list of {size} numbers (the diagonal) or {size} rows of {size} numbers")
        return np.array([self.vector(r, f"{field}[{k}]", size) for k, r in enumerate(value)])

    def length(self, value: Any, field: str) -> float:
        x = self.number(value, field)
        if abs(x) > LENGTH_LIMIT:
            raise self.err(field, value, f"a length in m within +-{LENGTH_LIMIT:g} (a physically meaningful link)")
        return x

    def lengths(self, value: Any, field: str, size: int) -> np.ndarray:
        return np.array([self.length(v, f"{field}[{k}]") for k, v in enumerate(self.vector(value, field, size))])

    def angle(self, value: Any, field: str) -> float:
        x = self.number(value, field)
        return math.radians(x) if self.deg else x

    # ---- the document
    def robot(self, doc: dict, digest: str) -> Robot:
        top = {"name", "description", "angle_unit", "gravity", "viscous_friction", "joints", "payload"}
        self.table(doc, "", top, {"name", "gravity", "viscous_friction", "joints"})
        name = doc["name"]
        if not isinstance(name, str) or not _NAME.fullmatch(name):
            raise self.err("name", name, "an identifier (letters, digits, _; not starting with a digit), used as the C prefix")
        description = doc.get("description", "")
        if not isinstance(description, str):
            raise self.err("description", description, "a string")
        unit = doc.get("angle_unit", "rad")
        if unit not in ("rad", "deg"):
            raise self.err("angle_unit", unit, '"rad" or "deg"')
        self.deg = unit == "deg"
        gravity = self.vector(doc["gravity"], "gravity", 3)

        joints_doc = doc["joints"]
        if not isinstance(joints_doc, list) or not joints_doc or not all(isinstance(j, dict) for j in joints_doc):
            raise self.err("joints", joints_doc, "one or more [[joints]] tables")
        if len(joints_doc) > MAX_JOINTS:
            raise self.err("joints", f"{len(joints_doc)} joints", f"at most {MAX_JOINTS} joints (the exact model of far fewer "
                           f"already exceeds any memory: see zetagen's docs/cli.md, input checks and limits)")
        joints, links, frames = [], [], []
        seen: dict[str, int] = {}
        prev_frame = np.eye(4)  # F_{i-1} in B_{i-1}; the base frame for i = 1
        for i, jd in enumerate(joints_doc, start=1):
            with np.errstate(all="ignore"):  # an overflow is reported by self.finite below, not as a warning
                joint, body, frame = self.joint(jd, f"joints[{i}]", prev_frame)
            if joint.name in seen:
                raise self.err(f"joints[{i}].name", joint.name, f"a name not already used by joints[{seen[joint.name]}]")
            seen[joint.name] = i
            joints.append(joint)
            links.append(body)
            frames.append(_frozen(frame))
            prev_frame = frame
        n = len(joints)
        friction = self.matrix(doc["viscous_friction"], "viscous_friction", n)
        if not np.allclose(friction, friction.T, rtol=0, atol=1e-12 * max(1.0, np.abs(friction).max())):
            raise self.err("viscous_friction", friction.tolist(), "a symmetric matrix")
        if np.linalg.eigvalsh(friction).min() < -1e-12 * max(1.0, np.abs(friction).max()):
            raise self.err("viscous_friction", friction.tolist(), "a positive semidefinite matrix (friction dissipates energy)")

        payload = None
        if "payload" in doc:
            with np.errstate(all="ignore"):
                payload = self.payload(doc["payload"], "payload").transformed(frames[-1])
        self.finite(joints, links, payload)
        return Robot(
            name=name,
            description=description,
            source=self.src,
            joints=tuple(joints),
            links=tuple(links),
            link_frames=tuple(frames),
            payload=payload,
            gravity=_frozen(gravity),
            viscous_friction=_frozen(friction),
            digest=digest,
        )

    def finite(self, joints: list[Joint], links: list[Body], payload: Body | None) -> None:
        """Finite numbers can give an infinite product (m c c^T with c = 1e200, a 1e300 m placement rotated):
        whatever the file's ranges, every placement and pseudo-inertia must be a finite double."""
        for i, (j, b) in enumerate(zip(joints, links), start=1):
            if not np.all(np.isfinite(j.placement)):
                raise self.err(f"joints[{i}]", "(placement overflows)", "a placement whose entries are finite doubles")
            if not np.all(np.isfinite(b.pseudo)):
                raise self.err(f"joints[{i}].link", "(inertia overflows)", "mass, centre of mass and inertia whose pseudo-inertia is finite")
        if payload is not None and not np.all(np.isfinite(payload.pseudo)):
            raise self.err("payload", "(inertia overflows)", "mass, centre of mass and inertia whose pseudo-inertia is finite")

    def joint(self, jd: dict, f: str, prev_frame: np.ndarray) -> tuple[Joint, Body, np.ndarray]:
        allowed = {"name", "type", "dh", "mdh", "origin", "axis", "limits", "armature", "link"}
        self.table(jd, f, allowed, {"name", "type", "limits", "link"})
        name = jd["name"]
        if not isinstance(name, str) or not _NAME.fullmatch(name):
            raise self.err(f"{f}.name", name, "an identifier (letters, digits, _)")
        kind = jd["type"]
        if kind not in JOINT_TYPES:
            raise self.err(f"{f}.type", kind, '"revolute" or "prismatic"')
        forms = [k for k in ("dh", "mdh", "origin") if k in jd]
        if len(forms) != 1:
            raise self.err(f, forms, "exactly one of dh, mdh or origin (+ axis)")
        form = forms[0]
        if form != "origin" and "axis" in jd:
            raise self.err(f"{f}.axis", jd["axis"], f"no axis with {form} (the DH joint axis is z)")
        z = np.array([0.0, 0.0, 1.0])
        if form in ("dh", "mdh"):
            d = jd[form]
            self.table(d, f"{f}.{form}", {"a", "alpha", "d", "theta"}, {"a", "alpha", "d", "theta"})
            a = self.length(d["a"], f"{f}.{form}.a")
            alpha = self.angle(d["alpha"], f"{f}.{form}.alpha")
            dd = self.length(d["d"], f"{f}.{form}.d")
            theta = self.angle(d["theta"], f"{f}.{form}.theta")
            axis = z
            if form == "dh":
                # Rz(q + theta) Tz(d) Tx(a) Rx(alpha), or Rz(theta) Tz(q + d) Tx(a) Rx(alpha):
                # the motion comes first, the rest is the constant frame of the link.
                if kind == "revolute":
                    pre, after = np.eye(4), geometry.dh_standard(a, alpha, dd, theta)
                else:
                    pre, after = geometry.transform(geometry.rot_z(theta)), geometry.dh_standard(a, alpha, dd, 0.0)
            else:
                pre, after = geometry.dh_modified(a, alpha, dd, theta), np.eye(4)
        else:
            o = jd["origin"]
            self.table(o, f"{f}.origin", {"xyz", "rpy"}, {"xyz", "rpy"})
            xyz = self.lengths(o["xyz"], f"{f}.origin.xyz", 3)
            r = self.vector(o["rpy"], f"{f}.origin.rpy", 3)
            if self.deg:
                r = np.radians(r)
            if "axis" not in jd:
                raise self.err(f"{f}.axis", "(missing)", "a joint axis [x, y, z] with origin")
            axis = self.vector(jd["axis"], f"{f}.axis", 3)
            big = np.abs(axis).max()
            unit = axis / big if big > 0 else axis  # scaled first: |[1e300, 1e300, 0]| overflows to inf, giving a zero axis
            norm = big * np.linalg.norm(unit)
            if not norm >= 1e-9:
                raise self.err(f"{f}.axis", axis.tolist(), "a nonzero vector")
            axis = geometry.unit_axis(axis)
            pre, after = geometry.placement(xyz, *r), np.eye(4)

        lim = jd["limits"]
        self.table(lim, f"{f}.limits", {"position", "velocity", "acceleration", "effort"}, {"position", "velocity", "acceleration"})
        effort = None
        if "effort" in lim:
            effort = self.number(lim["effort"], f"{f}.limits.effort")
            if not effort > 0:
                raise self.err(f"{f}.limits.effort", lim["effort"], "a positive torque (N m) or force (N) limit")
        pos = self.vector(lim["position"], f"{f}.limits.position", 2)
        if np.abs(pos).max() > POSITION_LIMIT:  # the box searches and the basis's monomials take q over the limits
            unit = "m" if kind == "prismatic" else ("deg" if self.deg else "rad")
            bound = POSITION_LIMIT if kind == "prismatic" or not self.deg else math.degrees(POSITION_LIMIT)
            raise self.err(f"{f}.limits.position", lim["position"], f"limits within +-{bound:g} {unit}")
        vel = self.number(lim["velocity"], f"{f}.limits.velocity")
        acc = self.number(lim["acceleration"], f"{f}.limits.acceleration")
        if kind == "revolute" and self.deg:
            pos, vel, acc = np.radians(pos), math.radians(vel), math.radians(acc)
        if not pos[0] < pos[1]:
            raise self.err(f"{f}.limits.position", lim["position"], "[lower, upper] with lower < upper")
        for key, v in (("velocity", vel), ("acceleration", acc)):
            if v <= 0:
                raise self.err(f"{f}.limits.{key}", lim[key], "a positive number")
        armature = self.number(jd.get("armature", 0.0), f"{f}.armature")
        if armature < 0:
            raise self.err(f"{f}.armature", armature, "a number >= 0 (reflected rotor inertia J_m G^2)")

        body = self.link(jd["link"], f"{f}.link").transformed(after)
        joint = Joint(
            name=name,
            kind=kind,
            placement=_frozen(geometry.compose(prev_frame, pre)),  # exactly, rounded once (geometry)
            axis=_frozen(axis),
            position_limits=(float(pos[0]), float(pos[1])),
            velocity_limit=float(vel),
            acceleration_limit=float(acc),
            armature=armature,
            effort_limit=None if effort is None else float(effort),
        )
        return joint, body, after

    def link(self, ld: dict, f: str) -> Body:
        pseudo_keys = {"first_moment", "second_moment", "product_moment"}
        com_keys = {"com", "inertia"}
        allowed = {"mass", "accept_nonphysical"} | pseudo_keys | com_keys
        self.table(ld, f, allowed, {"mass"})
        reason = ld.get("accept_nonphysical")
        if reason is not None and (not isinstance(reason, str) or not reason.strip()):
            raise self.err(f"{f}.accept_nonphysical", reason, "a non-empty string saying why these published values are kept")
        check = reason is None
        mass = self.number(ld["mass"], f"{f}.mass")
        if mass <= 0 and check:
            raise self.err(f"{f}.mass", mass, "a positive mass (kg) on a moving link")
        if pseudo_keys & ld.keys() and com_keys & ld.keys():
            raise self.err(f, sorted(ld.keys()), "either first_moment + second_moment (pseudo-inertia) or com + inertia, not both")
        if com_keys & ld.keys():
            return self.com_form(ld, f, mass, check)
        if "first_moment" not in ld or "second_moment" not in ld:
            missing = "first_moment" if "first_moment" not in ld else "second_moment"
            raise self.err(f"{f}.{missing}", "(missing)", "first_moment + second_moment (pseudo-inertia), or com + inertia")
        h = self.vector(ld["first_moment"], f"{f}.first_moment", 3)
        s = np.diag(self.vector(ld["second_moment"], f"{f}.second_moment", 3))
        p = self.vector(ld.get("product_moment", [0.0, 0.0, 0.0]), f"{f}.product_moment", 3)
        s[0, 1] = s[1, 0] = p[0]
        s[0, 2] = s[2, 0] = p[1]
        s[1, 2] = s[2, 1] = p[2]
        j = np.zeros((4, 4))
        j[:3, :3], j[:3, 3], j[3, :3], j[3, 3] = s, h, h, mass
        if check:
            scale = max(np.abs(j).max(), 1e-300)
            lam = np.linalg.eigvalsh(j / scale).min()
            if lam <= 1e-12:
                raise self.err(
                    f"{f}.second_moment",
                    np.diag(s).tolist(),
                    f"a positive definite pseudo-inertia [[int rr^T dm, m c], [m c^T, m]] (smallest eigenvalue is {lam * scale:.3g})",
                )
        return Body(_frozen(j))

    def com_form(self, ld: dict, f: str, mass: float, check: bool) -> Body:
        for key in ("com", "inertia"):
            if key not in ld:
                raise self.err(f"{f}.{key}", "(missing)", "com and inertia together")
        c = self.lengths(ld["com"], f"{f}.com", 3)
        ic = self.inertia(ld["inertia"], f"{f}.inertia")
        if check:
            _check_inertia(self, ic, f"{f}.inertia", ld["inertia"])
        return _body_from_com(mass, c, ic)

    def inertia(self, value: Any, f: str) -> np.ndarray:
        """[Ixx, Iyy, Izz, Ixy, Ixz, Iyz] or a 3x3 matrix, about the centre of mass."""
        if isinstance(value, list) and len(value) == 6:
            ixx, iyy, izz, ixy, ixz, iyz = self.vector(value, f, 6)
            return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        if isinstance(value, list) and len(value) == 3 and all(isinstance(r, list) for r in value):
            m = np.array([self.vector(r, f"{f}[{k}]", 3) for k, r in enumerate(value)])
            if not np.allclose(m, m.T, rtol=0, atol=1e-12 * max(1e-300, np.abs(m).max())):
                raise self.err(f, value, "a symmetric 3x3 matrix")
            return m
        raise self.err(f, value, "[Ixx, Iyy, Izz, Ixy, Ixz, Iyz] (kg m^2, about the centre of mass) or a 3x3 matrix")

    def payload(self, pd: dict, f: str) -> Body:
        self.table(pd, f, {"mass", "com", "inertia"}, {"mass", "com"})
        mass = self.number(pd["mass"], f"{f}.mass")
        if mass <= 0:
            raise self.err(f"{f}.mass", mass, "a positive mass (kg)")
        c = self.lengths(pd["com"], f"{f}.com", 3)
        ic = self.inertia(pd.get("inertia", [0.0] * 6), f"{f}.inertia")
        _check_inertia(self, ic, f"{f}.inertia", pd.get("inertia", [0.0] * 6))
        return _body_from_com(mass, c, ic)


def _check_inertia(p: _Parser, ic: np.ndarray, field: str, raw: Any) -> None:
    """A physical inertia tensor: principal moments >= 0 and each <= the sum of the other two."""
    scale = max(np.abs(ic).max(), 1e-300)
    lam = np.linalg.eigvalsh(ic)
    tol = 1e-12 * scale
    if lam.min() < -tol:
        raise p.err(field, raw, "a positive semidefinite inertia tensor about the centre of mass")
    a, b, c = lam
    if a + b < c - tol:
        raise p.err(field, raw, f"principal moments satisfying the triangle inequality ({a:.4g} + {b:.4g} < {c:.4g})")


def _body_from_com(mass: float, c: np.ndarray, ic: np.ndarray) -> Body:
    # Sigma_c = tr(I_c)/2 * 1 - I_c about the centre of mass, then the parallel-axis shift.
    sigma = 0.5 * np.trace(ic) * np.eye(3) - ic + mass * np.outer(c, c)
    j = np.zeros((4, 4))
    j[:3, :3], j[:3, 3], j[3, :3], j[3, 3] = sigma, mass * c, mass * c, mass
    return Body(_frozen(j))
