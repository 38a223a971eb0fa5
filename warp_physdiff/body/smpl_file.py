"""Bodies from a user's SMPL model file and shape coefficients (``betas``).

The project ships no SMPL model (its licence forbids redistribution); a user who has one passes
its ``.npz`` form: ``v_template`` (V, 3), ``J_regressor`` (24, V), ``shapedirs`` (V, 3, B) and
``kintree_table`` (2, 24) (the keys of SMPL's own files; the ``.pkl`` originals need ``chumpy``,
convert them to ``.npz`` first). SMPL files are **Y up**; we convert with
:func:`~warp_physdiff.body.skeleton.yup_to_zup`.

How the body is made
--------------------
1. Shaped vertices ``v = v_template + shapedirs @ betas``; joints ``J = J_regressor @ v``; rest
   offsets ``J[i] - J[parent(i)]`` (optionally made left/right symmetric).
2. Geometry: the default geoms (PHC's, made for the default skeleton) are **re-mapped per
   segment**. Each body with children has a main segment (to its only child; the pelvis to
   Spine1, Spine3 to the Neck). Its geoms are rotated with the segment from the default direction
   to the new one, stretched by the length ratio along it and by a *girth ratio* across it.
   The girth ratio is measured on the meshes: the median distance of the body's vertices (those
   nearest to its segment, in the middle 60% of its length) to the segment, shaped over template.
   Leaf bodies (head, hands, toes) scale uniformly by their girth ratio (distances to the joint).
   So ``betas = 0`` gives back the default geoms on the file's own skeleton, and a shape that
   scales the whole mesh scales every geom alike.
3. :func:`~warp_physdiff.body.spec.build_body` computes masses from the densities and applies the
   :class:`~warp_physdiff.body.spec.BodyParams` on top.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import skeleton
from .geometry import Geom, GeomType, capsule_from_to, default_geoms
from .spec import BodyParams, BodySpec, build_body
from ..motion import rotations as rot

__all__ = ["SmplModel", "load_smpl_model", "smpl_joints", "smpl_vertices", "body_from_smpl"]

_MAIN_CHILD = {"Pelvis": "Spine1", "Spine3": "Neck"}


@dataclass(frozen=True)
class SmplModel:
    """The parts of an SMPL model file a body needs (Y up, metres, SMPL joint order).

    Attributes:
        v_template: mean-shape vertices [m], (V, 3).
        j_regressor: joint regressor, (24, V).
        shapedirs: shape blend shapes [m per unit beta], (V, 3, B).
        parents: parent of each joint from ``kintree_table`` (-1 for the root), (24,).
    """

    v_template: np.ndarray
    j_regressor: np.ndarray
    shapedirs: np.ndarray
    parents: np.ndarray

    @property
    def num_betas(self) -> int:
        return int(self.shapedirs.shape[2])


def load_smpl_model(path: str | os.PathLike) -> SmplModel:
    """Read an SMPL model ``.npz`` (keys ``v_template``, ``J_regressor``, ``shapedirs``, ``kintree_table``)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"path: no SMPL model file at {str(path)!r}")
    try:
        z = np.load(path, allow_pickle=False)
    except Exception as exc:
        raise ValueError(f"path: {str(path)!r} is not an .npz file ({exc})") from None
    with z:
        for key in ("v_template", "J_regressor", "shapedirs", "kintree_table"):
            if key not in z:
                raise ValueError(f"{path.name}: missing key {key!r}; expected an SMPL model .npz with keys "
                                 "v_template, J_regressor, shapedirs, kintree_table")
        arrays = {}
        for key in ("v_template", "J_regressor", "shapedirs", "kintree_table"):
            try:
                arrays[key] = np.asarray(z[key])
            except ValueError:
                raise ValueError(f"{key}: stored as a Python object (a scipy sparse matrix?); save it as a "
                                 "dense numeric array") from None
    v = arrays["v_template"].astype(np.float64)
    jr = arrays["J_regressor"].astype(np.float64)
    sd = arrays["shapedirs"].astype(np.float64)
    kt = arrays["kintree_table"].astype(np.int64)
    n = skeleton.NUM_JOINTS
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"v_template: expected shape (V, 3), got {v.shape}")
    V = v.shape[0]
    if jr.shape != (n, V):
        raise ValueError(f"J_regressor: expected shape ({n}, {V}), got {jr.shape}")
    if sd.ndim != 3 or sd.shape[:2] != (V, 3):
        raise ValueError(f"shapedirs: expected shape ({V}, 3, B), got {sd.shape}")
    if kt.shape != (2, n):
        raise ValueError(f"kintree_table: expected shape (2, {n}), got {kt.shape}")
    parents = kt[0].copy()
    parents[0] = -1  # SMPL stores the root's parent as -1 or 2**32 - 1
    if not np.array_equal(kt[1], np.arange(n)) or not np.array_equal(parents, skeleton.SMPL_PARENTS):
        raise ValueError(f"kintree_table: expected SMPL's tree (parents {skeleton.SMPL_PARENTS}), got {kt.tolist()}")
    for name, a in (("v_template", v), ("J_regressor", jr), ("shapedirs", sd)):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name}: non-finite values")
    return SmplModel(v, jr, sd, parents)


