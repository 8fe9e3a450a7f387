"""URDF in and out: a robot file as a URDF, and a URDF serial chain as a robot file.

Export (:func:`spec_to_urdf`): URDF link ``link<i>`` is the body moved by joint i; its
frame is DH frame i-1 turned by joint i (``Rz(q)`` or ``Tz(q)``), so joint i's origin is
``F_{i-1}`` with ``F_i = Rz(offset) Tz(d) Tx(a) Rx(alpha)`` (revolute) or ``Rz(theta)
Tz(offset) Tx(a) Rx(alpha)`` (prismatic) and ``F_0`` the base transform; the axis is z.
Link i's inertia (given in DH frame i) goes in unchanged, with the inertial origin at
``F_i`` followed by the centre of mass. ``flange`` is DH frame 6, ``tool0`` the tool.
Motor data that URDF cannot hold (Jm, G, B, Tc on the motor side) go in an
``<armcosim:motor>`` element that other parsers ignore; ``<dynamics>`` carries the
joint-side equivalents G²·B and |G|·(Tc+ - Tc-)/2 for viewers and simulators; gravity,
which URDF lacks, goes in ``<armcosim:gravity>``.

Import (:func:`urdf_to_document`): the chain from the base link to the tip link at q = 0
gives six joint axes as lines in the base link's frame; standard DH frames are put on
them (z_i on axis i+1, x_i along the common normal), which keeps every q and its sign as
the URDF has it. The base transform is world ← DH frame 0, the tool DH frame 6 ← tip.
Each moving body (a joint's child link and every link fixed to it) has its mass, centre
of mass and inertia combined and expressed in its DH link frame. Limits are kept. What
is not a serial chain of six 1-DOF joints with a spherical wrist is refused naming the
joint and why. All lengths m, angles rad, masses kg, inertias kg·m².
"""

from __future__ import annotations

import hashlib
import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import Problem, RobotFileError
from .robot import MAX_FILE_BYTES, N_JOINTS, RobotSpec, name_from, parse_robot, rpy_to_matrix

Array = NDArray[np.float64]
NS = "https://armcosim.invalid/urdf"  # the namespace of <armcosim:motor>; never fetched
# Geometry closer than this (m, or rad for directions) is taken as exact: an axis offset
# of 1e-10 m in a URDF is a rounding of 0, and the loader wants exact zeros (1e-12).
SNAP = 1e-9
MOVABLE = ("revolute", "continuous", "prismatic")
ET.register_namespace("armcosim", NS)


# --- small geometry ---------------------------------------------------------------------


def _rpy(R: Array) -> tuple[float, float, float]:
    """Roll, pitch, yaw (rad) with R = Rz(yaw)·Ry(pitch)·Rx(roll), as URDF's rpy."""
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    if math.hypot(R[0, 0], R[1, 0]) < 1e-12:
        # Gimbal lock (pitch = ±pi/2): only roll ∓ yaw is defined; put it all in roll.
        sign = 1.0 if pitch > 0 else -1.0
        return math.atan2(sign * R[0, 1], R[1, 1]), pitch, 0.0
    return math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])


def _homogeneous(R: Array, p: Array) -> Array:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def _dh(a: float, alpha: float, d: float, theta: float) -> Array:
    """``Rz(theta) Tz(d) Tx(a) Rx(alpha)``, shape (4, 4)."""
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st],
                     [0.0, sa, ca, d], [0.0, 0.0, 0.0, 1.0]])


def _fixed_part(spec: RobotSpec, i: int) -> Array:
    """``F_i``: DH frame i in joint i's frame (joint i's motion taken out), shape (4, 4)."""
    j = spec.joints[i - 1]
    if j.type == "R":
        return _dh(j.a, j.alpha, j.d, j.offset)
    return _dh(j.a, j.alpha, j.offset, j.theta)


def _fmt(x: float) -> str:
    return repr(float(x) + 0.0)


def _vec(v: Sequence[float] | Array) -> str:
    return " ".join(_fmt(x) for x in v)


def _origin(parent: ET.Element, T: Array) -> None:
    ET.SubElement(parent, "origin", xyz=_vec(T[:3, 3]), rpy=_vec(_rpy(T[:3, :3])))


# --- export -----------------------------------------------------------------------------


