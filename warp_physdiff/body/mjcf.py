"""MuJoCo XML (MJCF) for a :class:`~warp_physdiff.body.spec.BodySpec`: export and import.

:func:`to_mjcf` writes the same model the simulator runs: bodies nested in depth-first order
(so MuJoCo's body numbering is our simulator's), a free root joint, one ``ball`` joint per other
body, explicit ``<inertial>`` elements (MuJoCo does not recompute mass from the geoms), Z up with
gravity -9.81 m/s^2 along Z, and a ground plane. The generalized coordinates of the compiled
model are therefore ours: ``qpos`` (99,) = root position, root quaternion, 23 joint quaternions
(all w-x-y-z) and ``qvel`` (75,) = root linear velocity (world frame), root angular velocity
(body frame), joint angular velocities (child frame).

The spec's actuation table (PD gains, torque limit, per-axis ranges), which MJCF has no element
for, travels in ``<custom><numeric name="joint_params:NAME" data="kp kd torque_limit xlo xhi
ylo yhi zlo zhi"/>`` (ranges in radians), so that :func:`from_mjcf` reads back the same spec.

:func:`from_mjcf` reads that subset, and also humanoids written with three ``hinge`` joints per
body (PHC's SMPL humanoid): ``up_axis="y"`` converts a Y-up file with
:func:`~warp_physdiff.body.skeleton.yup_to_zup`. Body names are SMPL's (PHC's aliases ``Torso``,
``Spine``, ``Chest``, ``*_Toe`` and ``*_Thorax`` are accepted).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from . import skeleton
from .geometry import Geom, GeomType, capsule_from_to
from .spec import JOINT_DEFAULTS, BodySpec, _inertia_from_geoms
from ..motion import rotations as rot

__all__ = ["to_mjcf", "from_mjcf", "PHC_BODY_ALIASES", "PHC_CONTACT_EXCLUDES"]

_MJ_GEOM = {GeomType.SPHERE: "sphere", GeomType.CAPSULE: "capsule", GeomType.BOX: "box"}
_GEOM_FROM_MJ = {v: k for k, v in _MJ_GEOM.items()}
_AXES = "xyz"

PHC_BODY_ALIASES: dict[str, str] = {
    "Torso": "Spine1",
    "Spine": "Spine2",
    "Chest": "Spine3",
    "L_Toe": "L_Foot",
    "R_Toe": "R_Foot",
    "L_Thorax": "L_Collar",
    "R_Thorax": "R_Collar",
}
"""PHC's body names that differ from SMPL's joint names, mapped to SMPL's."""

PHC_CONTACT_EXCLUDES: tuple[tuple[str, str], ...] = (
    ("Spine1", "Spine3"),
    ("Head", "Spine3"),
    ("R_Knee", "R_Foot"),
    ("R_Knee", "L_Ankle"),
    ("R_Knee", "L_Foot"),
    ("L_Knee", "L_Foot"),
    ("L_Knee", "R_Ankle"),
    ("L_Knee", "R_Foot"),
    ("L_Shoulder", "Spine3"),
    ("R_Shoulder", "Spine3"),
)
"""The contact exclusions of PHC's SMPL humanoid, with SMPL names (pass to :func:`to_mjcf`).

Parent/child pairs need none: MuJoCo filters contacts between a body and its parent by default.
"""


def _f(v) -> str:
    return " ".join(f"{float(x):.9g}" for x in np.ravel(v))


