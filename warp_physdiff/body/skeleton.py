"""The SMPL skeleton: joint names, the kinematic tree, rest offsets and the orders used in the project.

This is the project's one skeleton definition; every other module imports it.

Frames and units
----------------
World frame: **Z up**, X forward (the rest pose faces +X), Y to the character's left; metres.
Every body frame is parallel to the world frame in the rest pose (SMPL's zero pose, a T-pose),
so a joint's local rotation is the rotation of its body relative to its parent's body, and the
rest offsets are plain translations in the parent's frame.

SMPL's own files are Y up with the body facing +Z and its left along +X. We map a Y-up vector
``(x, y, z)`` to ours as ``(z, x, y)`` (a proper rotation: a cyclic permutation of the axes);
:func:`yup_to_zup` and :func:`zup_to_yup` do it.

Orders
------
*SMPL order* (``SMPL_JOINT_NAMES``) is the order of SMPL's joints, used by :class:`Motion` and by
the HumanML3D features (whose 22 joints are SMPL's first 22). *Depth-first order*
(``DFS_JOINT_NAMES``) is the order of bodies in the simulator and in the exported MJCF (MuJoCo
numbers bodies depth first). ``SMPL_TO_DFS[i]`` is the depth-first index of SMPL joint ``i``;
``DFS_TO_SMPL[k]`` the SMPL index of depth-first body ``k``; so ``x_dfs = x_smpl[DFS_TO_SMPL]``
and ``x_smpl = x_dfs[SMPL_TO_DFS]``.

Rest offsets
------------
The SMPL neutral mean-shape rest offsets, taken from PHC's SMPL humanoid (Carnegie Mellon
University / NVIDIA, BSD-3-Clause-Clear licence; see ``docs/body.md``), converted to Z up and made
left/right symmetric (the mean of each left offset and the mirror image of its right twin), so
that mirroring a motion is exact.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "NUM_JOINTS",
    "SMPL_JOINT_NAMES",
    "SMPL_PARENTS",
    "DFS_JOINT_NAMES",
    "DFS_PARENTS",
    "SMPL_TO_DFS",
    "DFS_TO_SMPL",
    "MIRROR_SMPL",
    "HUMANML3D_NUM_JOINTS",
    "LEFT_FOOT_JOINTS",
    "RIGHT_FOOT_JOINTS",
    "REST_OFFSETS",
    "PHC_REST_OFFSETS_YUP",
    "yup_to_zup",
    "zup_to_yup",
    "mirror_vectors",
    "symmetrize_offsets",
    "rest_joint_positions",
]

NUM_JOINTS = 24
"""Number of SMPL joints (= simulated bodies)."""

SMPL_JOINT_NAMES: tuple[str, ...] = (
    "Pelvis", "L_Hip", "R_Hip", "Spine1", "L_Knee", "R_Knee", "Spine2", "L_Ankle", "R_Ankle",
    "Spine3", "L_Foot", "R_Foot", "Neck", "L_Collar", "R_Collar", "Head", "L_Shoulder",
    "R_Shoulder", "L_Elbow", "R_Elbow", "L_Wrist", "R_Wrist", "L_Hand", "R_Hand",
)
"""SMPL's 24 joint names in SMPL order."""

SMPL_PARENTS: tuple[int, ...] = (
    -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21,
)
"""Parent of each joint in SMPL order (-1 for the root)."""

HUMANML3D_NUM_JOINTS = 22
"""HumanML3D uses SMPL's first 22 joints (no hands)."""


def _depth_first(parents: tuple[int, ...]) -> list[int]:
    children: dict[int, list[int]] = {i: [] for i in range(len(parents))}
    for i, p in enumerate(parents):
        if p >= 0:
            children[p].append(i)
    # Legs first (left, right), then the spine: the order of PHC's and MuJoCo's humanoid files.
    order: list[int] = []

    def visit(i: int) -> None:
        order.append(i)
        for c in children[i]:
            visit(c)

    visit(parents.index(-1))
    return order


DFS_TO_SMPL: np.ndarray = np.array(_depth_first(SMPL_PARENTS), dtype=np.int64)
"""SMPL index of each body in depth-first (simulator / MJCF) order, shape (24,)."""
SMPL_TO_DFS: np.ndarray = np.argsort(DFS_TO_SMPL)
"""Depth-first index of each SMPL joint, shape (24,)."""
DFS_JOINT_NAMES: tuple[str, ...] = tuple(SMPL_JOINT_NAMES[i] for i in DFS_TO_SMPL)
"""Joint names in depth-first order."""
DFS_PARENTS: tuple[int, ...] = tuple(
    -1 if SMPL_PARENTS[i] < 0 else int(SMPL_TO_DFS[SMPL_PARENTS[i]]) for i in DFS_TO_SMPL
)
"""Parent of each body in depth-first order (-1 for the root); every parent precedes its child."""


def _mirror_index(names: tuple[str, ...]) -> np.ndarray:
    out = []
    for n in names:
        if n.startswith("L_"):
            out.append(names.index("R_" + n[2:]))
        elif n.startswith("R_"):
            out.append(names.index("L_" + n[2:]))
        else:
            out.append(names.index(n))
    return np.array(out, dtype=np.int64)