MESH_SUFFIXES = (".stl", ".dae", ".obj")


def spec_to_urdf(spec: RobotSpec, *, visuals: bool = True,
                 meshes: Path | None = None) -> str:
    """The robot as URDF text (see the module docstring for the frames).

    Parameters
    ----------
    spec:
        The robot.
    visuals:
        Add a cylinder per joint and one per link (from a joint to the next), 4 cm
        thick, so that the arm shows in a viewer without meshes.
    meshes:
        A directory with meshes named after the links (``base_link.stl``, ``link1.dae``
        …, suffixes .stl, .dae, .obj, in metres, in the URDF link's frame): each one
        found becomes that link's visual instead of the cylinders, referenced by an
        absolute ``file://`` URI.

    Returns
    -------
    str
        A URDF document with links ``base_link``, ``link1`` … ``link6``, ``flange`` and
        ``tool0``, and joints ``joint1`` … ``joint6`` (plus fixed ``flange_joint`` and
        ``tool0_joint``). URDF has no gravity: it goes in ``<armcosim:gravity xyz>``,
        which other parsers ignore.
    """
    robot = ET.Element("robot", name=spec.name)
    robot.append(ET.Comment(
        f" written by armcosim export urdf from {Path(spec.path).name or spec.name}; "
        f"gravity {list(spec.gravity)} m/s^2 (URDF has no gravity of its own) "))
    ET.SubElement(robot, f"{{{NS}}}gravity", xyz=_vec(spec.gravity))
    _mesh(ET.SubElement(robot, "link", name="base_link"), meshes)
    parent = "base_link"
    placement = spec.base_matrix
    for i, j in enumerate(spec.joints, start=1):
        fixed = _fixed_part(spec, i)
        link = ET.SubElement(robot, "link", name=f"link{i}")
        inertial = ET.SubElement(link, "inertial")
        _origin(inertial, fixed @ _homogeneous(np.eye(3), np.asarray(j.r, float)))
        ET.SubElement(inertial, "mass", value=_fmt(j.m))
        ixx, iyy, izz, ixy, iyz, ixz = j.I
        ET.SubElement(inertial, "inertia", ixx=_fmt(ixx), ixy=_fmt(ixy), ixz=_fmt(ixz),
                      iyy=_fmt(iyy), iyz=_fmt(iyz), izz=_fmt(izz))
        if not _mesh(link, meshes) and visuals:
            _visuals(link, fixed)
        joint = ET.SubElement(robot, "joint", name=f"joint{i}",
                              type="revolute" if j.type == "R" else "prismatic")
        _origin(joint, placement)
        ET.SubElement(joint, "parent", link=parent)
        ET.SubElement(joint, "child", link=f"link{i}")
        ET.SubElement(joint, "axis", xyz="0 0 1")
        # URDF requires effort and velocity; 0 stands for "not given" (read back as None).
        ET.SubElement(joint, "limit", lower=_fmt(j.qlim[0]), upper=_fmt(j.qlim[1]),
                      effort=_fmt(j.tau_max or 0.0), velocity=_fmt(j.qd_max or 0.0))
        ET.SubElement(joint, "dynamics", damping=_fmt(j.G**2 * j.B),
                      friction=_fmt(abs(j.G) * (j.Tc[0] - j.Tc[1]) / 2))
        ET.SubElement(joint, f"{{{NS}}}motor", Jm=_fmt(j.Jm), G=_fmt(j.G), B=_fmt(j.B),
                      Tc=_vec(j.Tc))
        parent, placement = f"link{i}", fixed
    for name, T in (("flange", placement), ("tool0", spec.tool_matrix)):
        ET.SubElement(robot, "link", name=name)
        joint = ET.SubElement(robot, "joint", name=f"{name}_joint", type="fixed")
        _origin(joint, T)
        ET.SubElement(joint, "parent", link=parent)
        ET.SubElement(joint, "child", link=name)
        parent = name
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def _mesh(link: ET.Element, meshes: Path | None) -> bool:
    """Add the link's mesh from ``meshes`` as its visual; False when there is none."""
    if meshes is None:
        return False
    for suffix in MESH_SUFFIXES:
        path = meshes / f"{link.get('name')}{suffix}"
        if path.is_file():
            visual = ET.SubElement(link, "visual")
            _origin(visual, np.eye(4))
            ET.SubElement(ET.SubElement(visual, "geometry"), "mesh",
                          filename=path.resolve().as_uri())
            return True
    return False


