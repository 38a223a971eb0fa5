"""Inverse kinematics: SMPL joint rotations from joint positions, batched in torch.

:func:`ik_from_joints` takes the 22 HumanML3D joints (SMPL's first 22, SMPL order, Z up, metres)
of any number of motions and returns the 24 SMPL rotations and the root translation.  It is
mostly analytic, so it is fast enough to run inside the diffusion sampling loop:

* every body's world orientation is a two-vector (TRIAD) frame: its bone to its child gives the
  primary direction (aimed from the joint's solved position at the child's target, so errors do
  not add up along a chain; :attr:`IKConfig.follow`), and a side vector fixes the twist about
  it (pelvis: the hip line; spine: the hip line blended with the shoulder line, 1/3 and 2/3 up
  the spine; chest: the collar line; thighs and upper arms: the knee / elbow bend plane, falling
  back to the parent's axis when the limb is nearly straight; shins, forearms, feet, neck and
  collars: the parent's axis);
* leaf bodies (head, toes, wrists, hands) take their parent's orientation (no twist of their own);
* optionally a few gradient iterations (:class:`IKConfig`) polish the joint positions.

The rest pose (all bodies parallel to the world, :mod:`warp_physdiff.body.skeleton`) maps to
identity rotations, and joints made by forward kinematics of the default skeleton are recovered
to float precision.  For inputs whose bone lengths differ from the skeleton's (noisy or
differently proportioned joints) the solved joints land on the ray from their solved parent to
their target; with ``follow="none"`` every bone keeps its input direction instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..body import skeleton
from . import rotations as rot
from .motion import Motion

__all__ = ["IKConfig", "ik_from_joints", "ik_motion", "refine_ik", "quat_continuous_torch",
           "forward_kinematics_levels"]

J22 = skeleton.HUMANML3D_NUM_JOINTS
_N = {n: i for i, n in enumerate(skeleton.SMPL_JOINT_NAMES)}


@dataclass
class IKConfig:
    """Settings of :func:`ik_from_joints`."""

    iterations: int = 0
    """Gradient (Adam) iterations polishing the analytic solution; 0 = analytic only."""
    learning_rate: float = 0.01
    """Adam step on the rotation-vector corrections [rad]."""
    follow: str = "all"
    """Which chains aim each bone from the joint's solved position (so that errors do not add up
    along the chain and joints land near their targets): ``"all"``, ``"legs"`` or ``"none"``.
    The others aim from the parent's target, keeping every bone's direction (retargeting between
    differently proportioned skeletons); ``"legs"`` follows positions for thighs and shins only
    (the foot keeps its direction, so a flat foot stays flat)."""
    straight_angle_deg: float = 25.0
    """Knee/elbow bend below which the twist blends towards the parent's axis [deg]."""
    straight_min_deg: float = 5.0
    """Knee/elbow bend below which the bend plane is ignored (its direction is noise) [deg]."""
    twist_smooth_frames: float = 4.0
    """Width (Gaussian sigma, frames) over which the twist of a straight thigh / upper arm is
    taken from nearby frames where the limb is bent (0 = no use of neighbouring frames)."""
    twist_prior: float = 0.01
    """Weight of the parent-carried twist against that of nearby bent frames."""
    eps: float = 1e-8
    """Guard against zero-length vectors [m]."""


def _normalize(v, eps):
    return v / v.norm(dim=-1, keepdim=True).clamp_min(eps)


def _triad(a, b, eps):
    """Frames (..., 3, 3) whose first column is along ``a`` and second in the (a, b) plane."""
    e1 = _normalize(a, eps)
    b = b - (b * e1).sum(-1, keepdim=True) * e1
    # b parallel to a: fall back to any perpendicular (never happens for the rest vectors)
    fallback = torch.cross(e1, torch.tensor([0.0, 0.0, 1.0], dtype=a.dtype, device=a.device).expand_as(e1), dim=-1)
    fallback2 = torch.cross(e1, torch.tensor([1.0, 0.0, 0.0], dtype=a.dtype, device=a.device).expand_as(e1), dim=-1)
    fallback = torch.where(fallback.norm(dim=-1, keepdim=True) > 1e-3, fallback, fallback2)
    b = torch.where(b.norm(dim=-1, keepdim=True) > 1e-6, b, fallback)
    e2 = _normalize(b, eps)
    e3 = torch.cross(e1, e2, dim=-1)
    return torch.stack([e1, e2, e3], -1)


