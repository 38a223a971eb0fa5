"""Single rigid bodies as :class:`~warp_physdiff.body.spec.BodySpec` (one free body, no joints).

Used to check the contact model on simple shapes and to drop props; the simulator runs them with
the same kernels as the humanoid (``q`` (N, 7), ``qd`` (N, 6)).
"""

from __future__ import annotations

import numpy as np

from ..body.geometry import Geom, geom_mass_inertia
from ..body.spec import BodySpec
from ..motion import rotations as rot

__all__ = ["rigid_body_spec"]


def rigid_body_spec(geom: Geom, name: str = "body") -> BodySpec:
    """A one-body :class:`BodySpec` of ``geom`` (its ``body`` field must be 0): mass and inertia
    from the geom's density, body origin at the body frame origin, no actuation."""
    if not isinstance(geom, Geom):
        raise ValueError(f"geom: expected a Geom, got {type(geom).__name__}")
    if geom.body != 0:
        raise ValueError(f"geom.body: expected 0 (the only body), got {geom.body}")
    m, i_local = geom_mass_inertia(geom)
    R = rot.quat_to_matrix(np.asarray(geom.quat, dtype=np.float64))
    z1 = np.zeros(1)
    return BodySpec(
        names=(name,),
        parents=np.array([-1]),
        offsets=np.zeros((1, 3)),
        mass=np.array([m]),
        com=np.asarray(geom.pos, dtype=np.float64)[None],
        inertia=(R @ i_local @ R.T)[None],
        geoms=(geom,),
        kp=z1.copy(),
        kd=z1.copy(),
        torque_limit=z1.copy(),
        joint_range=np.zeros((1, 3, 2)),
        armature=z1.copy(),
        damping=z1.copy(),
    )