def to_mjcf(
    spec: BodySpec,
    timestep: float = 1.0 / 480.0,
    root_height: float | None = None,
    floor: bool = True,
    joint_limits: bool = False,
    model_name: str = "warp_physdiff_humanoid",
    actuators: bool = False,
    contact_excludes: Sequence[tuple[str, str]] = (),
) -> str:
    """MuJoCo XML of ``spec``.

    Args:
        spec: the humanoid.
        timestep: MuJoCo's ``option timestep`` [s].
        root_height: initial pelvis height [m]; default puts the lowest rest-pose point on the floor.
        floor: add a ground plane (geom named ``floor``).
        joint_limits: write each ball joint's cone limit ``range="0 theta"`` with theta the largest
            of its per-axis limits (MuJoCo ball joints take only a cone; see ``docs/body.md``).
        model_name: the ``<mujoco model=...>`` attribute.
        actuators: add three ``motor`` actuators per ball joint, named ``NAME_x``, ``NAME_y``,
            ``NAME_z`` (torque [N m] about the child body's X, Y, Z axis, ``gear`` 1), each with
            ``ctrlrange`` +- the joint's torque limit; in depth-first body order.
        contact_excludes: pairs of body names whose contacts MuJoCo should ignore, for example
            :data:`PHC_CONTACT_EXCLUDES`.
    """
    if root_height is None:
        root_height = -spec.lowest_rest_point()
    for pair in contact_excludes:
        if len(pair) != 2 or any(n not in spec.names for n in pair):
            raise ValueError(f"contact_excludes: expected pairs of body names of the spec, got {pair!r}")
    children: dict[int, list[int]] = {i: [] for i in range(spec.num_bodies)}
    for i, p in enumerate(spec.parents):
        if p >= 0:
            children[int(p)].append(i)
    geoms_of: dict[int, list] = {i: [] for i in range(spec.num_bodies)}
    for g in spec.geoms:
        geoms_of[g.body].append(g)

    lines = [
        f"<mujoco model={quoteattr(model_name)}>",
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{timestep:.9g}" gravity="0 0 -9.81" integrator="Euler"/>',
        "  <worldbody>",
    ]
    if floor:
        lines.append('    <geom name="floor" type="plane" size="50 50 0.1" pos="0 0 0"/>')
    motors: list[str] = []

    def body_xml(b: int, depth: int) -> None:
        ind = "  " * depth
        name = spec.names[b]
        pos = np.array([0.0, 0.0, root_height]) if spec.parents[b] < 0 else spec.offsets[b]
        lines.append(f"{ind}<body name={quoteattr(name)} pos=\"{_f(pos)}\">")
        I = spec.inertia[b]
        lines.append(
            f"{ind}  <inertial pos=\"{_f(spec.com[b])}\" mass=\"{spec.mass[b]:.9g}\" "
            f"fullinertia=\"{_f([I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]])}\"/>"
        )
        if spec.parents[b] < 0:
            lines.append(f"{ind}  <freejoint name={quoteattr(name)}/>")
        else:
            attrs = f'type="ball" armature="{spec.armature[b]:.9g}" damping="{spec.damping[b]:.9g}"'
            if joint_limits:
                theta = float(np.max(np.abs(spec.joint_range[b])))
                theta = min(theta, np.pi)
                attrs += f' limited="true" range="0 {theta:.9g}"'
            lines.append(f"{ind}  <joint name={quoteattr(name)} {attrs}/>")
            for k in range(3):
                gear = np.zeros(6)
                gear[k] = 1.0
                tl = float(spec.torque_limit[b])
                motors.append(
                    f"    <motor name={quoteattr(f'{name}_{_AXES[k]}')} joint={quoteattr(name)} "
                    f"gear=\"{_f(gear)}\" ctrllimited=\"true\" ctrlrange=\"{-tl:.9g} {tl:.9g}\"/>"
                )
        for k, g in enumerate(geoms_of[b]):
            size = g.size[:1] if g.type == GeomType.SPHERE else (g.size[:2] if g.type == GeomType.CAPSULE else g.size)
            # density is informative only: the explicit <inertial> above sets the body's mass
            lines.append(
                f"{ind}  <geom name={quoteattr(f'{name}_{k}' if k else name)} type=\"{_MJ_GEOM[g.type]}\" "
                f"size=\"{_f(size)}\" pos=\"{_f(g.pos)}\" quat=\"{_f(g.quat)}\" "
                f"friction=\"{g.friction:.9g} 0.005 0.0001\" density=\"{g.density:.9g}\"/>"
            )
        for c in children[b]:
            body_xml(c, depth + 1)
        lines.append(f"{ind}</body>")

    root = int(np.flatnonzero(np.asarray(spec.parents) < 0)[0])
    body_xml(root, 2)
    lines.append("  </worldbody>")
    if actuators and motors:
        lines += ["  <actuator>", *motors, "  </actuator>"]
    if contact_excludes:
        lines.append("  <contact>")
        lines += [f"    <exclude body1={quoteattr(a)} body2={quoteattr(b)}/>" for a, b in contact_excludes]
        lines.append("  </contact>")
    lines.append("  <custom>")
    for b, name in enumerate(spec.names):
        data = [spec.kp[b], spec.kd[b], spec.torque_limit[b], *np.ravel(spec.joint_range[b])]
        lines.append(f"    <numeric name={quoteattr('joint_params:' + name)} data=\"{_f(data)}\"/>")
    lines += ["  </custom>", "</mujoco>", ""]
    return "\n".join(lines)