def _visuals(link: ET.Element, fixed: Array) -> None:
    """A joint cylinder along z and a link cylinder from the joint to the next frame."""
    visual = ET.SubElement(link, "visual")
    _origin(visual, np.eye(4))
    ET.SubElement(ET.SubElement(visual, "geometry"), "cylinder", radius="0.04", length="0.08")
    v = fixed[:3, 3]
    length = float(np.linalg.norm(v))
    if length < 1e-6:
        return
    z = v / length
    x = np.cross([0.0, 0.0, 1.0], z) if abs(z[2]) < 0.9 else np.cross([1.0, 0.0, 0.0], z)
    x /= np.linalg.norm(x)
    R = np.column_stack([x, np.cross(z, x), z])
    visual = ET.SubElement(link, "visual")
    _origin(visual, _homogeneous(R, v / 2))
    ET.SubElement(ET.SubElement(visual, "geometry"), "cylinder", radius="0.02",
                  length=_fmt(length))


# --- import: reading the tree -----------------------------------------------------------


@dataclass
class _Joint:
    name: str
    type: str
    parent: str
    child: str
    origin: Array
    axis: Array
    element: ET.Element


@dataclass
class _Body:
    """Mass properties in world coordinates at q = 0."""

    m: float = 0.0
    c: Array = field(default_factory=lambda: np.zeros(3))
    I: Array = field(default_factory=lambda: np.zeros((3, 3)))  # noqa: E741  about c

    def add(self, m: float, c: Array, inertia: Array) -> None:
        total = self.m + m
        # A massless body may still carry rotational inertia (the Puma 560's link 1).
        c_new = (self.m * self.c + m * c) / total if total > 0 else self.c
        shifted = np.zeros((3, 3))
        for mass, centre, tensor in ((self.m, self.c, self.I), (m, c, inertia)):
            dv = centre - c_new
            shifted += tensor + mass * (float(dv @ dv) * np.eye(3) - np.outer(dv, dv))
        self.m, self.c, self.I = total, c_new, shifted


def _refuse(where: str, value: str, expected: str) -> RobotFileError:
    """A refusal whose source (the URDF's name) is filled in by :func:`urdf_to_document`."""
    return RobotFileError("", [Problem(where, value, expected)])


def _floats(text: str | None, n: int, where: str, default: Sequence[float]) -> Array:
    if text is None:
        return np.array(default, dtype=float)
    try:
        vals = [float(x) for x in text.split()]
    except ValueError as err:
        raise _refuse(where, repr(text), f"{n} numbers") from err
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise _refuse(where, repr(text), f"{n} finite numbers")
    return np.array(vals)


def _origin_of(el: ET.Element | None, where: str) -> Array:
    if el is None:
        return np.eye(4)
    xyz = _floats(el.get("xyz"), 3, f"{where}.origin.xyz", (0.0, 0.0, 0.0))
    rpy = _floats(el.get("rpy"), 3, f"{where}.origin.rpy", (0.0, 0.0, 0.0))
    return _homogeneous(rpy_to_matrix(rpy.tolist()), xyz)


