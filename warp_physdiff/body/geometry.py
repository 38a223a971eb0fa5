"""Collision geometry of the humanoid: spheres, capsules and boxes, one or more per body.

Every geom is given in its body's frame (Z up at rest, see :mod:`warp_physdiff.body.skeleton`):
``pos`` is the geom centre [m], ``quat`` (w-x-y-z) its orientation, and ``size``:

* sphere: ``(radius, 0, 0)``
* capsule: ``(radius, half_length, 0)``, the segment along the geom's local Z axis
* box: ``(hx, hy, hz)`` half extents along the geom's local axes

The default geometry is PHC's SMPL humanoid (mean shape; CMU / NVIDIA, BSD-3-Clause-Clear, see
``docs/body.md``): pelvis and head spheres, ankle, toe and hand boxes, capsules elsewhere, with
PHC's densities. We convert it to Z up and make it left/right symmetric.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from . import skeleton
from ..motion import rotations as rot

__all__ = ["GeomType", "Geom", "PHC_GEOMS_YUP", "default_geoms", "geom_mass_inertia", "capsule_from_to"]


class GeomType(enum.IntEnum):
    """Closed set of collision shapes (values are used inside Warp kernels)."""

    SPHERE = 0
    CAPSULE = 1
    BOX = 2


@dataclass(frozen=True)
class Geom:
    """One collision shape attached to a body.

    Attributes:
        body: SMPL index of the body it belongs to.
        type: the shape.
        size: shape parameters [m], see the module docstring, shape (3,).
        pos: centre in the body frame [m], shape (3,).
        quat: orientation in the body frame, w-x-y-z, shape (4,).
        density: [kg/m^3], used for the body's mass and inertia.
        friction: Coulomb friction coefficient against the ground (dimensionless).
    """

    body: int
    type: GeomType
    size: np.ndarray
    pos: np.ndarray = field(default_factory=lambda: np.zeros(3))
    quat: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    density: float = 1000.0
    friction: float = 1.0

    def scaled(self, s: float) -> "Geom":
        """A copy with all lengths multiplied by ``s`` (density unchanged)."""
        return Geom(self.body, self.type, self.size * s, self.pos * s, self.quat, self.density, self.friction)


# PHC's geoms, Y up, in the body frame, SMPL order: (type, size or fromto, pos, density).
# capsule rows give (radius, fromto[6]); sphere rows (radius,), box rows (hx, hy, hz) and pos.
PHC_GEOMS_YUP: dict[str, tuple] = {
    "Pelvis": ("sphere", (0.0942,), (0.0, 0.0, 0.0), 4629.6296296296305),
    "L_Hip": ("capsule", (0.0615, 0.0069, -0.0750, -0.0009, 0.0274, -0.3002, -0.0036), None, 2040.816327),
    "R_Hip": ("capsule", (0.0606, -0.0077, -0.0765, -0.0018, -0.0306, -0.3061, -0.0071), None, 2040.816327),
    "Spine1": ("capsule", (0.0769, 0.0025, 0.0608, 0.0005, 0.0030, 0.0743, 0.0006), None, 2040.816327),
    "L_Knee": ("capsule", (0.0541, -0.0027, -0.0796, -0.0087, -0.0109, -0.3184, -0.0350), None, 1234.567901),
    "R_Knee": ("capsule", (0.0541, 0.0032, -0.0797, -0.0085, 0.0126, -0.3187, -0.0338), None, 1234.567901),
    "Spine2": ("capsule", (0.0755, 0.0007, 0.0238, 0.0114, 0.0008, 0.0291, 0.0140), None, 2040.816327),
    "L_Ankle": ("box", (0.0483, 0.0464, 0.085), (0.0233, -0.0239, 0.0242), 449.071569),
    "R_Ankle": ("box", (0.0483, 0.0478, 0.0865), (-0.0212, -0.0174, 0.0256), 434.700981),
    "Spine3": ("capsule", (0.1002, -0.0009, 0.0682, -0.0173, -0.0010, 0.0833, -0.0212), None, 2040.816327),
    "L_Foot": ("box", (0.0478, 0.02, 0.0496), (-0.0030, 0.0055, 0.0248), 423.206892),
    "R_Foot": ("box", (0.0479, 0.0216, 0.0493), (0.0042, 0.0045, 0.0227), 407.384095),
    "Neck": ("capsule", (0.0436, 0.0010, 0.0130, 0.0103, 0.0041, 0.0520, 0.0411), None, 1000.0),
    "L_Collar": ("capsule", (0.0521, 0.0182, 0.0061, -0.0018, 0.0728, 0.0244, -0.0071), None, 1000.0),
    "R_Collar": ("capsule", (0.0511, -0.0192, 0.0065, -0.0018, -0.0768, 0.0260, -0.0073), None, 1000.0),
    "Head": ("sphere", (0.1011,), (0.0, 0.0, 0.0), 1000.0),
    "L_Shoulder": ("capsule", (0.0517, 0.0519, -0.0026, -0.0055, 0.2077, -0.0102, -0.0220), None, 1000.0),
    "R_Shoulder": ("capsule", (0.0531, -0.0507, -0.0027, -0.0043, -0.2030, -0.0107, -0.0171), None, 1000.0),
    "L_Elbow": ("capsule", (0.0405, 0.0498, 0.0018, -0.0002, 0.1994, 0.0072, -0.0009), None, 1000.0),
    "R_Elbow": ("capsule", (0.0408, -0.0511, 0.0016, -0.0011, -0.2042, 0.0062, -0.0044), None, 1000.0),
    "L_Wrist": ("capsule", (0.0318, 0.0168, -0.0016, -0.0030, 0.0672, -0.0065, -0.0120), None, 1000.0),
    "R_Wrist": ("capsule", (0.0326, -0.0169, -0.0012, -0.0021, -0.0677, -0.0049, -0.0083), None, 1000.0),
    "L_Hand": ("box", (0.0585, 0.0158, 0.0538), (0.0493, 0.0010, -0.0058), 400.552564),
    "R_Hand": ("box", (0.0569, 0.0164, 0.0546), (-0.0462, -0.0009, -0.0079), 403.679611),
}
"""PHC's collision geometry as published (Y up, not symmetric), keyed by SMPL joint name."""