def _betas(model: SmplModel, betas) -> np.ndarray:
    b = np.zeros(model.num_betas)
    if betas is None:
        return b
    given = np.asarray(betas, dtype=np.float64).reshape(-1)
    if given.size > model.num_betas or not np.all(np.isfinite(given)):
        raise ValueError(f"betas: expected at most {model.num_betas} finite numbers, got {given.size}")
    b[: given.size] = given
    return b


def smpl_vertices(model: SmplModel, betas=None) -> np.ndarray:
    """Shaped mesh vertices in **our Z-up frame** [m], (V, 3); ``betas`` (B',) with B' <= B, zero padded."""
    v = model.v_template + model.shapedirs @ _betas(model, betas)
    return skeleton.yup_to_zup(v)


def smpl_joints(model: SmplModel, betas=None) -> np.ndarray:
    """Rest joint positions in our Z-up frame [m], SMPL order, (24, 3)."""
    return model.j_regressor @ smpl_vertices(model, betas)


def _offsets(joints: np.ndarray) -> np.ndarray:
    off = np.zeros_like(joints)
    for i, p in enumerate(skeleton.SMPL_PARENTS):
        if p >= 0:
            off[i] = joints[i] - joints[p]
    return off


def _main_child() -> dict[int, int | None]:
    names = skeleton.SMPL_JOINT_NAMES
    out: dict[int, int | None] = {}
    for b, name in enumerate(names):
        kids = [c for c, p in enumerate(skeleton.SMPL_PARENTS) if p == b]
        if name in _MAIN_CHILD:
            out[b] = names.index(_MAIN_CHILD[name])
        elif len(kids) == 1:
            out[b] = kids[0]
        else:
            out[b] = None
    return out