def _read_tree(root: ET.Element) -> tuple[dict[str, ET.Element], dict[str, _Joint]]:
    links = {el.get("name", ""): el for el in root.findall("link")}
    joints: dict[str, _Joint] = {}
    for el in root.findall("joint"):
        name = el.get("name", "")
        where = f"joint[{name}]"
        jtype = el.get("type", "")
        parent, child = el.find("parent"), el.find("child")
        if parent is None or child is None:
            raise _refuse(where, "no parent or child", "<parent link=...> and <child link=...>")
        axis_el = el.find("axis")
        # URDF's default axis is x.
        axis = _floats(axis_el.get("xyz") if axis_el is not None else None, 3,
                       f"{where}.axis", (1.0, 0.0, 0.0))
        norm = float(np.linalg.norm(axis))
        if jtype in MOVABLE and norm < 1e-12:
            raise _refuse(f"{where}.axis", _vec(axis), "a non-zero axis")
        joints[name] = _Joint(name, jtype, parent.get("link", ""), child.get("link", ""),
                              _origin_of(el.find("origin"), where), axis / max(norm, 1e-300),
                              el)
    parent_of: dict[str, str] = {}
    for j in joints.values():
        for role, link in (("parent", j.parent), ("child", j.child)):
            if link not in links:
                raise _refuse(f"joint[{j.name}].{role}", repr(link), "a link of the URDF")
        if j.child in parent_of:
            raise _refuse(f"joint[{j.name}].child", repr(j.child),
                          f"a link that no other joint has as child ({parent_of[j.child]!r} "
                          "does): a tree, not a graph with loops")
        parent_of[j.child] = j.name
    # With one parent per link, a link not reached from a root lies on (or below) a loop.
    children: dict[str, list[str]] = {}
    for j in joints.values():
        children.setdefault(j.parent, []).append(j.child)
    reached = [n for n in links if n not in parent_of]
    seen = set(reached)
    while reached:
        for below in children.get(reached.pop(), []):
            if below not in seen:
                seen.add(below)
                reached.append(below)
    loop = sorted(set(links) - seen)
    if loop:
        raise _refuse(f"link[{loop[0]}]", "on a loop of joints",
                      "a tree of links (URDF has no closed chains)")
    return links, joints


def _inertial(link: ET.Element, W: Array) -> tuple[float, Array, Array]:
    """A link's mass, centre of mass (world) and inertia about it (world axes)."""
    where = f"link[{link.get('name', '')}].inertial"
    el = link.find("inertial")
    if el is None:
        return 0.0, W[:3, 3].copy(), np.zeros((3, 3))
    mass_el, inertia_el = el.find("mass"), el.find("inertia")
    m = float(_floats(mass_el.get("value") if mass_el is not None else None, 1,
                      f"{where}.mass", (0.0,))[0])
    if m < 0:
        raise _refuse(f"{where}.mass", _fmt(m), "a mass >= 0 kg")
    keys = ("ixx", "iyy", "izz", "ixy", "iyz", "ixz")
    vals = [float(_floats(inertia_el.get(k) if inertia_el is not None else None, 1,
                          f"{where}.inertia.{k}", (0.0,))[0]) for k in keys]
    ixx, iyy, izz, ixy, iyz, ixz = vals
    local = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    T = W @ _origin_of(el.find("origin"), where)
    R = T[:3, :3]
    return m, T[:3, 3].copy(), R @ local @ R.T


# --- import: DH frames ------------------------------------------------------------------


@dataclass(frozen=True)
class _Axis:
    name: str
    type: str  # "R" or "P"
    p: Array  # a point of the axis, world, m
    z: Array  # unit direction, world


def _common_normal(o: Array, z_prev: Array, x_prev: Array | None, axis: _Axis,
                   sign: float) -> tuple[Array, Array, float]:
    """Origin, x and a of the next DH frame: x along the common normal of z_prev and axis.

    ``sign`` picks x = ±(z_prev × z) where the two axes meet (a = 0).
    """
    z = axis.z
    c = np.cross(z_prev, z)
    if np.linalg.norm(c) > SNAP:
        # Closest points of the two lines: o + s z_prev and p + t z.
        w0 = o - axis.p
        b = float(z_prev @ z)
        d_, e_ = float(z_prev @ w0), float(z @ w0)
        den = 1.0 - b * b
        s = (b * e_ - d_) / den
        t = (e_ - b * d_) / den
        foot_prev, foot = o + s * z_prev, axis.p + t * z
        w = foot - foot_prev
        a = float(np.linalg.norm(w))
        if a > SNAP:
            return foot, w / a, a
        return foot_prev, sign * c / np.linalg.norm(c), 0.0
    # Parallel: the common normal through o.
    foot = axis.p + float((o - axis.p) @ z) * z
    w = foot - o
    a = float(np.linalg.norm(w))
    if a > SNAP:
        return foot, w / a, a
    if x_prev is None:
        raise ValueError("coincident axes without a previous x")
    return o.copy(), x_prev.copy(), 0.0


def _angle(u: Array, v: Array, about: Array) -> float:
    return math.atan2(float(np.cross(u, v) @ about), float(u @ v))


def _snap(x: float, targets: Sequence[float] = (0.0,)) -> float:
    for t in targets:
        if abs(x - t) <= SNAP:
            return t
    return x


