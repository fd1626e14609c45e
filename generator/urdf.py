"""URDF import: the serial chain between two links of a URDF, as a zetagen robot TOML file.

The chain's moving joints (revolute, continuous, prismatic) become joints in the
placement-and-axis form; fixed joints are merged (their transforms into the next
moving joint's placement, their links' inertia into the moving link before them,
exactly, as pseudo-inertias). Links fixed to the base before the first moving
joint do not move and are dropped. Everything beyond the tip is carried rigidly
by the tip, at the zero position of any joint there (so a gripper's fingers are
locked open at zero). A moving joint that branches off the chain, a mimic or
floating/planar joint on it, or a moving link without mass is an error naming
the element. Limits come from the URDF (position, velocity, effort); URDF has no
acceleration limit, so it is given (default: ten times the velocity limit, full
speed in 0.1 s). Damping becomes viscous friction.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from . import geometry, validate
from .errors import InputError

MOVING = {"revolute": "revolute", "continuous": "revolute", "prismatic": "prismatic"}
ACCELERATION_PER_VELOCITY = 10.0  # 1/s: the default acceleration limit, full speed in 0.1 s


def _floats(text: str | None, count: int, where: str, source: str, default=None) -> np.ndarray:
    if text is None:
        if default is None:
            raise InputError(source, where, "(missing)", f"{count} numbers")
        return np.array(default, dtype=float)
    try:
        vals = [float(x) for x in text.split()]
    except ValueError:
        raise InputError(source, where, text, f"{count} numbers" if count > 1 else "a number") from None
    if len(vals) != count or not all(math.isfinite(v) for v in vals):
        raise InputError(source, where, text, f"{count} finite numbers" if count > 1 else "a finite number")
    return np.array([validate.number(source, v, where) for v in vals])


def _attr(el, key: str, where: str, source: str, default: float | None = None) -> float | None:
    """The number in attribute `key` of `el` (None, or `default`, when it is absent)."""
    text = el.get(key)
    if text is None:
        return default
    return float(_floats(text, 1, f"{where}@{key}", source)[0])


def _toml_string(text: str) -> str:
    """`text` as a TOML basic string: quotes, backslashes and control characters escaped, so that a
    name holding a quote and a newline stays one string and cannot add keys to the file."""
    text = text.encode("utf-8", "surrogateescape").decode("utf-8", "replace")  # a file name's undecodable bytes
    out = []
    for ch in text:
        if ch in ('"', "\\"):
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _graph(root, source: str):
    """links {name: element}, joints {name: element}, child_of {link: joint}, children {link: [joint]}, checked
    before any traversal: unique names, every joint between two links of the file, at most one parent joint per
    link, and no cycle (a walk up from any link reaches a root within as many steps as there are links)."""
    links: dict = {}
    for k, el in enumerate(root.findall("link")):
        ln = el.get("name")
        if not ln:
            raise InputError(source, f"link[{k + 1}]@name", ln, "a link name")
        if ln in links:
            raise InputError(source, f"link[{ln}]", ln, "a name not already used by another <link> (names must be unique)")
        links[ln] = el
    joints: dict = {}
    child_of: dict[str, str] = {}
    children: dict[str, list[str]] = {}
    for k, el in enumerate(root.findall("joint")):
        jn = el.get("name")
        if not jn:
            raise InputError(source, f"joint[{k + 1}]@name", jn, "a joint name")
        if jn in joints:
            raise InputError(source, f"joint[{jn}]", jn, "a name not already used by another <joint> (names must be unique)")
        p, c = el.find("parent"), el.find("child")
        if p is None or c is None or p.get("link") not in links or c.get("link") not in links:
            raise InputError(source, f"joint[{jn}]", "parent/child", "links defined in the file")
        child = c.get("link")
        if child in child_of:
            raise InputError(source, f"joint[{jn}]/child@link", child, f"a link that no other joint moves (joint {child_of[child]} has it as child)")
        if child == p.get("link"):
            raise InputError(source, f"joint[{jn}]", child, "a joint between two different links")
        joints[jn] = el
        child_of[child] = jn
        children.setdefault(p.get("link"), []).append(jn)
    settled: set[str] = set()  # links known to reach a root
    for start in links:
        path, ln = [], start
        while ln in child_of and ln not in settled:
            path.append(ln)
            if len(path) > len(links):
                raise InputError(source, f"joint[{child_of[start]}]", start, "a tree of links: the joints form a cycle through this link")
            ln = joints[child_of[ln]].find("parent").get("link")
        settled.update(path)
    return links, joints, child_of, children


def _origin(el, where: str, source: str) -> np.ndarray:
    o = el.find("origin")
    if o is None:
        return np.eye(4)
    xyz = _floats(o.get("xyz"), 3, f"{where}/origin@xyz", source, [0, 0, 0])
    rpy = _floats(o.get("rpy"), 3, f"{where}/origin@rpy", source, [0, 0, 0])
    return geometry.placement(xyz, *rpy)


def _pseudo(link, source: str) -> np.ndarray:
    """The link's pseudo-inertia J = [[int r r^T dm, m c], [m c^T, m]] in the link frame (zero without <inertial>)."""
    where = f"link[{link.get('name')}]"
    inertial = link.find("inertial")
    if inertial is None:
        return np.zeros((4, 4))
    m_el = inertial.find("mass")
    mass = float(_floats(None if m_el is None else m_el.get("value"), 1, f"{where}/inertial/mass@value", source)[0])
    i_el = inertial.find("inertia")
    if i_el is None:
        raise InputError(source, f"{where}/inertial/inertia", "(missing)", "ixx iyy izz ixy ixz iyz")
    vals = {}
    for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz"):
        vals[k] = float(_floats(i_el.get(k), 1, f"{where}/inertial/inertia@{k}", source, [0.0])[0])
    ic = np.array([[vals["ixx"], vals["ixy"], vals["ixz"]], [vals["ixy"], vals["iyy"], vals["iyz"]],
                   [vals["ixz"], vals["iyz"], vals["izz"]]])
    T = _origin(inertial, f"{where}/inertial", source)
    R, c = T[:3, :3], T[:3, 3]
    with np.errstate(all="ignore"):  # finite inputs near 1e308 can overflow: the check below names the link
        ic = R @ ic @ R.T  # the inertial frame's axes may be rotated (its rpy)
        sigma_c = 0.5 * np.trace(ic) * np.eye(3) - ic  # int r r^T dm about the centre of mass
        J = np.zeros((4, 4))
        J[:3, :3] = sigma_c + mass * np.outer(c, c)
        J[:3, 3] = J[3, :3] = mass * c
        J[3, 3] = mass
    _finite(J, f"{where}/inertial", source)
    return J


