"""MuJoCo XML (MJCF) for a :class:`~warp_physdiff.body.spec.BodySpec`.

:func:`to_mjcf` writes the same model the simulator runs: bodies nested in depth-first order
(so MuJoCo's body numbering is our simulator's), a free root joint, one ``ball`` joint per other
body, explicit ``<inertial>`` elements (MuJoCo does not recompute mass from the geoms), Z up with
gravity -9.81 m/s^2 along Z, and a ground plane. The generalized coordinates of the compiled
model are therefore ours: ``qpos`` (99,) = root position, root quaternion, 23 joint quaternions
(all w-x-y-z) and ``qvel`` (75,) = root linear velocity (world frame), root angular velocity
(body frame), joint angular velocities (child frame).
"""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

import numpy as np

from . import skeleton
from .geometry import GeomType
from .spec import BodySpec

__all__ = ["to_mjcf"]

_MJ_GEOM = {GeomType.SPHERE: "sphere", GeomType.CAPSULE: "capsule", GeomType.BOX: "box"}


def _f(v) -> str:
    return " ".join(f"{float(x):.9g}" for x in np.ravel(v))


def to_mjcf(
    spec: BodySpec,
    timestep: float = 1.0 / 480.0,
    root_height: float | None = None,
    floor: bool = True,
    joint_limits: bool = False,
    model_name: str = "warp_physdiff_humanoid",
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
    """
    if root_height is None:
        root_height = -spec.lowest_rest_point()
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
        for k, g in enumerate(geoms_of[b]):
            size = g.size[:1] if g.type == GeomType.SPHERE else (g.size[:2] if g.type == GeomType.CAPSULE else g.size)
            lines.append(
                f"{ind}  <geom name={quoteattr(f'{name}_{k}' if k else name)} type=\"{_MJ_GEOM[g.type]}\" "
                f"size=\"{_f(size)}\" pos=\"{_f(g.pos)}\" quat=\"{_f(g.quat)}\" "
                f"friction=\"{g.friction:.9g} 0.005 0.0001\" mass=\"0\"/>"
            )
        for c in children[b]:
            body_xml(c, depth + 1)
        lines.append(f"{ind}</body>")

    root = int(np.flatnonzero(np.asarray(spec.parents) < 0)[0])
    body_xml(root, 2)
    lines += ["  </worldbody>", "</mujoco>", ""]
    return "\n".join(lines)