def _dh_chain(axes: list[_Axis], tip: Array) -> tuple[Array, list[dict[str, float]], Array,
                                                      list[Array]]:
    """Standard DH frames on six axes (world coordinates at q = 0).

    Returns the base (world ← frame 0), per joint ``{a, alpha, d, theta}`` at q = 0,
    the tool (frame 6 ← tip) and the DH frames 1..6 in the world, shape (4, 4) each.
    """
    # Frame 0: z on axis 1, origin at the foot of the world origin on it; x = x1 so that
    # joint 1's offset is 0 (x1 is chosen first, with a provisional x0).
    z0 = axes[0].z
    o0 = axes[0].p - float(axes[0].p @ z0) * z0
    guess = np.array([1.0, 0.0, 0.0]) - z0[0] * z0
    if np.linalg.norm(guess) < 1e-6:
        guess = np.array([0.0, 1.0, 0.0]) - z0[1] * z0
    x_prev: Array = guess / np.linalg.norm(guess)
    frames: list[tuple[Array, Array, Array]] = []  # (origin, x, z) of frames 1..5
    o, z_prev = o0, z0
    for i in range(1, N_JOINTS):
        sign = 1.0
        if i == 5 and frames:
            # x5 = -(z4 × z5) where they meet gives alpha5 = -alpha4 (spherical wrist).
            alpha4 = _angle(frames[2][2], frames[3][2], frames[3][1])
            sign = -1.0 if alpha4 > 0 else 1.0
        o_i, x_i, _ = _common_normal(o, z_prev, x_prev, axes[i], sign)
        frames.append((o_i, x_i, axes[i].z))
        o, z_prev, x_prev = o_i, axes[i].z, x_i
    x0 = frames[0][1]
    base = _homogeneous(np.column_stack([x0, np.cross(z0, x0), z0]), o0)
    # Frame 6: on axis 6 (= z5), x6 = x5, at the foot of the tip origin.
    o5, x5, z5 = frames[-1]
    o6 = o5 + float((tip[:3, 3] - o5) @ z5) * z5
    frames.append((o6, x5, z5))
    params = []
    o_p, x_p, z_p = o0, x0, z0
    world: list[Array] = []
    for o_i, x_i, z_i in frames:
        a = float((o_i - o_p) @ x_i)
        d = float((o_i - o_p) @ z_p)
        params.append({"a": _snap(a), "alpha": _snap(_angle(z_p, z_i, x_i),
                                                      (0.0, math.pi / 2, -math.pi / 2, math.pi)),
                       "d": _snap(d), "theta": _snap(_angle(x_p, x_i, z_p))})
        world.append(_homogeneous(np.column_stack([x_i, np.cross(z_i, x_i), z_i]), o_i))
        o_p, x_p, z_p = o_i, x_i, z_i
    tool = np.linalg.inv(world[-1]) @ tip
    return base, params, tool, world


def _check_wrist(axes: list[_Axis]) -> None:
    """Joints 4-6 revolute, axes meeting in one point, 4 ⊥ 5 and 5 ⊥ 6."""
    names = ", ".join(a.name for a in axes[3:])
    for ax in axes[3:]:
        if ax.type != "R":
            raise _refuse(f"joint[{ax.name}].type", "'prismatic'",
                          "a revolute joint: joints 4-6 form a spherical wrist")

    def closest(a: _Axis, b: _Axis) -> tuple[float, Array]:
        c = np.cross(a.z, b.z)
        if np.linalg.norm(c) <= SNAP:
            w = (b.p - a.p) - float((b.p - a.p) @ a.z) * a.z
            return float(np.linalg.norm(w)), a.p
        n = c / np.linalg.norm(c)
        dist = abs(float((b.p - a.p) @ n))
        # The point of a closest to b.
        w0 = a.p - b.p
        bb = float(a.z @ b.z)
        s = (bb * float(b.z @ w0) - float(a.z @ w0)) / (1.0 - bb * bb)
        return dist, a.p + s * a.z

    d45, p45 = closest(axes[3], axes[4])
    d56, _ = closest(axes[4], axes[5])
    spread = float(np.linalg.norm(p45 - closest(axes[5], axes[4])[1]))
    offset = max(d45, d56, spread)
    if offset > SNAP:
        raise _refuse(f"joint[{axes[5].name}]",
                      f"axes do not meet in a point: offset {offset:.4g} m",
                      f"joints 4-6 ({names}) with axes meeting in one point (a spherical "
                      "wrist, as all 8 arm types have)")
    for a, b in ((axes[3], axes[4]), (axes[4], axes[5])):
        angle = math.degrees(math.acos(min(1.0, abs(float(a.z @ b.z)))))
        if abs(angle - 90.0) > math.degrees(SNAP):
            raise _refuse(f"joint[{b.name}].axis", f"{angle:.6g} deg from joint {a.name}",
                          "perpendicular consecutive wrist axes (alpha4, alpha5 = ±pi/2)")