def _align(a0, b0, a, b, eps):
    """Rotation matrices R (..., 3, 3) with R a0 || a and R b0 in the (a, b) half plane."""
    F0 = _triad(a0, b0, eps)
    F = _triad(a, b, eps)
    return F @ F0.transpose(-1, -2)


def _swing_carry(u, v, b, eps):
    """Carry ``b`` (..., 3) by the smallest rotation taking direction ``u`` to direction ``v``.

    Continuous everywhere except for ``v`` opposite to ``u`` (a limb pointing straight back along
    its rest direction in its parent's frame)."""
    u = _normalize(u, eps)
    v = _normalize(v, eps)
    q = torch.cat([1.0 + (u * v).sum(-1, keepdim=True), torch.cross(u, v, dim=-1)], -1)
    return rot.quat_rotate(rot.quat_normalize(q, eps), b)


def _time_smooth(x, sigma):
    """Gaussian smoothing of x (..., T, C) along the time axis -2, edges replicated."""
    if sigma <= 0 or x.shape[-2] < 2:
        return x
    r = int(np.ceil(3.0 * sigma))
    k = torch.exp(-0.5 * (torch.arange(-r, r + 1, dtype=x.dtype, device=x.device) / sigma) ** 2)
    k = k / k.sum()
    lead, (T, C) = x.shape[:-2], x.shape[-2:]
    y = x.reshape(-1, T, C).transpose(1, 2).reshape(-1, 1, T)
    y = torch.nn.functional.pad(y, (r, r), mode="replicate")
    y = torch.nn.functional.conv1d(y, k.view(1, 1, -1))
    return y.reshape(-1, C, T).transpose(1, 2).reshape(*lead, T, C)


def _bend_side(aim, upper, lower, inherited, sin0, eps, sigma=0.0, prior=0.02, sin_lo=0.0):
    """Side vector (..., T, 3) of a two-bone limb (thigh + shin, upper arm + forearm).

    ``aim`` is the solved upper bone's direction, ``upper`` and ``lower`` the target's two bones.
    Where the limb is bent by more than asin(``sin0``) it is the target's bend normal (the twist
    puts the knee / elbow hinge in the bend plane).  Where it is straighter, the twist is undefined: it is
    taken from the bent frames nearby in time (a Gaussian of ``sigma`` frames over the twist angle
    about the bone, relative to ``inherited``), falling back to ``inherited`` (weight ``prior``)
    far from any bent frame, so the twist does not jump when a limb straightens quickly.
    """
    a = _normalize(aim, eps)
    e1 = inherited - (inherited * a).sum(-1, keepdim=True) * a
    e1 = _normalize(e1, eps)
    e2 = torch.cross(a, e1, dim=-1)
    n = torch.cross(upper, lower, dim=-1)
    scale = (upper.norm(dim=-1, keepdim=True) * lower.norm(dim=-1, keepdim=True)).clamp_min(eps)
    m = n / scale  # |m| = sin(bend)
    # trust in the bend plane: 0 below asin(sin_lo) (its direction is noise there), 1 above asin(sin0)
    w = ((m.norm(dim=-1, keepdim=True) - sin_lo) / (sin0 - sin_lo)).clamp(0.0, 1.0)
    mh = _normalize(m - (m * a).sum(-1, keepdim=True) * a, eps)
    u = torch.cat([(mh * e1).sum(-1, keepdim=True), (mh * e2).sum(-1, keepdim=True)], -1)  # twist angle
    if sigma > 0 and u.shape[-2] > 1:
        fill = _time_smooth(w * u, sigma)
        fill = fill + prior * torch.cat([torch.ones_like(w), torch.zeros_like(w)], -1)
    else:
        fill = torch.cat([torch.ones_like(w), torch.zeros_like(w)], -1)
    fill = fill / fill.norm(dim=-1, keepdim=True).clamp_min(eps)
    uf = w * u + (1.0 - w) * fill
    return uf[..., :1] * e1 + uf[..., 1:] * e2