# ------------------------------------------------------------------------------------ import


def _floats(el: ET.Element, attr: str, n: int | None, default=None, where: str = "") -> np.ndarray | None:
    raw = el.get(attr)
    if raw is None:
        return None if default is None else np.asarray(default, dtype=np.float64)
    try:
        v = np.array([float(x) for x in raw.split()], dtype=np.float64)
    except ValueError:
        raise ValueError(f"{where}: attribute {attr}={raw!r} is not a list of numbers") from None
    if n is not None and v.size != n:
        raise ValueError(f"{where}: attribute {attr} expected {n} numbers, got {v.size}")
    return v


def _orientation(el: ET.Element, where: str, angle_scale: float) -> np.ndarray:
    """Orientation of a body / geom / inertial element as a w-x-y-z quaternion (file's frame)."""
    given = [a for a in ("quat", "axisangle", "zaxis", "euler", "xyaxes") if el.get(a) is not None]
    if len(given) > 1:
        raise ValueError(f"{where}: more than one orientation attribute ({', '.join(given)})")
    if not given:
        return np.array([1.0, 0.0, 0.0, 0.0])
    kind = given[0]
    if kind == "quat":
        q = _floats(el, "quat", 4, where=where)
        n = np.linalg.norm(q)
        if n < 1e-12:
            raise ValueError(f"{where}: quat has zero length")
        return q / n
    if kind == "axisangle":
        aa = _floats(el, "axisangle", 4, where=where)
        n = np.linalg.norm(aa[:3])
        if n < 1e-12:
            raise ValueError(f"{where}: axisangle has a zero axis")
        return rot.quat_from_axis_angle(aa[:3] / n, aa[3] * angle_scale)
    if kind == "zaxis":
        z = _floats(el, "zaxis", 3, where=where)
        return capsule_from_to(np.zeros(3), z)[1]
    raise ValueError(f"{where}: orientation attribute {kind!r} is not supported; use quat, axisangle or zaxis")


class _Frame:
    """The file's frame -> ours: vectors v -> M v, rotations R -> M R."""

    def __init__(self, up_axis: str):
        self.M = np.eye(3)[[2, 0, 1]] if up_axis == "y" else np.eye(3)

    def vec(self, v: np.ndarray) -> np.ndarray:
        return self.M @ np.asarray(v, dtype=np.float64)

    def rotation(self, q: np.ndarray) -> np.ndarray:
        return self.M @ rot.quat_to_matrix(np.asarray(q, dtype=np.float64))


def _read_text(xml_or_path) -> str:
    if isinstance(xml_or_path, (str, os.PathLike)):
        s = os.fspath(xml_or_path)
        if s.lstrip().startswith("<"):
            return s
        p = Path(s)
        if not p.is_file():
            raise ValueError(f"xml_or_path: expected MJCF text or the path of an MJCF file, no file at {s!r}")
        return p.read_text()
    raise ValueError(f"xml_or_path: expected MJCF text or a path, got {type(xml_or_path).__name__}")


def _smpl_name(name: str | None, where: str) -> str:
    if name is None:
        raise ValueError(f"{where}: body without a name; expected SMPL joint names {skeleton.SMPL_JOINT_NAMES}")
    n = PHC_BODY_ALIASES.get(name, name)
    if n not in skeleton.SMPL_JOINT_NAMES:
        raise ValueError(f"body {name!r}: not an SMPL joint name; expected one of {skeleton.SMPL_JOINT_NAMES} "
                         f"(or PHC's {tuple(PHC_BODY_ALIASES)})")
    return n