@dataclass(frozen=True)
class UrdfImport:
    """A converted URDF: the robot document (as ``tomllib`` would give it) and its spec."""

    document: dict[str, Any]
    spec: RobotSpec
    joint_names: tuple[str, ...]


def urdf_to_document(text: str, *, source: str = "", base: str | None = None,
                     tip: str | None = None, name: str | None = None) -> UrdfImport:
    """Convert a URDF serial chain into a validated robot document.

    Parameters
    ----------
    text:
        The URDF XML.
    source:
        Where it came from (shown in the document's ``source`` with its SHA-256).
    base, tip:
        Link names; default: the root link and the end of the chain of movable joints.
    name:
        The robot name; default: the URDF's, made to fit the name rule.

    Raises
    ------
    RobotFileError
        Naming the joint or link and the reason when the URDF is not one of the 8 arm
        types with a spherical wrist, or when the result fails validation.
    """
    where = source or "urdf"
    if len(text.encode("utf-8")) > MAX_FILE_BYTES:
        raise RobotFileError(where, [Problem("file", f"more than {MAX_FILE_BYTES} bytes",
                                             f"a URDF of at most {MAX_FILE_BYTES} bytes")])
    try:
        root = ET.fromstring(text)
    except ET.ParseError as err:
        raise RobotFileError(where, [Problem("file", "not valid XML", f"URDF XML ({err})")]
                             ) from err
    try:
        return _convert(root, text, where, base, tip, name)
    except RobotFileError as err:
        if err.source:
            raise
        raise RobotFileError(where, err.problems) from err


