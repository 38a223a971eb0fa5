"""Motions as OpenUSD skeletal animation (``pxr.UsdSkel``), for usdview, Blender and Omniverse.

Layout of the written stage (``upAxis`` Z, ``metersPerUnit`` 1, time codes at the motions' fps,
start time code 0, end time code = the longest motion's last frame)::

    /World                         Xform, the default prim
      /Looks/Body_<i>              UsdPreviewSurface material per motion (colour)
      /<Name>                      SkelRoot per motion, translated by i * spacing along +Y
        /Skeleton                  Skeleton: 24 SMPL joints as paths (Pelvis/L_Hip/L_Knee/...),
                                   bind transforms (rest pose, skeleton space) and rest transforms
                                   (local: the motion's rest offsets)
        /Animation                 SkelAnimation: per-frame local joint rotations, translations
                                   (root: the pelvis position; others: their rest offsets), scales 1
        /Body/<joint name>         Mesh per body: its collision geometry (trimesh), rigidly skinned
                                   to its joint (weight 1)

Joint order is SMPL's (every parent before its child), so row ``j`` of a :class:`Motion`'s arrays
is joint ``j`` of the skeleton. Quaternions go to USD's ``quatf`` (real part stored last) only at
this boundary.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..body import skeleton
from ..body.geometry import Geom, GeomType
from ..body.spec import BodySpec, default_body
from ..motion import rotations as rot
from ..fileio import atomic_path, check_writable_file
from ..motion.motion import Motion

__all__ = ["UsdExportOptions", "export_usd", "geom_mesh", "USD_SUFFIXES"]

USD_SUFFIXES = (".usda", ".usdc", ".usd")
"""File name endings :func:`export_usd` writes (``.usd`` is written as crate, like ``.usdc``)."""

_PALETTE = (
    (0.80, 0.55, 0.35),
    (0.35, 0.55, 0.80),
    (0.45, 0.75, 0.45),
    (0.80, 0.40, 0.55),
    (0.65, 0.55, 0.80),
    (0.80, 0.75, 0.35),
)


@dataclass(frozen=True)
class UsdExportOptions:
    """How :func:`export_usd` lays out and draws the motions.

    Attributes:
        spacing: distance [m] between consecutive motions' SkelRoots along +Y; 0 overlays them.
        meshes: write the humanoid's collision geometry as skinned meshes (else skeletons only).
        body: the humanoid whose geoms are drawn (in each body's frame); default the default
            body. The skeleton's joint offsets always come from each motion.
        capsule_sections: segments around a capsule or sphere mesh (>= 4).
        colors: RGB in [0, 1] per motion, cycled; default a fixed palette.
    """

    spacing: float = 1.0
    meshes: bool = True
    body: BodySpec | None = None
    capsule_sections: int = 16
    colors: tuple[tuple[float, float, float], ...] = _PALETTE


def geom_mesh(g: Geom, sections: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """Triangle mesh of a geom in its body's frame: vertices (V, 3) [m] and faces (F, 3) (int).

    Built with trimesh: capsules (``capsule``), spheres (``uv_sphere``) and boxes (``box``),
    then placed by the geom's ``pos`` and ``quat``.
    """
    import trimesh

    if sections < 4:
        raise ValueError(f"sections: expected an integer >= 4, got {sections!r}")
    if g.type == GeomType.CAPSULE:
        m = trimesh.creation.capsule(height=2.0 * float(g.size[1]), radius=float(g.size[0]),
                                     count=[sections, sections])
    elif g.type == GeomType.SPHERE:
        m = trimesh.creation.uv_sphere(radius=float(g.size[0]), count=[sections, sections])
    elif g.type == GeomType.BOX:
        m = trimesh.creation.box(extents=2.0 * np.asarray(g.size, dtype=np.float64))
    else:  # pragma: no cover - GeomType is closed
        raise ValueError(f"geom.type: unsupported {g.type!r}")
    R = rot.quat_to_matrix(np.asarray(g.quat, dtype=np.float64))
    v = np.asarray(m.vertices, dtype=np.float64) @ R.T + np.asarray(g.pos, dtype=np.float64)
    return v, np.asarray(m.faces, dtype=np.int64)


def _check_path(path: Path) -> None:
    """Raise ValueError unless ``path`` has a USD suffix and can be created (nothing is written)."""
    check_writable_file(path, USD_SUFFIXES, "path")


def _check_motions(motions) -> list[Motion]:
    if isinstance(motions, Motion):
        motions = [motions]
    if not isinstance(motions, Sequence) or isinstance(motions, (str, bytes)):
        raise ValueError(f"motions: expected a Motion or a sequence of Motions, got {type(motions).__name__}")
    motions = list(motions)
    if not motions:
        raise ValueError("motions: expected at least one motion, got none")
    for i, m in enumerate(motions):
        if not isinstance(m, Motion):
            raise ValueError(f"motions[{i}]: expected a Motion, got {type(m).__name__}")
        if m.num_frames < 1:
            raise ValueError(f"motions[{i}]: empty motion (0 frames); expected at least one frame")
        if m.fps != motions[0].fps:
            raise ValueError(f"motions[{i}].fps: expected {motions[0].fps} like motions[0] (one stage has "
                             f"one time-code rate), got {m.fps}")
    return motions


def _unique_names(motions: list[Motion]) -> list[str]:
    from pxr import Tf

    out: list[str] = []
    for i, m in enumerate(motions):
        base = Tf.MakeValidIdentifier(m.name) if m.name else f"Motion_{i}"
        name, k = base, 1
        while name in out or name in ("Looks",):
            name, k = f"{base}_{k}", k + 1
        out.append(name)
    return out


def _joint_paths() -> list[str]:
    paths: list[str] = []
    for j, p in enumerate(skeleton.SMPL_PARENTS):
        name = skeleton.SMPL_JOINT_NAMES[j]
        paths.append(name if p < 0 else f"{paths[p]}/{name}")
    return paths


def _translation_matrices(t: np.ndarray):
    from pxr import Gf, Vt

    mats = []
    for v in np.asarray(t, dtype=np.float64):
        m = Gf.Matrix4d(1.0)
        m.SetTranslateOnly(Gf.Vec3d(*map(float, v)))
        mats.append(m)
    return Vt.Matrix4dArray(mats)


def export_usd(motions: Motion | Sequence[Motion], path: str | os.PathLike,
               options: UsdExportOptions | None = None) -> Path:
    """Write motions to a USD file (``.usda`` text, ``.usdc`` / ``.usd`` crate) through UsdSkel.

    Each motion gets its own SkelRoot (see the module docstring for the prims), placed
    ``options.spacing`` metres apart along +Y. Everything is checked before anything is written
    and the file is written atomically (a temporary file beside it, then renamed).

    Args:
        motions: one :class:`Motion` or several, all at the same fps (lengths may differ; a
            shorter motion holds its last frame).
        path: the file to write; missing parent folders are created.
        options: layout and drawing; default :class:`UsdExportOptions`.

    Returns:
        The written path.

    Raises:
        ValueError: no motions, an empty motion, different fps, a bad suffix or an unwritable
            path, bad options.
    """
    from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, UsdSkel, Vt

    opts = options or UsdExportOptions()
    motions = _check_motions(motions)
    path = Path(path)
    _check_path(path)
    if not (np.isfinite(opts.spacing)):
        raise ValueError(f"options.spacing: expected a finite number [m], got {opts.spacing!r}")
    if int(opts.capsule_sections) != opts.capsule_sections or opts.capsule_sections < 4:
        raise ValueError(f"options.capsule_sections: expected an integer >= 4, got {opts.capsule_sections!r}")
    if not opts.colors or any(len(c) != 3 for c in opts.colors):
        raise ValueError(f"options.colors: expected one or more RGB triples, got {opts.colors!r}")
    body = opts.body if opts.body is not None else default_body()
    if tuple(body.names) != skeleton.SMPL_JOINT_NAMES:
        raise ValueError("options.body: expected a BodySpec with SMPL's 24 bodies in SMPL order")

    fps = float(motions[0].fps)
    n_frames = max(m.num_frames for m in motions)
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetTimeCodesPerSecond(fps)
    stage.SetFramesPerSecond(fps)
    stage.SetStartTimeCode(0.0)
    stage.SetEndTimeCode(float(n_frames - 1))
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    if opts.meshes:
        UsdGeom.Scope.Define(stage, "/World/Looks")

    joint_tokens = _joint_paths()
    topo = UsdSkel.Topology(joint_tokens)
    ok, why = topo.Validate()
    if not ok:  # pragma: no cover - the skeleton definition is fixed
        raise RuntimeError(f"UsdSkel topology of the SMPL skeleton is invalid: {why}")

    meshes: list[tuple[int, np.ndarray, np.ndarray]] = []  # (body, vertices in body frame, faces)
    if opts.meshes:
        for b in range(skeleton.NUM_JOINTS):
            parts = [geom_mesh(g, int(opts.capsule_sections)) for g in body.geoms if g.body == b]
            if not parts:
                continue
            verts, faces, base = [], [], 0
            for v, f in parts:
                verts.append(v)
                faces.append(f + base)
                base += len(v)
            meshes.append((b, np.concatenate(verts), np.concatenate(faces)))
    reach = np.zeros(skeleton.NUM_JOINTS)  # farthest vertex from its joint, for extents
    for b, v, _ in meshes:
        reach[b] = np.linalg.norm(v, axis=1).max()

    for i, (m, name) in enumerate(zip(motions, _unique_names(motions))):
        color = tuple(float(c) for c in opts.colors[i % len(opts.colors)])
        root_path = Sdf.Path(f"/World/{name}")
        skel_root = UsdSkel.Root.Define(stage, root_path)
        UsdGeom.Xformable(skel_root).AddTranslateOp().Set(Gf.Vec3d(0.0, i * float(opts.spacing), 0.0))

        skel = UsdSkel.Skeleton.Define(stage, root_path.AppendChild("Skeleton"))
        skel.CreateJointsAttr(Vt.TokenArray(joint_tokens))
        skel.CreateJointNamesAttr(Vt.TokenArray(list(skeleton.SMPL_JOINT_NAMES)))
        rest_local = np.array(m.offsets, dtype=np.float64)
        rest_local[0] = 0.0
        bind_pos = skeleton.rest_joint_positions(rest_local)
        skel.CreateBindTransformsAttr(_translation_matrices(bind_pos))
        skel.CreateRestTransformsAttr(_translation_matrices(rest_local))

        anim = UsdSkel.Animation.Define(stage, root_path.AppendChild("Animation"))
        anim.CreateJointsAttr(Vt.TokenArray(joint_tokens))
        trans = np.broadcast_to(rest_local, (m.num_frames, skeleton.NUM_JOINTS, 3)).copy()
        trans[:, 0] = m.root_pos
        quat_xyzw = rot.wxyz_to_xyzw(rot.quat_normalize(m.joint_quat)).astype(np.float32)
        t_attr = anim.CreateTranslationsAttr()
        r_attr = anim.CreateRotationsAttr()
        s_attr = anim.CreateScalesAttr()
        ones = Vt.Vec3hArray.FromNumpy(np.ones((skeleton.NUM_JOINTS, 3), np.float16))
        # every attribute gets the same time samples: some importers (Blender) expect that
        for t in range(m.num_frames):
            tc = Usd.TimeCode(float(t))
            t_attr.Set(Vt.Vec3fArray.FromNumpy(trans[t].astype(np.float32)), tc)
            r_attr.Set(Vt.QuatfArray.FromNumpy(np.ascontiguousarray(quat_xyzw[t])), tc)
            s_attr.Set(ones, tc)

        UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])
        UsdSkel.BindingAPI.Apply(skel_root.GetPrim()).CreateSkeletonRel().SetTargets([skel.GetPath()])

        # extent over the whole motion (joint positions padded by each body's reach)
        joints = m.joints
        lo = (joints - reach[None, :, None]).min(axis=(0, 1))
        hi = (joints + reach[None, :, None]).max(axis=(0, 1))
        skel_root.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, lo)), Gf.Vec3f(*map(float, hi))]))

        if not meshes:
            continue
        mat = UsdShade.Material.Define(stage, f"/World/Looks/Body_{i}")
        shader = UsdShade.Shader.Define(stage, mat.GetPath().AppendChild("Surface"))
        shader.CreateIdAttr("UsdPreviewSurface")
        shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*color))
        shader.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.6)
        mat.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
        body_scope = UsdGeom.Scope.Define(stage, root_path.AppendChild("Body"))
        for b, v_local, faces in meshes:
            pts = v_local + bind_pos[b]  # skeleton space, bind pose (body frames are world aligned)
            mesh = UsdGeom.Mesh.Define(stage, body_scope.GetPath().AppendChild(skeleton.SMPL_JOINT_NAMES[b]))
            mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
            mesh.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(faces)))
            mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(faces.reshape(-1).astype(np.int32)))
            mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
            mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, pts.min(0))), Gf.Vec3f(*map(float, pts.max(0)))]))
            mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set(Vt.Vec3fArray([Gf.Vec3f(*color)]))
            binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
            binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1.0))
            binding.CreateJointIndicesPrimvar(False, 1).Set(Vt.IntArray([b] * len(pts)))
            binding.CreateJointWeightsPrimvar(False, 1).Set(Vt.FloatArray([1.0] * len(pts)))
            UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(mat)

    with atomic_path(path) as tmp:
        if not stage.GetRootLayer().Export(str(tmp), args={"format": "usda" if path.suffix.lower() == ".usda" else "usdc"}):
            raise OSError(f"path: USD could not write {str(path)!r}")
    return path