def from_mjcf(xml_or_path, up_axis: str = "z") -> BodySpec:
    """Read an SMPL humanoid from MJCF text or a file into a :class:`BodySpec` (Z up, SMPL order).

    Supported: one body tree under ``<worldbody>`` with SMPL's 24 body names and tree, a free
    root joint, and per other body either one ``ball`` joint or three ``hinge`` joints about the
    body's coordinate axes; ``sphere``, ``capsule`` (``size`` or ``fromto``) and ``box`` geoms;
    ``<inertial>`` elements (``diaginertia`` or ``fullinertia``), else mass and inertia from the
    geoms' densities (default 1000 kg/m^3, MuJoCo's rule); the main ``<default>`` joint and geom
    attributes; ``<compiler angle>``.

    What MJCF does not hold comes from :data:`~warp_physdiff.body.spec.JOINT_DEFAULTS` unless a
    ``joint_params:NAME`` custom numeric (written by :func:`to_mjcf`) gives it: PD gains, torque
    limits and, for ball joints, per-axis ranges (a ball joint's cone limit ``0 theta`` becomes
    +-theta on every axis; an unlimited joint +-pi). A hinge's range is mapped to the body axis
    its ``axis`` points along (sign flipped for a negative axis). With three hinges of different
    armature, the largest is kept. The root body's position is the initial pose, not part of the
    spec: ``offsets[0]`` is 0.

    Args:
        xml_or_path: MJCF text (starting with ``<``) or the path of a file.
        up_axis: ``"z"`` for Z-up files (ours), ``"y"`` for Y-up files such as PHC's, whose
            vectors are converted with :func:`~warp_physdiff.body.skeleton.yup_to_zup`.

    Raises:
        ValueError: naming the element and what was expected, for an unsupported joint or geom
            type, a missing or unknown body name, a tree unlike SMPL's, or malformed numbers.
    """
    if up_axis not in ("z", "y"):
        raise ValueError(f"up_axis: expected 'z' or 'y', got {up_axis!r}")
    text = _read_text(xml_or_path)
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ValueError(f"xml_or_path: not well-formed XML ({exc})") from None
    if root.tag != "mujoco":
        raise ValueError(f"xml_or_path: expected a <mujoco> document, got <{root.tag}>")
    frame = _Frame(up_axis)
    compiler = root.find("compiler")
    angle = "degree" if compiler is None else compiler.get("angle", "degree")
    if angle not in ("degree", "radian"):
        raise ValueError(f"compiler: angle={angle!r}; expected 'degree' or 'radian'")
    ang = np.pi / 180.0 if angle == "degree" else 1.0
    autolimits = compiler is None or compiler.get("autolimits", "true") == "true"
    if compiler is not None and compiler.get("coordinate", "local") != "local":
        raise ValueError(f"compiler: coordinate={compiler.get('coordinate')!r} is not supported; expected 'local'")
    if root.find("include") is not None:
        raise ValueError("include: <include> files are not supported; pass one self-contained MJCF file")

    joint_def: dict[str, str] = {}
    geom_def: dict[str, str] = {}
    for d in root.findall("default"):
        if d.find("default") is not None or d.get("class") not in (None, "main"):
            raise ValueError("default: default classes are not supported; only the main <default>")
        if d.find("joint") is not None:
            joint_def.update(d.find("joint").attrib)
        if d.find("geom") is not None:
            geom_def.update(d.find("geom").attrib)

    custom: dict[str, np.ndarray] = {}
    for c in root.findall("custom"):
        for num in c.findall("numeric"):
            nm = num.get("name", "")
            if nm.startswith("joint_params:"):
                custom[nm.split(":", 1)[1]] = _floats(num, "data", 9, where=f"numeric {nm!r}")

    world = root.find("worldbody")
    if world is None:
        raise ValueError("worldbody: missing; expected one humanoid body tree under <worldbody>")
    tops = world.findall("body")
    if len(tops) != 1:
        raise ValueError(f"worldbody: expected exactly one top-level body (the pelvis), got {len(tops)}")

    names = skeleton.SMPL_JOINT_NAMES
    n = len(names)
    offsets = np.zeros((n, 3))
    parent_of: dict[str, str | None] = {}
    geoms: list[Geom] = []
    inertial: dict[int, tuple[float, np.ndarray, np.ndarray]] = {}
    joint_range = np.tile(np.array([-np.pi, np.pi]), (n, 3, 1))
    armature = np.zeros(n)
    damping = np.zeros(n)

    def attr(el: ET.Element, key: str, defaults: dict[str, str], fallback: str | None = None) -> str | None:
        return el.get(key, defaults.get(key, fallback))

    def visit(el: ET.Element, parent: str | None) -> None:
        raw_name = el.get("name")
        name = _smpl_name(raw_name, "body")
        where = f"body {raw_name!r}"
        if name in parent_of:
            raise ValueError(f"{where}: body {name!r} appears twice")
        parent_of[name] = parent
        b = names.index(name)
        q = _orientation(el, where, ang)
        if not np.allclose(np.abs(q), [1.0, 0.0, 0.0, 0.0], atol=1e-9):
            raise ValueError(f"{where}: rotated body frames are not supported; body frames must be "
                             "parallel to the parent's at rest (no quat/axisangle on <body>)")
        if parent is not None:
            offsets[b] = frame.vec(_floats(el, "pos", 3, default=(0, 0, 0), where=where))
        # joints
        joints = [j for j in el if j.tag in ("joint", "freejoint")]
        kinds = []
        for j in joints:
            jt = "free" if j.tag == "freejoint" else attr(j, "type", joint_def, "hinge")
            kinds.append(jt)
            jw = f"joint {j.get('name')!r} of body {raw_name!r}"
            if jt not in ("free", "ball", "hinge"):
                raise ValueError(f"{jw}: joint type {jt!r} is not supported; expected free, ball or hinge")
            if jt != "free":
                jpos = _floats(j, "pos", 3, default=(0, 0, 0), where=jw)
                if np.linalg.norm(jpos) > 1e-9:
                    raise ValueError(f"{jw}: joints away from the body origin (pos={_f(jpos)}) are not supported")
        if parent is None:
            if kinds != ["free"]:
                raise ValueError(f"{where}: the root body needs exactly one free joint, got {kinds or 'none'}")
        elif kinds == ["ball"]:
            j = joints[0]
            jw = f"joint {j.get('name')!r} of body {raw_name!r}"
            armature[b] = float(attr(j, "armature", joint_def, "0"))
            damping[b] = float(attr(j, "damping", joint_def, "0"))
            r = _floats(j, "range", 2, where=jw)
            if r is None and "range" in joint_def:
                r = np.array([float(x) for x in joint_def["range"].split()])
            limited = attr(j, "limited", joint_def, "auto")
            if r is not None and (limited == "true" or (limited == "auto" and autolimits)):
                theta = float(r[1]) * ang
                joint_range[b] = np.array([-theta, theta])
        elif kinds == ["hinge"] * 3:
            used = set()
            arm = []
            for j in joints:
                jw = f"joint {j.get('name')!r} of body {raw_name!r}"
                axis = frame.vec(_floats(j, "axis", 3, default=(0, 0, 1), where=jw))
                axis = axis / np.linalg.norm(axis)
                k = int(np.argmax(np.abs(axis)))
                if abs(abs(axis[k]) - 1.0) > 1e-6 or k in used:
                    raise ValueError(f"{jw}: hinge triples must turn about the body's three coordinate "
                                     f"axes, one each; got axis {_f(axis)}")
                used.add(k)
                arm.append(float(attr(j, "armature", joint_def, "0")))
                damping[b] = max(damping[b], float(attr(j, "damping", joint_def, "0")))
                r = _floats(j, "range", 2, where=jw)
                if r is None and "range" in joint_def:
                    r = np.array([float(x) for x in joint_def["range"].split()])
                limited = attr(j, "limited", joint_def, "auto")
                if r is not None and (limited == "true" or (limited == "auto" and autolimits)):
                    lo, hi = float(r[0]) * ang, float(r[1]) * ang
                    joint_range[b, k] = [lo, hi] if axis[k] > 0 else [-hi, -lo]
                armature[b] = max(arm)
        else:
            raise ValueError(f"{where}: expected one ball joint or three hinge joints, got {kinds or 'none'}")
        # inertial
        ine = el.find("inertial")
        if ine is not None:
            iw = f"inertial of body {raw_name!r}"
            m = _floats(ine, "mass", 1, where=iw)
            if m is None:
                raise ValueError(f"{iw}: missing mass")
            com = frame.vec(_floats(ine, "pos", 3, default=(0, 0, 0), where=iw))
            full = _floats(ine, "fullinertia", 6, where=iw)
            if full is not None:
                I = np.array([[full[0], full[3], full[4]], [full[3], full[1], full[5]], [full[4], full[5], full[2]]])
                R = frame.M
            else:
                diag = _floats(ine, "diaginertia", 3, where=iw)
                if diag is None:
                    raise ValueError(f"{iw}: expected diaginertia or fullinertia")
                I = np.diag(diag)
                R = frame.rotation(_orientation(ine, iw, ang))
            inertial[b] = (float(m[0]), com, R @ I @ R.T)
        # geoms
        for k, g in enumerate(el.findall("geom")):
            gw = f"geom {g.get('name', k)!r} of body {raw_name!r}"
            gt = attr(g, "type", geom_def, "sphere")
            if gt not in _GEOM_FROM_MJ:
                raise ValueError(f"{gw}: geom type {gt!r} is not supported; expected sphere, capsule or box")
            gtype = _GEOM_FROM_MJ[gt]
            size = _floats(g, "size", None, where=gw)
            if size is None and "size" in geom_def:
                size = np.array([float(x) for x in geom_def["size"].split()])
            if size is None:
                raise ValueError(f"{gw}: missing size")
            fric = float(attr(g, "friction", geom_def, "1").split()[0])
            fromto = _floats(g, "fromto", 6, where=gw)
            if fromto is not None:
                if gtype != GeomType.CAPSULE:
                    raise ValueError(f"{gw}: fromto is supported for capsules only")
                pos, quat, half = capsule_from_to(frame.vec(fromto[:3]), frame.vec(fromto[3:]))
                gsize = np.array([size[0], half, 0.0])
            else:
                pos = frame.vec(_floats(g, "pos", 3, default=(0, 0, 0), where=gw))
                R = frame.rotation(_orientation(g, gw, ang))
                need = {GeomType.SPHERE: 1, GeomType.CAPSULE: 2, GeomType.BOX: 3}[gtype]
                if size.size < need:
                    raise ValueError(f"{gw}: {gt} needs {need} size numbers, got {size.size}")
                gsize = np.zeros(3)
                gsize[:need] = size[:need]
                perm = np.abs(np.round(R))
                if gtype == GeomType.SPHERE:
                    R = np.eye(3)
                elif gtype == GeomType.BOX and np.allclose(np.abs(R), perm, atol=1e-9):
                    # a box turned by a signed permutation is the axis-aligned box with permuted extents
                    gsize = perm @ gsize
                    R = np.eye(3)
                quat = rot.matrix_to_quat(R)
            vol = _geom_volume(gtype, gsize)
            density = float(attr(g, "density", geom_def, "1000"))
            gm = attr(g, "mass", geom_def)
            if gm is not None and float(gm) > 0:
                density = float(gm) / vol
            geoms.append(Geom(b, gtype, gsize, pos, quat, density, fric))
        for child in el.findall("body"):
            visit(child, name)

    visit(tops[0], None)
    geoms.sort(key=lambda g: g.body)  # SMPL body order, file order within a body
    missing = [nm for nm in names if nm not in parent_of]
    if missing:
        raise ValueError(f"xml_or_path: missing bodies {missing}; expected all SMPL joint names {names}")
    for i, nm in enumerate(names):
        p = skeleton.SMPL_PARENTS[i]
        expect = None if p < 0 else names[p]
        if parent_of[nm] != expect:
            raise ValueError(f"body {nm!r}: parent is {parent_of[nm]!r}, expected {expect!r} (SMPL's tree)")

    mass = np.zeros(n)
    com = np.zeros((n, 3))
    inertia = np.zeros((n, 3, 3))
    for b in range(n):
        if b in inertial:
            mass[b], com[b], inertia[b] = inertial[b]
            continue
        own = [replace(g, body=0) for g in geoms if g.body == b]
        if not own:
            raise ValueError(f"body {names[b]!r}: no <inertial> and no geoms, so no mass")
        m1, c1, i1 = _inertia_from_geoms(own, 1)
        mass[b], com[b], inertia[b] = m1[0], c1[0], i1[0]

    kp = np.array([JOINT_DEFAULTS[nm][0] for nm in names], dtype=np.float64)
    kd = np.array([JOINT_DEFAULTS[nm][1] for nm in names], dtype=np.float64)
    tl = np.array([JOINT_DEFAULTS[nm][2] for nm in names], dtype=np.float64)
    for b, nm in enumerate(names):
        if nm in custom:
            d = custom[nm]
            kp[b], kd[b], tl[b] = d[:3]
            joint_range[b] = d[3:].reshape(3, 2)
    return BodySpec(
        names=names,
        parents=np.array(skeleton.SMPL_PARENTS),
        offsets=offsets,
        mass=mass,
        com=com,
        inertia=inertia,
        geoms=tuple(geoms),
        kp=kp,
        kd=kd,
        torque_limit=tl,
        joint_range=joint_range,
        armature=armature,
        damping=damping,
    )


def _geom_volume(t: GeomType, size: np.ndarray) -> float:
    if t == GeomType.SPHERE:
        return 4.0 / 3.0 * np.pi * size[0] ** 3
    if t == GeomType.BOX:
        return 8.0 * size[0] * size[1] * size[2]
    r, h = size[0], size[1]
    return np.pi * r * r * 2.0 * h + 4.0 / 3.0 * np.pi * r**3