def _convert(root: ET.Element, text: str, where: str, base: str | None, tip: str | None,
             name: str | None) -> UrdfImport:
    if root.tag != "robot":
        raise _refuse("file", f"<{root.tag}>", "a URDF document (<robot>)")
    links, joints = _read_tree(root)
    by_parent: dict[str, list[_Joint]] = {}
    for j in joints.values():
        by_parent.setdefault(j.parent, []).append(j)
    children = {j.child for j in joints.values()}
    if base is None:
        roots = [n for n in links if n not in children]
        if len(roots) != 1:
            raise _refuse("link", repr(roots), "one root link (or give --base)")
        base = roots[0]
    for what, link_name in (("base", base), ("tip", tip)):
        if link_name is not None and link_name not in links:
            raise _refuse(f"--{what}", repr(link_name), f"a link of the URDF ({len(links)} links)")
    path = _chain(base, tip, by_parent, joints)
    movable = [j for j in path if j.type != "fixed"]
    for j in path:
        if j.type not in (*MOVABLE, "fixed"):
            raise _refuse(f"joint[{j.name}].type", repr(j.type),
                          "revolute, continuous, prismatic or fixed (a planar or floating "
                          "joint has no DH equivalent)")
        if j.element.find("mimic") is not None:
            raise _refuse(f"joint[{j.name}].mimic", "present",
                          "independent joints (a mimic joint is not one of six free joints)")
    if len(movable) != N_JOINTS:
        raise _refuse("joint", f"{len(movable)} movable joints from {base!r} to "
                      f"{path[-1].child if path else base!r}",
                      f"exactly {N_JOINTS} (a 6-DOF arm; choose --base/--tip)")
    # World (= base link) poses of every link at q = 0, along the chain and its fixed branches.
    W: dict[str, Array] = {base: np.eye(4)}
    on_path = {j.name for j in path}
    bodies = [_Body() for _ in range(N_JOINTS)]
    axes: list[_Axis] = []
    owner = -1  # which moving body the current link belongs to (-1: the fixed base)

    def collect(top: str, body: int) -> None:
        """Add a link and every link fixed below it (off the path) to ``body``.

        Iterative: a URDF of thousands of fixed links must not exhaust the stack.
        """
        stack = [top]
        while stack:
            link_name = stack.pop()
            if body >= 0:
                bodies[body].add(*_inertial(links[link_name], W[link_name]))
            for j in by_parent.get(link_name, []):
                if j.name in on_path:
                    continue
                if j.type != "fixed":
                    raise _refuse(f"joint[{j.name}]", f"a {j.type} joint off the chain "
                                  f"{base!r} -> {path[-1].child!r}",
                                  "a serial chain (a tree with more moving joints has no DH "
                                  "table)")
                W[j.child] = W[link_name] @ j.origin
                stack.append(j.child)

    collect(base, owner)
    for j in path:
        W[j.child] = W[j.parent] @ j.origin
        if j.type != "fixed":
            owner += 1
            R = W[j.child][:3, :3]
            axes.append(_Axis(j.name, "P" if j.type == "prismatic" else "R",
                              W[j.child][:3, 3].copy(), R @ j.axis))
        collect(j.child, owner)
    _check_wrist(axes)
    tip_link = path[-1].child
    base_T, params, tool_T, dh_world = _dh_chain(axes, W[tip_link])

    doc_joints = []
    for j, ax, prm, body, F in zip(movable, axes, params, bodies, dh_world, strict=True):
        R = F[:3, :3]
        r = R.T @ (body.c - F[:3, 3]) if body.m > 0 else np.zeros(3)
        I_dh = R.T @ body.I @ R
        entry: dict[str, Any] = {"type": ax.type, "a": prm["a"], "alpha": prm["alpha"]}
        if ax.type == "R":
            entry |= {"d": prm["d"], "offset": _wrap(prm["theta"])}
        else:
            entry |= {"theta": _wrap(prm["theta"]), "offset": prm["d"]}
        entry |= _limits(j, ax.type)
        entry |= {"m": body.m, "r": [_clean(x) for x in r],
                  "I": [_clean(x) for x in (I_dh[0, 0], I_dh[1, 1], I_dh[2, 2], I_dh[0, 1],
                                            I_dh[1, 2], I_dh[0, 2])]}
        entry |= _motor(j)
        entry["notes"] = f"URDF joint {j.name!r} ({j.type}), child link {j.child!r}"
        doc_joints.append(entry)
    digest = hashlib.sha256(text.encode("utf-8")).hexdigest()
    robot_name = name if name is not None else name_from(root.get("name", "") or "urdf_robot")
    doc: dict[str, Any] = {
        "name": robot_name,
        "source": f"URDF {Path(where).name} (sha256 {digest}), base link {base!r}, tip link "
                  f"{tip_link!r}; converted by armcosim import urdf",
        "notes": "Standard DH frames on the URDF's joint axes at q = 0 (q and its sign as in "
                 "the URDF); base = base link <- DH frame 0, tool = DH frame 6 <- tip link; "
                 "link masses, centres of mass and inertias (fixed child links merged) in "
                 "the DH link frames. URDF has no gravity: -9.81 m/s^2 along the base "
                 "link's z unless an <armcosim:gravity> element (our export) says otherwise.",
        "gravity": _gravity(root),
        "base": [[_clean(x) for x in row] for row in base_T],
        "tool": [[_clean(x) for x in row] for row in tool_T],
        "joint": doc_joints,
    }
    spec, problems = parse_robot(doc, path=where)
    errors = [p for p in problems if p.severity == "error"]
    if spec is None or errors:
        raise RobotFileError(where, errors)
    return UrdfImport(doc, spec, tuple(j.name for j in movable))


def _gravity(root: ET.Element) -> list[float]:
    """``<armcosim:gravity xyz>`` if the URDF has it (our export), else -9.81 m/s² along z."""
    el = root.find(f"{{{NS}}}gravity")
    if el is None:
        return [0.0, 0.0, -9.81]
    return [float(x) for x in _floats(el.get("xyz"), 3, "robot.gravity", (0.0, 0.0, -9.81))]