MIRROR_SMPL: np.ndarray = _mirror_index(SMPL_JOINT_NAMES)
"""For each SMPL joint, the index of its left/right twin (itself on the midline), shape (24,)."""

LEFT_FOOT_JOINTS = (SMPL_JOINT_NAMES.index("L_Ankle"), SMPL_JOINT_NAMES.index("L_Foot"))
RIGHT_FOOT_JOINTS = (SMPL_JOINT_NAMES.index("R_Ankle"), SMPL_JOINT_NAMES.index("R_Foot"))


def yup_to_zup(v):
    """Map vectors from SMPL's Y-up frame (x left, y up, z forward) to ours (X fwd, Y left, Z up).

    ``v``: array of shape (..., 3); returns the same shape: ``(x, y, z) -> (z, x, y)``.
    """
    v = np.asarray(v)
    return v[..., [2, 0, 1]]


def zup_to_yup(v):
    """Inverse of :func:`yup_to_zup`: ``(X, Y, Z) -> (Y, Z, X)``, shape (..., 3)."""
    v = np.asarray(v)
    return v[..., [1, 2, 0]]


def mirror_vectors(v):
    """Reflect vectors (..., 3) in the sagittal plane of our Z-up frame (negate Y, the lateral axis)."""
    v = np.array(v, dtype=np.float64, copy=True)
    v[..., 1] = -v[..., 1]
    return v


# PHC's SMPL humanoid (mean shape), body positions relative to the parent body, Y up, metres,
# in SMPL order.  Source: PHC `phc_smpl_humanoid.xml` (BSD-3-Clause-Clear, CMU / NVIDIA).
PHC_REST_OFFSETS_YUP: np.ndarray = np.array(
    [
        [0.0, 0.0, 0.0],  # Pelvis (root: no offset)
        [0.0695, -0.0914, -0.0068],  # L_Hip
        [-0.0677, -0.0905, -0.0043],  # R_Hip
        [-0.0025, 0.1090, -0.0267],  # Spine1 (PHC "Torso")
        [0.0343, -0.3752, -0.0045],  # L_Knee
        [-0.0383, -0.3826, -0.0089],  # R_Knee
        [0.0055, 0.1352, 0.0011],  # Spine2 (PHC "Spine")
        [-0.0136, -0.3980, -0.0437],  # L_Ankle
        [0.0158, -0.3984, -0.0423],  # R_Ankle
        [0.0015, 0.0529, 0.0254],  # Spine3 (PHC "Chest")
        [0.0264, -0.0558, 0.1193],  # L_Foot (PHC "L_Toe")
        [-0.0254, -0.0481, 0.1233],  # R_Foot
        [-0.0028, 0.2139, -0.0429],  # Neck
        [0.0788, 0.1217, -0.0341],  # L_Collar (PHC "L_Thorax")
        [-0.0818, 0.1188, -0.0386],  # R_Collar
        [0.0052, 0.0650, 0.0513],  # Head
        [0.0910, 0.0305, -0.0089],  # L_Shoulder
        [-0.0960, 0.0326, -0.0091],  # R_Shoulder
        [0.2596, -0.0128, -0.0275],  # L_Elbow
        [-0.2537, -0.0133, -0.0214],  # R_Elbow
        [0.2492, 0.0090, -0.0012],  # L_Wrist
        [-0.2553, 0.0078, -0.0056],  # R_Wrist
        [0.0840, -0.0082, -0.0149],  # L_Hand
        [-0.0846, -0.0061, -0.0103],  # R_Hand
    ],
    dtype=np.float64,
)
"""PHC's rest offsets as published (Y up, SMPL order, not symmetric), shape (24, 3) [m]."""


def symmetrize_offsets(offsets_zup: np.ndarray) -> np.ndarray:
    """Make Z-up offsets (24, 3) in SMPL order left/right symmetric.

    Each left/right pair becomes the mean of the left offset and the mirror image of the right
    one (and the right the mirror of that); midline joints get a lateral (Y) component of 0.
    """
    off = np.asarray(offsets_zup, dtype=np.float64)
    if off.shape != (NUM_JOINTS, 3):
        raise ValueError(f"offsets_zup: expected shape ({NUM_JOINTS}, 3), got {off.shape}")
    out = off.copy()
    for i, j in enumerate(MIRROR_SMPL):
        if i == j:
            out[i, 1] = 0.0
        else:
            out[i] = 0.5 * (off[i] + mirror_vectors(off[j]))
    return out


REST_OFFSETS: np.ndarray = symmetrize_offsets(yup_to_zup(PHC_REST_OFFSETS_YUP))
"""Default rest offsets: each joint's position in its parent's frame, Z up, symmetric,
SMPL order, shape (24, 3) [m]."""
REST_OFFSETS.setflags(write=False)


def rest_joint_positions(offsets: np.ndarray = REST_OFFSETS) -> np.ndarray:
    """World joint positions of the rest pose with the pelvis at the origin, (24, 3) [m], SMPL order."""
    offsets = np.asarray(offsets, dtype=np.float64)
    pos = np.zeros_like(offsets)
    for i, p in enumerate(SMPL_PARENTS):
        if p >= 0:
            pos[i] = pos[p] + offsets[i]
    return pos