def _swing_from(G0, rest_vec, target, eps):
    """World rotations (..., 3, 3): ``G0`` turned by the smallest rotation that takes its bone
    ``G0 @ rest_vec`` onto the direction ``target`` (the twist about the bone is ``G0``'s)."""
    u = _normalize((G0 @ rest_vec[..., None])[..., 0], eps)
    v = _normalize(target, eps)
    q = rot.quat_normalize(torch.cat([1.0 + (u * v).sum(-1, keepdim=True), torch.cross(u, v, dim=-1)], -1), eps)
    return rot.quat_to_matrix(q) @ G0


def _solve_globals(P, offsets, cfg: IKConfig, prior=None):
    """World rotation matrices (..., 24, 3, 3) of the bodies and the root position (..., 3) from
    joint positions P (..., 22, 3).

    ``prior``: None, or local rotation matrices (..., 24, 3, 3) whose twist about each bone and
    whose leaf rotations are kept (see :func:`ik_from_joints`)."""
    eps = cfg.eps
    sin0 = float(np.sin(np.deg2rad(cfg.straight_angle_deg)))
    sigma = float(cfg.twist_smooth_frames)
    sin_lo = float(np.sin(np.deg2rad(cfg.straight_min_deg)))
    if not 0.0 <= cfg.straight_min_deg < cfg.straight_angle_deg:
        raise ValueError("config.straight_min_deg: expected 0 <= straight_min_deg < straight_angle_deg, got "
                         f"{cfg.straight_min_deg} and {cfg.straight_angle_deg}")
    off = offsets
    ex = torch.tensor([1.0, 0.0, 0.0], dtype=P.dtype, device=P.device).expand(P.shape[:-2] + (3,))
    ey = torch.tensor([0.0, 1.0, 0.0], dtype=P.dtype, device=P.device).expand(P.shape[:-2] + (3,))
    ez = torch.tensor([0.0, 0.0, 1.0], dtype=P.dtype, device=P.device).expand(P.shape[:-2] + (3,))
    R = [None] * skeleton.NUM_JOINTS
    j = lambda name: P[..., _N[name], :]  # noqa: E731
    o = lambda name: off[_N[name]].expand(P.shape[:-2] + (3,))  # noqa: E731

    # rest (body-frame) vectors computed exactly like the targets, so the rest pose maps to identity
    rest = torch.as_tensor(skeleton.rest_joint_positions(offsets.detach().cpu().numpy()),
                           dtype=P.dtype, device=P.device).expand(P.shape[:-2] + (24, 3))
    rj = lambda name: rest[..., _N[name], :]  # noqa: E731

    # pelvis: the hip line, then up to Spine1 from the hips' midpoint
    def pelvis_vectors(X):
        lat = X[..., _N["L_Hip"], :] - X[..., _N["R_Hip"], :]
        up = X[..., _N["Spine1"], :] - 0.5 * (X[..., _N["L_Hip"], :] + X[..., _N["R_Hip"], :])
        return lat, up

    lat_r, up_r = pelvis_vectors(rest)
    lat_t, up_t = pelvis_vectors(P)
    R[0] = _align(lat_r, up_r, lat_t, up_t, eps)
    # Bones are aimed from where their joint actually is (X, the solved positions) at the target
    # of their child, so that errors do not add up along the chains.
    X = [None] * skeleton.NUM_JOINTS
    fit = [_N[n] for n in ("Pelvis", "L_Hip", "R_Hip", "Spine1")]
    X[0] = sum(P[..., k, :] - (R[0] @ (rest[..., k, :] - rest[..., 0, :])[..., None])[..., 0] for k in fit) / len(fit)

    def place(body: str, parent: str) -> torch.Tensor:
        X[_N[body]] = X[_N[parent]] + (R[_N[parent]] @ o(body)[..., None])[..., 0]
        return X[_N[body]]

    if cfg.follow not in ("all", "legs", "none"):
        raise ValueError(f"config.follow: expected 'all', 'legs' or 'none', got {cfg.follow!r}")
    legs = {f"{s}_{n}" for s in "LR" for n in ("Hip", "Knee")}  # the foot keeps its direction

    def aim(body: str, child: str) -> torch.Tensor:
        if cfg.follow == "all" or (cfg.follow == "legs" and body in legs):
            return j(child) - X[_N[body]]
        return j(child) - j(body)

    for n in ("L_Hip", "R_Hip", "Spine1"):
        place(n, "Pelvis")
    sh_t = j("L_Shoulder") - j("R_Shoulder")
    sh_r = rj("L_Shoulder") - rj("R_Shoulder")
    hip_lat_t = _normalize(lat_t, eps)
    sh_lat_t = _normalize(sh_t, eps)
    hip_lat_r = _normalize(lat_r, eps)
    sh_lat_r = _normalize(sh_r, eps)
    par = skeleton.SMPL_PARENTS

    def swing(body: str, child: str) -> torch.Tensor:
        """The prior's local rotation of ``body`` on its solved parent, swung onto the target bone."""
        b = _N[body]
        return _swing_from(R[par[b]] @ prior[..., b, :, :], o(child), aim(body, child), eps)

    def leaf(body: str) -> torch.Tensor:
        """The solved parent's orientation: with the prior's local rotation, else as the parent."""
        b = _N[body]
        return R[par[b]] if prior is None else R[par[b]] @ prior[..., b, :, :]

    for name, child, alpha in (("Spine1", "Spine2", 1.0 / 3.0), ("Spine2", "Spine3", 2.0 / 3.0)):
        if prior is None:
            side_t = (1 - alpha) * hip_lat_t + alpha * sh_lat_t
            side_r = (1 - alpha) * hip_lat_r + alpha * sh_lat_r
            R[_N[name]] = _align(o(child), side_r, aim(name, child), side_t, eps)
        else:
            R[_N[name]] = swing(name, child)
        place(child, name)
    R[_N["Spine3"]] = _align(o("Neck"), rj("L_Collar") - rj("R_Collar"), aim("Spine3", "Neck"),
                             j("L_Collar") - j("R_Collar"), eps)
    R9 = R[_N["Spine3"]]
    for n in ("Neck", "L_Collar", "R_Collar"):
        place(n, "Spine3")
    R[_N["Neck"]] = (_align(o("Head"), ey, aim("Neck", "Head"), R9[..., :, 1], eps) if prior is None
                     else swing("Neck", "Head"))
    R[_N["Head"]] = leaf("Head")
    for s in ("L", "R"):
        collar, shoulder, elbow, wrist = (f"{s}_Collar", f"{s}_Shoulder", f"{s}_Elbow", f"{s}_Wrist")
        R[_N[collar]] = (_align(o(shoulder), ex, aim(collar, shoulder), R9[..., :, 0], eps) if prior is None
                         else swing(collar, shoulder))
        place(shoulder, collar)
        hinge = -ez if s == "L" else ez  # elbow flexion axis at rest (forearm swings to +X)
        # the straight-arm twist: the collar's hinge axis carried along by the arm's swing
        inh_t = _swing_carry((R[_N[collar]] @ o(elbow)[..., None])[..., 0], aim(shoulder, elbow),
                             (R[_N[collar]] @ hinge[..., None])[..., 0], eps)
        side_t = _bend_side(aim(shoulder, elbow), j(elbow) - j(shoulder), j(wrist) - j(elbow), inh_t, sin0, eps,
                            sigma, cfg.twist_prior, sin_lo)
        side_r = _bend_side(rj(elbow) - rj(shoulder), rj(elbow) - rj(shoulder), rj(wrist) - rj(elbow), hinge,
                            sin0, eps, sin_lo=sin_lo)
        if prior is None:
            R[_N[shoulder]] = _align(o(elbow), side_r, aim(shoulder, elbow), side_t, eps)
        else:
            R[_N[shoulder]] = swing(shoulder, elbow)
        place(elbow, shoulder)
        R[_N[elbow]] = (_align(o(wrist), side_r, aim(elbow, wrist), (R[_N[shoulder]] @ side_r[..., None])[..., 0], eps)
                        if prior is None else swing(elbow, wrist))
        R[_N[wrist]] = leaf(wrist)
        R[_N[f"{s}_Hand"]] = R[_N[wrist]]

        hip, knee, ankle, foot = (f"{s}_Hip", f"{s}_Knee", f"{s}_Ankle", f"{s}_Foot")
        inh_t = _swing_carry((R[0] @ o(knee)[..., None])[..., 0], aim(hip, knee), (R[0] @ ey[..., None])[..., 0], eps)
        side_t = _bend_side(aim(hip, knee), j(knee) - j(hip), j(ankle) - j(knee), inh_t, sin0, eps, sigma,
                            cfg.twist_prior, sin_lo)
        side_r = _bend_side(rj(knee) - rj(hip), rj(knee) - rj(hip), rj(ankle) - rj(knee), ey, sin0, eps,
                            sin_lo=sin_lo)
        if prior is None:
            R[_N[hip]] = _align(o(knee), side_r, aim(hip, knee), side_t, eps)
        else:
            R[_N[hip]] = swing(hip, knee)
        place(knee, hip)
        R[_N[knee]] = (_align(o(ankle), side_r, aim(knee, ankle), (R[_N[hip]] @ side_r[..., None])[..., 0], eps)
                       if prior is None else swing(knee, ankle))
        place(ankle, knee)
        R[_N[ankle]] = (_align(o(foot), ey, aim(ankle, foot), (R[_N[knee]] @ ey[..., None])[..., 0], eps)
                        if prior is None else swing(ankle, foot))
        R[_N[foot]] = leaf(foot)
    return torch.stack(R, -3), X[0]