def _point_segment(v: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance of points (V, 3) to segment a-b and their fraction along it (unclipped)."""
    d = b - a
    L2 = max(float(d @ d), 1e-18)
    t = ((v - a) @ d) / L2
    closest = a + np.clip(t, 0.0, 1.0)[:, None] * d
    return np.linalg.norm(v - closest, axis=1), t


def _girth_ratios(v0: np.ndarray, j0: np.ndarray, v1: np.ndarray, j1: np.ndarray) -> np.ndarray:
    """Per-body girth ratio shaped / template, (24,); bodies without usable vertices get the median."""
    main = _main_child()
    n = skeleton.NUM_JOINTS
    dist0 = np.empty((n, len(v0)))
    frac0 = np.full((n, len(v0)), 0.5)
    for b in range(n):
        c = main[b]
        if c is None:
            dist0[b] = np.linalg.norm(v0 - j0[b], axis=1)
        else:
            dist0[b], frac0[b] = _point_segment(v0, j0[b], j0[c])
    # a vertex beyond a segment's child end belongs to the child's side, never to this body
    owner = np.argmin(np.where(frac0 > 1.0, np.inf, dist0), axis=0)
    ratios = np.full(n, np.nan)
    for b in range(n):
        sel = (owner == b) & (frac0[b] >= 0.2) & (frac0[b] <= 0.8)
        if not np.any(sel):
            continue
        c = main[b]
        if c is None:
            d1 = np.linalg.norm(v1[sel] - j1[b], axis=1)
        else:
            d1 = _point_segment(v1[sel], j1[b], j1[c])[0]
        d0 = np.median(dist0[b, sel])
        if d0 > 1e-9:
            ratios[b] = float(np.median(d1)) / d0
    fill = np.nanmedian(ratios) if np.any(np.isfinite(ratios)) else 1.0
    return np.where(np.isfinite(ratios), ratios, fill)


def _rotation_between(u0: np.ndarray, u1: np.ndarray) -> np.ndarray:
    """Smallest rotation matrix taking unit vector u0 to unit vector u1."""
    axis = np.cross(u0, u1)
    s, c = np.linalg.norm(axis), float(np.clip(u0 @ u1, -1.0, 1.0))
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        perp = np.cross(u0, [1.0, 0.0, 0.0] if abs(u0[0]) < 0.9 else [0.0, 1.0, 0.0])
        return rot.quat_to_matrix(rot.quat_from_axis_angle(perp / np.linalg.norm(perp), np.pi))
    return rot.quat_to_matrix(rot.quat_from_axis_angle(axis / s, np.arctan2(s, c)))


def _remap_geom(g: Geom, u0: np.ndarray | None, R: np.ndarray, s_len: float, s_r: float) -> Geom:
    """Geom ``g`` stretched by ``s_len`` along unit ``u0`` and ``s_r`` across it, then rotated by ``R``."""
    if u0 is None:
        A = np.eye(3) * s_r
    else:
        P = np.outer(u0, u0)
        A = R @ (s_len * P + s_r * (np.eye(3) - P))
    pos = A @ np.asarray(g.pos, dtype=np.float64)
    Rg = rot.quat_to_matrix(np.asarray(g.quat, dtype=np.float64))
    if g.type == GeomType.SPHERE:
        return Geom(g.body, g.type, np.array([g.size[0] * s_r, 0.0, 0.0]), pos, np.array([1.0, 0, 0, 0]),
                    g.density, g.friction)
    if g.type == GeomType.CAPSULE:
        axis = A @ (Rg[:, 2] * g.size[1])
        half = float(np.linalg.norm(axis))
        _, quat, _ = capsule_from_to(-axis, axis)
        return Geom(g.body, g.type, np.array([g.size[0] * s_r, half, 0.0]), pos, quat, g.density, g.friction)
    # box: each half extent scales by how A stretches its axis; the orientation turns with R
    size = np.array([np.linalg.norm(A @ Rg[:, k]) * g.size[k] for k in range(3)])
    Rn = (R if u0 is not None else np.eye(3)) @ Rg
    return Geom(g.body, g.type, size, pos, rot.matrix_to_quat(Rn), g.density, g.friction)


def body_from_smpl(model: SmplModel | str | os.PathLike, betas=None, params: BodyParams | None = None,
                   symmetric: bool = True) -> BodySpec:
    """The humanoid of an SMPL model file for shape ``betas`` (see the module docstring).

    Args:
        model: an :class:`SmplModel` or the path of an SMPL model ``.npz``.
        betas: shape coefficients (B',) with B' <= the file's B (zero padded); None = mean shape.
        params: :class:`BodyParams` applied on top (scale, segment scales, densities, gains...).
        symmetric: make the offsets and girth ratios left/right symmetric (mirroring motions stays
            exact); SMPL's own joints are slightly asymmetric.

    Returns:
        A :class:`BodySpec` (Z up, SMPL order) whose ``offsets`` are the shaped rest offsets.
    """
    if not isinstance(model, SmplModel):
        model = load_smpl_model(model)
    v0 = smpl_vertices(model)
    j0 = model.j_regressor @ v0
    v1 = smpl_vertices(model, betas)
    j1 = model.j_regressor @ v1
    offsets = _offsets(j1)
    girth = _girth_ratios(v0, j0, v1, j1)
    if symmetric:
        offsets = skeleton.symmetrize_offsets(offsets)
        girth = 0.5 * (girth + girth[skeleton.MIRROR_SMPL])
    ref = np.asarray(skeleton.REST_OFFSETS)
    main = _main_child()
    geoms: list[Geom] = []
    for g in default_geoms():
        b = g.body
        c = main[b]
        if c is None:
            geoms.append(_remap_geom(g, None, np.eye(3), girth[b], girth[b]))
            continue
        L0, L1 = np.linalg.norm(ref[c]), np.linalg.norm(offsets[c])
        if L0 < 1e-9 or L1 < 1e-9:
            raise ValueError(f"betas: segment {skeleton.SMPL_JOINT_NAMES[b]}->{skeleton.SMPL_JOINT_NAMES[c]} "
                             "has zero length")
        u0, u1 = ref[c] / L0, offsets[c] / L1
        geoms.append(_remap_geom(g, u0, _rotation_between(u0, u1), L1 / L0, girth[b]))
    return build_body(params, offsets=offsets, geoms=geoms)