def _finite(a: np.ndarray, where: str, source: str) -> None:
    if not np.all(np.isfinite(a)):
        raise InputError(source, where, "(overflows)", "values whose products (pseudo-inertia, placements) are finite doubles")


def _rpy_of(R: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) with R = Rz(yaw) Ry(pitch) Rx(roll)."""
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    if math.hypot(R[0, 0], R[1, 0]) < 1e-12:  # gimbal lock: put it all in roll
        return math.atan2(-R[1, 2], R[1, 1]), pitch, 0.0
    return math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])


def _num(x: float) -> str:
    return repr(float(x))


def urdf_to_toml(path: str | Path, base: str | None = None, tip: str | None = None, armature=None, acceleration=None,
                 name: str | None = None) -> str:
    """The robot TOML text of the chain base..tip of a URDF file (see the module docstring)."""
    path = Path(path)
    source = str(path)
    try:
        root = ET.parse(path).getroot()
    except OSError as e:
        raise InputError(source, "(file)", str(path), f"a readable URDF file ({e.strerror})") from None
    except ET.ParseError as e:
        raise InputError(source, "(XML)", str(e), "a well-formed URDF file") from None
    if root.tag != "robot":
        raise InputError(source, "(root element)", root.tag, "<robot>")
    links, joints, child_of, children = _graph(root, source)
    roots = [ln for ln in links if ln not in child_of]
    base = base or (roots[0] if len(roots) == 1 else None)
    if base is None or base not in links:
        raise InputError(source, "--base", base, f"a link of the file ({', '.join(sorted(links)[:8])}...)")
    if tip is None:
        leaves = [ln for ln in links if ln not in children and _ancestor(base, ln, joints, child_of)]
        if len(leaves) != 1:
            raise InputError(source, "--tip", "(missing)", f"one of the leaf links {', '.join(sorted(leaves))}")
        tip = leaves[0]
    if tip not in links:
        raise InputError(source, "--tip", tip, "a link of the file")
    chain = []  # joint names from base to tip
    ln = tip
    while ln != base:
        if ln not in child_of:
            raise InputError(source, "--base", base, f"an ancestor of the tip {tip}")
        chain.append(child_of[ln])
        ln = joints[child_of[ln]].find("parent").get("link")
    chain.reverse()
    on_chain = set(chain)

    def joint_type(jn: str) -> str:
        t = joints[jn].get("type")
        if t not in MOVING and t != "fixed":
            raise InputError(source, f"joint[{jn}]@type", t, "revolute, continuous, prismatic or fixed on a serial chain")
        return t

    def rigid(link: str, T: np.ndarray, lock: bool) -> np.ndarray:
        """The pseudo-inertia of link and what hangs off it by joints off the chain, in the frame T of link."""
        J = np.zeros((4, 4))
        stack = [(link, T)]  # depth-first without recursion: a subtree may be thousands of links deep
        while stack:
            at, Ta = stack.pop()
            with np.errstate(all="ignore"):
                J = J + Ta @ _pseudo(links[at], source) @ Ta.T
            _finite(J, f"link[{at}]/inertial", source)
            for jn in children.get(at, []):
                if jn in on_chain:
                    continue
                if joint_type(jn) != "fixed" and not lock:
                    raise InputError(source, f"joint[{jn}]", joints[jn].get("type"),
                                     f"fixed: a moving joint branching off the chain at link {at} is not a serial arm")
                with np.errstate(all="ignore"):  # an overflow shows in J, checked above
                    stack.append((joints[jn].find("child").get("link"), geometry.compose(Ta, _origin(joints[jn], f"joint[{jn}]", source))))
        return J

    out_joints = []
    pending = np.eye(4)  # fixed transforms since the last moving joint's frame
    current = None  # the moving link the next fixed links are merged into: [pseudo-inertia]
    for k, jn in enumerate(chain):
        el = joints[jn]
        t = joint_type(jn)
        child = el.find("child").get("link")
        T = _origin(el, f"joint[{jn}]", source)
        if el.find("mimic") is not None:
            raise InputError(source, f"joint[{jn}]/mimic", el.find("mimic").get("joint"), "no mimic joints on the chain")
        last = k == len(chain) - 1
        if t == "fixed":
            with np.errstate(all="ignore"):  # an overflow is caught where the placement is used
                pending = geometry.compose(pending, T)
            if current is not None:
                current["J"] = current["J"] + rigid(child, pending, last)
            continue
        axis = _floats(el.find("axis").get("xyz") if el.find("axis") is not None else None, 3, f"joint[{jn}]/axis@xyz",
                       source, [1, 0, 0])
        lim = el.find("limit")
        kind = MOVING[t]
        if t == "continuous":
            lo, hi = -2 * math.pi, 2 * math.pi
        else:
            if lim is None or lim.get("lower") is None or lim.get("upper") is None:
                raise InputError(source, f"joint[{jn}]/limit", "(missing)", "lower and upper position limits")
            lo, hi = _attr(lim, "lower", f"joint[{jn}]/limit", source), _attr(lim, "upper", f"joint[{jn}]/limit", source)
        if lim is None or lim.get("velocity") is None:
            raise InputError(source, f"joint[{jn}]/limit@velocity", "(missing)", "a velocity limit")
        vel = _attr(lim, "velocity", f"joint[{jn}]/limit", source)
        effort = _attr(lim, "effort", f"joint[{jn}]/limit", source)
        damping = 0.0
        dyn = el.find("dynamics")
        if dyn is not None:
            damping = _attr(dyn, "damping", f"joint[{jn}]/dynamics", source, 0.0)
        with np.errstate(all="ignore"):
            placement = geometry.compose(pending, T)
        _finite(placement, f"joint[{jn}]/origin", source)
        pending = np.eye(4)
        current = {"name": jn, "kind": kind, "placement": placement, "axis": axis, "limits": (lo, hi, vel, effort),
                   "damping": damping, "J": rigid(child, np.eye(4), last)}
        out_joints.append(current)
    if not out_joints:
        raise InputError(source, "--tip", tip, f"a link with moving joints between {base} and it")
    n = len(out_joints)
    arm = _per_joint(armature, n, "--armature", source, 0.0)
    acc = _per_joint(acceleration, n, "--acceleration", source, None)
    lines = [f'name = "{_ident(name or root.get("name") or path.stem)}"',
             f"description = {_toml_string(f'imported from {path.name}: {base} to {tip}')}",
             "gravity = [0.0, 0.0, -9.81]",
             "viscous_friction = [" + ", ".join(_num(j["damping"]) for j in out_joints) + "]", ""]
    for k, j in enumerate(out_joints):
        P = j["placement"]
        roll, pitch, yaw = _rpy_of(P[:3, :3])
        lo, hi, vel, effort = j["limits"]
        a = acc[k] if acc[k] is not None else ACCELERATION_PER_VELOCITY * vel
        J = j["J"]
        if J[3, 3] <= 0:
            raise InputError(source, f"link[{joints[j['name']].find('child').get('link')}]/inertial", "(no mass)",
                             f"a positive mass on the link joint {j['name']} moves")
        lim = f"position = [{_num(lo)}, {_num(hi)}], velocity = {_num(vel)}, acceleration = {_num(a)}"
        if effort is not None:
            lim += f", effort = {_num(effort)}"
        lines += ["[[joints]]", f"name = {_toml_string(_ident(j['name']))}", f'type = "{j["kind"]}"',
                  f"origin = {{ xyz = [{', '.join(_num(x) for x in P[:3, 3])}], rpy = [{_num(roll)}, {_num(pitch)}, {_num(yaw)}] }}",
                  f"axis = [{', '.join(_num(x) for x in j['axis'])}]",
                  f"limits = {{ {lim} }}", f"armature = {_num(arm[k])}",
                  "[joints.link]", f"mass = {_num(J[3, 3])}",
                  f"first_moment = [{', '.join(_num(x) for x in J[:3, 3])}]",
                  f"second_moment = [{_num(J[0, 0])}, {_num(J[1, 1])}, {_num(J[2, 2])}]",
                  f"product_moment = [{_num(J[0, 1])}, {_num(J[0, 2])}, {_num(J[1, 2])}]", ""]
    return "\n".join(lines)


def _ancestor(base: str, link: str, joints, child_of) -> bool:
    while link in child_of:
        link = joints[child_of[link]].find("parent").get("link")
        if link == base:
            return True
    return link == base


def _per_joint(value, n: int, field: str, source: str, default):
    if value is None:
        return [default] * n
    vals = list(np.broadcast_to(np.asarray(value, dtype=float), (n,))) if np.ndim(value) == 0 else [float(v) for v in value]
    if len(vals) != n or not all(math.isfinite(v) and v >= 0 for v in vals):
        raise InputError(source, field, value, f"{n} numbers >= 0 (one per moving joint)")
    return vals


def _ident(text: str) -> str:
    out = "".join(ch if ch.isalnum() or ch == "_" else "_" for ch in text)
    return out if out and not out[0].isdigit() else "r_" + out