def quat_continuous_torch(q, dim: int = -3):
    """Flip quaternion signs (..., T, J, 4) along the time axis ``dim`` so neighbours have dot >= 0."""
    qm = q.movedim(dim, 0)
    dots = (qm[1:] * qm[:-1]).sum(-1, keepdim=True)
    sign = torch.where(dots < 0, -torch.ones_like(dots), torch.ones_like(dots))
    sign = torch.cat([torch.ones_like(qm[:1, ..., :1]), torch.cumprod(sign, 0)], 0)
    return (qm * sign).movedim(0, dim)


def _levels(parents):
    depth = []
    for i, p in enumerate(parents):
        depth.append(0 if p < 0 else depth[p] + 1)
    levels = [[j for j in range(len(parents)) if depth[j] == d] for d in range(max(depth) + 1)]
    within = {j: k for lv in levels for k, j in enumerate(lv)}
    parent_idx = [[within[parents[j]] for j in lv] for lv in levels[1:]]
    order = [j for lv in levels for j in lv]
    return levels, parent_idx, np.argsort(order)


_LEVELS, _LEVEL_PARENTS, _LEVEL_PERM = _levels(skeleton.SMPL_PARENTS)


def forward_kinematics_levels(root_pos, joint_quat, offsets):
    """SMPL forward kinematics (torch) one tree level at a time (9 steps instead of 24 joints).

    Same result as :func:`warp_physdiff.motion.motion.forward_kinematics` for the SMPL tree;
    used by the optimiser, where it keeps the autograd graph small. Returns joints (..., 24, 3).
    """
    glob = [joint_quat[..., :1, :]]
    pos = [root_pos[..., None, :]]
    for lv, pidx in zip(_LEVELS[1:], _LEVEL_PARENTS):
        gp = glob[-1][..., pidx, :]
        pos.append(pos[-1][..., pidx, :] + rot.quat_rotate(gp, offsets[lv].expand(gp.shape[:-1] + (3,))))
        glob.append(rot.quat_mul(gp, joint_quat[..., lv, :]))
    return torch.cat(pos, -2)[..., _LEVEL_PERM, :]