def capsule_from_to(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Centre, orientation (w-x-y-z, local Z along a->b) and half length of a capsule segment a-b."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    d = b - a
    length = float(np.linalg.norm(d))
    centre = 0.5 * (a + b)
    if length < 1e-12:
        return centre, np.array([1.0, 0.0, 0.0, 0.0]), 0.0
    z = d / length
    ez = np.array([0.0, 0.0, 1.0])
    c = float(np.dot(ez, z))
    axis = np.cross(ez, z)
    s = float(np.linalg.norm(axis))
    if s < 1e-12:
        quat = np.array([1.0, 0.0, 0.0, 0.0]) if c > 0 else np.array([0.0, 1.0, 0.0, 0.0])
    else:
        quat = rot.quat_from_axis_angle(axis / s, np.arctan2(s, c))
    return centre, quat, 0.5 * length


def _phc_geom_zup(name: str) -> tuple[str, np.ndarray, np.ndarray, float]:
    """(type, size-ish params, pos or fromto, density) of PHC's geom, converted to Z up."""
    kind, params, pos, density = PHC_GEOMS_YUP[name]
    params = np.asarray(params, dtype=np.float64)
    if kind == "capsule":
        ft = np.concatenate([skeleton.yup_to_zup(params[1:4]), skeleton.yup_to_zup(params[4:7])])
        return kind, np.array([params[0]]), ft, density
    if kind == "box":
        # half extents along the body axes permute like vectors (boxes are axis aligned)
        return kind, np.abs(skeleton.yup_to_zup(params)), skeleton.yup_to_zup(np.asarray(pos)), density
    return kind, params, skeleton.yup_to_zup(np.asarray(pos)), density


def default_geoms(symmetric: bool = True) -> list[Geom]:
    """The default humanoid's geoms (one per body), Z up, SMPL body indices.

    With ``symmetric`` (the default), each left/right pair is replaced by the mean of the left
    geom and the mirror image of the right one, and midline geoms get lateral position 0.
    """
    raw = {n: _phc_geom_zup(n) for n in skeleton.SMPL_JOINT_NAMES}
    geoms = []
    for i, name in enumerate(skeleton.SMPL_JOINT_NAMES):
        kind, size, place, density = raw[name]
        if symmetric:
            twin = skeleton.SMPL_JOINT_NAMES[skeleton.MIRROR_SMPL[i]]
            if twin == name:
                place = place.copy()
                if kind == "capsule":
                    place[[1, 4]] = 0.0
                else:
                    place[1] = 0.0
            else:
                _, size2, place2, density2 = raw[twin]
                if kind == "capsule":
                    place2 = np.concatenate([skeleton.mirror_vectors(place2[:3]), skeleton.mirror_vectors(place2[3:])])
                else:
                    place2 = skeleton.mirror_vectors(place2)
                size = 0.5 * (size + size2)
                place = 0.5 * (place + place2)
                density = 0.5 * (density + density2)
        if kind == "capsule":
            centre, quat, half = capsule_from_to(place[:3], place[3:])
            geoms.append(Geom(i, GeomType.CAPSULE, np.array([size[0], half, 0.0]), centre, quat, density))
        elif kind == "box":
            geoms.append(Geom(i, GeomType.BOX, np.asarray(size, dtype=np.float64), place, np.array([1.0, 0, 0, 0]), density))
        else:
            geoms.append(Geom(i, GeomType.SPHERE, np.array([size[0], 0.0, 0.0]), place, np.array([1.0, 0, 0, 0]), density))
    return geoms


def geom_mass_inertia(g: Geom) -> tuple[float, np.ndarray]:
    """Mass [kg] and inertia tensor about the geom centre in the geom's own frame [kg m^2], (3, 3).

    Capsules are a cylinder plus two hemispheres (MuJoCo's formula), so masses agree with
    MuJoCo's ``density`` attribute for the same shapes.
    """
    rho = g.density
    if g.type == GeomType.SPHERE:
        r = g.size[0]
        m = rho * 4.0 / 3.0 * np.pi * r**3
        return m, np.eye(3) * 0.4 * m * r * r
    if g.type == GeomType.BOX:
        hx, hy, hz = g.size
        m = rho * 8.0 * hx * hy * hz
        return m, np.diag([m / 3.0 * (hy**2 + hz**2), m / 3.0 * (hx**2 + hz**2), m / 3.0 * (hx**2 + hy**2)])
    r, h = g.size[0], g.size[1]
    m_cyl = rho * np.pi * r * r * 2.0 * h
    m_hs = rho * 2.0 / 3.0 * np.pi * r**3  # one hemisphere
    m = m_cyl + 2.0 * m_hs
    # cylinder about its centre
    i_axial = 0.5 * m_cyl * r * r
    i_perp = m_cyl * (3.0 * r * r + 4.0 * h * h) / 12.0
    # hemispheres: axial 2/5 m r^2; perpendicular about own centroid 83/320 m r^2, shifted by h + 3r/8
    i_axial += 2.0 * 0.4 * m_hs * r * r
    d = h + 3.0 * r / 8.0
    i_perp += 2.0 * (83.0 / 320.0 * m_hs * r * r + m_hs * d * d)
    return m, np.diag([i_perp, i_perp, i_axial])