def _chain(base: str, tip: str | None, by_parent: dict[str, list[_Joint]],
           joints: dict[str, _Joint]) -> list[_Joint]:
    """The joints from ``base`` to ``tip``; without a tip, along the only moving branch."""
    if tip is not None:
        parent_of = {j.child: j for j in joints.values()}
        path: list[_Joint] = []
        link = tip
        seen = set()
        while link != base:
            j = parent_of.get(link)
            if j is None or link in seen:
                raise _refuse("--tip", repr(tip), f"a link below the base link {base!r}")
            seen.add(link)
            path.append(j)
            link = j.parent
        return path[::-1]

    # Links with a moving joint below them, found bottom-up over the tree (each link has
    # one parent, checked in _read_tree, so the walk from base ends).
    order, todo = [], [base]
    while todo:
        link = todo.pop()
        order.append(link)
        todo.extend(j.child for j in by_parent.get(link, []))
    moving_below: set[str] = set()
    for link in reversed(order):
        if any(j.type != "fixed" or j.child in moving_below for j in by_parent.get(link, [])):
            moving_below.add(link)

    def moves(link: str) -> bool:
        return link in moving_below

    path = []
    link = base
    for _ in range(len(joints) + 1):
        nxt = by_parent.get(link, [])
        moving = [j for j in nxt if j.type != "fixed" or moves(j.child)]
        if len(moving) > 1:
            names = ", ".join(j.name for j in moving)
            raise _refuse(f"link[{link}]", f"branches into moving joints {names}",
                          "a serial chain (give --tip to pick one branch)")
        if not moving:
            # The end of the moving chain: follow a single fixed child (flange, tool0).
            if len(nxt) == 1:
                path.append(nxt[0])
                link = nxt[0].child
                continue
            break
        path.append(moving[0])
        link = moving[0].child
    return path


def _wrap(x: float) -> float:
    y = math.remainder(x, 2 * math.pi)
    return _snap(math.pi if y == -math.pi else y, (0.0,))


def _clean(x: float) -> float:
    """Round-off below 1e-15 (relative to 1) becomes 0; -0.0 becomes 0.0."""
    return 0.0 if abs(x) < 1e-15 else float(x) + 0.0


def _limits(j: _Joint, jtype: str) -> dict[str, Any]:
    el = j.element.find("limit")
    out: dict[str, Any] = {}
    where = f"joint[{j.name}].limit"
    if j.type == "continuous":
        out["qlim"] = [-math.pi, math.pi]
    elif el is not None and el.get("lower") is not None and el.get("upper") is not None:
        lo = float(_floats(el.get("lower"), 1, f"{where}.lower", (0.0,))[0])
        hi = float(_floats(el.get("upper"), 1, f"{where}.upper", (0.0,))[0])
        out["qlim"] = [lo, hi]
    elif jtype == "P":
        raise _refuse(f"{where}", "(missing)", "lower and upper limits (m) for a prismatic joint")
    if el is not None:
        for attr, key in (("velocity", "qd_max"), ("effort", "tau_max")):
            value = float(_floats(el.get(attr), 1, f"{where}.{attr}", (0.0,))[0])
            if value > 0:
                out[key] = value
    return out


def _motor(j: _Joint) -> dict[str, Any]:
    el = j.element.find(f"{{{NS}}}motor")
    where = f"joint[{j.name}]"
    if el is not None:
        Tc = _floats(el.get("Tc"), 2, f"{where}.motor.Tc", (0.0, 0.0))
        return {"Jm": float(_floats(el.get("Jm"), 1, f"{where}.motor.Jm", (0.0,))[0]),
                "G": float(_floats(el.get("G"), 1, f"{where}.motor.G", (1.0,))[0]),
                "B": float(_floats(el.get("B"), 1, f"{where}.motor.B", (0.0,))[0]),
                "Tc": [float(Tc[0]), float(Tc[1])]}
    dyn = j.element.find("dynamics")
    if dyn is None:
        return {}
    damping = float(_floats(dyn.get("damping"), 1, f"{where}.dynamics.damping", (0.0,))[0])
    friction = float(_floats(dyn.get("friction"), 1, f"{where}.dynamics.friction", (0.0,))[0])
    # Joint side, so G = 1: B and Tc are the URDF's own numbers.
    return {"B": damping, "Tc": [abs(friction), -abs(friction)]}