def _rotvec_to_quat_smooth(r):
    """Exp map (..., 3) -> (..., 4) with a finite gradient at zero (for the optimiser)."""
    angle = ((r * r).sum(-1, keepdim=True) + 1e-12).sqrt()
    return torch.cat([torch.cos(0.5 * angle), r * (torch.sin(0.5 * angle) / angle)], -1)


def _globals_to_locals(Rg):
    parents = skeleton.SMPL_PARENTS
    local = [Rg[..., 0, :, :]]
    for i in range(1, skeleton.NUM_JOINTS):
        local.append(Rg[..., parents[i], :, :].transpose(-1, -2) @ Rg[..., i, :, :])
    return torch.stack(local, -3)


def refine_ik(root_pos, joint_quat, targets, weights, iterations: int, learning_rate: float = 0.01,
              offsets=skeleton.REST_OFFSETS, smooth_weight: float = 0.0, prior_weight: float = 0.0):
    """Polish rotations so forward kinematics meets ``targets``, by Adam on rotation-vector corrections.

    Args:
        root_pos: (..., T, 3) pelvis positions [m], torch.
        joint_quat: (..., T, 24, 4) w-x-y-z SMPL rotations (root world, others local), torch.
        targets: (..., T, K, 3) target positions [m] of SMPL joints 0..K-1 (K <= 24).
        weights: (K,) weight of each target joint.
        iterations: number of Adam steps.
        smooth_weight: weight of the squared second time difference of the solved joint positions
            (time axis -2 of ``root_pos``).
        prior_weight: weight of the squared correction angles (keeps free joints at the analytic
            solution).

    Returns:
        ``(root_pos, joint_quat)`` refined, detached, same shapes.
    """
    if iterations <= 0:
        return root_pos, joint_quat
    K = targets.shape[-2]
    if isinstance(offsets, torch.Tensor):
        off = offsets.to(dtype=root_pos.dtype, device=root_pos.device)
    else:
        off = torch.as_tensor(np.array(offsets, dtype=np.float64), dtype=root_pos.dtype, device=root_pos.device)
    w = torch.as_tensor(weights, dtype=root_pos.dtype, device=root_pos.device)
    d_rot = torch.zeros(joint_quat.shape[:-1] + (3,), dtype=root_pos.dtype, device=root_pos.device,
                        requires_grad=True)
    d_pos = torch.zeros_like(root_pos, requires_grad=True)
    opt = torch.optim.Adam([d_rot, d_pos], lr=learning_rate)
    base_q = joint_quat.detach()
    base_p = root_pos.detach()
    for _ in range(iterations):
        opt.zero_grad()
        q = rot.quat_mul(base_q, _rotvec_to_quat_smooth(d_rot))
        pos = forward_kinematics_levels(base_p + d_pos, q, off)
        err = ((pos[..., :K, :] - targets) ** 2).sum(-1)
        loss = (err * w).sum(-1).mean()
        if smooth_weight > 0 and pos.shape[-3] > 2:
            acc = pos[..., 2:, :, :] - 2 * pos[..., 1:-1, :, :] + pos[..., :-2, :, :]
            loss = loss + smooth_weight * (acc ** 2).sum(-1).sum(-1).mean()
        if prior_weight > 0:
            loss = loss + prior_weight * (d_rot ** 2).sum(-1).sum(-1).mean()
        loss.backward()
        opt.step()
    with torch.no_grad():
        q = rot.quat_normalize(rot.quat_mul(base_q, rot.quat_from_rotvec(d_rot)))
        return (base_p + d_pos).detach(), q.detach()


def ik_from_joints(joints, offsets=skeleton.REST_OFFSETS, config: IKConfig | None = None, device=None,
                   prior_quat=None):
    """SMPL rotations and root translation from 22 HumanML3D joint positions.

    Positions alone leave some rotations free: the twist of every body about its bone, and the
    leaf bodies (head, wrists, toes). Without ``prior_quat`` the heuristics of the module
    docstring fill them in. With ``prior_quat`` (for example the 6D rotations HumanML3D features
    carry beside their joint positions) each single-child body (spine 1-2, neck, collars, arms,
    legs, ankles) takes the prior's local rotation on its solved parent, turned by the smallest
    rotation that aims its bone at the target (so the prior's twist is kept), and the leaves take
    the prior's local rotation; the pelvis and the chest (several children) are solved as without
    a prior. For joints made by forward kinematics of ``prior_quat`` on ``offsets`` this returns
    ``prior_quat`` itself (bodies 0..21; the hands are the identity).

    Args:
        joints: (..., T, 22, 3) joint positions in SMPL order (SMPL's first 22 joints), Z up, X
            forward, metres; numpy array or torch tensor.  Any leading batch shape.
        offsets: (24, 3) rest offsets of the skeleton to solve for [m].
        config: :class:`IKConfig` (default: analytic only).
        device: torch device to compute on (default: the input tensor's device, or CPU).
        prior_quat: None, or (..., T, 22 or 24, 4) w-x-y-z local rotations (SMPL order, row 0
            not used) of the same leading shape as ``joints``, numpy or torch.

    Returns:
        ``(root_pos (..., T, 3), joint_quat (..., T, 24, 4))``: the pelvis position [m] and w-x-y-z
        rotations (row 0 the pelvis's world orientation, the others local), sign-continuous in
        time; numpy float64 for numpy input, torch (input dtype, ``device``) for torch input.
    """
    cfg = config or IKConfig()
    is_np = not isinstance(joints, torch.Tensor)
    x = torch.as_tensor(np.asarray(joints, dtype=np.float64)) if is_np else joints
    if x.ndim < 3 or x.shape[-1] != 3 or x.shape[-2] != J22:
        raise ValueError(f"joints: expected shape (..., T, {J22}, 3), got {tuple(x.shape)}")
    if not torch.is_floating_point(x):
        x = x.double()
    if device is not None:
        x = x.to(device)
    if not torch.isfinite(x).all():
        flat = torch.isfinite(x).reshape(-1, x.shape[-3], J22 * 3).all(-1).all(0)
        frame = int(torch.nonzero(~flat)[0, 0])
        raise ValueError(f"joints: non-finite value (NaN or inf) at frame {frame}")
    off = torch.as_tensor(np.array(offsets, dtype=np.float64), dtype=x.dtype, device=x.device)
    if off.shape != (skeleton.NUM_JOINTS, 3):
        raise ValueError(f"offsets: expected shape ({skeleton.NUM_JOINTS}, 3), got {tuple(off.shape)}")
    prior = None
    if prior_quat is not None:
        pq = torch.as_tensor(np.asarray(prior_quat, dtype=np.float64)) if not isinstance(prior_quat, torch.Tensor) else prior_quat
        if pq.shape[:-2] != x.shape[:-2] or pq.shape[-2] not in (J22, skeleton.NUM_JOINTS) or pq.shape[-1] != 4:
            raise ValueError(f"prior_quat: expected shape {tuple(x.shape[:-2])} + (22 or 24, 4) to match joints, "
                             f"got {tuple(pq.shape)}")
        pq = pq.to(dtype=x.dtype, device=x.device)
        if not torch.isfinite(pq).all():
            raise ValueError("prior_quat: non-finite value (NaN or inf)")
        if pq.shape[-2] == J22:
            ident = torch.zeros(pq.shape[:-2] + (skeleton.NUM_JOINTS - J22, 4), dtype=x.dtype, device=x.device)
            ident[..., 0] = 1.0
            pq = torch.cat([pq, ident], -2)
        prior = rot.quat_to_matrix(rot.quat_normalize(pq))
    with torch.no_grad():
        Rg, root = _solve_globals(x, off, cfg, prior)
        q = rot.matrix_to_quat(_globals_to_locals(Rg))
        q = quat_continuous_torch(q, dim=-3)
    if cfg.iterations > 0:
        w = torch.ones(J22, dtype=x.dtype, device=x.device)
        root, q = refine_ik(root, q, x, w, cfg.iterations, cfg.learning_rate, off)
    if is_np:
        return root.cpu().numpy(), q.cpu().numpy()
    return root, q


def ik_motion(joints, fps: float, offsets=skeleton.REST_OFFSETS, config: IKConfig | None = None,
              name: str = "", meta: dict | None = None) -> Motion:
    """:func:`ik_from_joints` of one motion's joints (T, 22, 3) as a :class:`Motion` at ``fps``."""
    j = np.asarray(joints.detach().cpu() if isinstance(joints, torch.Tensor) else joints, dtype=np.float64)
    if j.ndim != 3:
        raise ValueError(f"joints: expected shape (T, {J22}, 3) for one motion, got {j.shape}")
    root, q = ik_from_joints(j, offsets, config)
    return Motion(fps, root, q, offsets, name, dict(meta or {}))
