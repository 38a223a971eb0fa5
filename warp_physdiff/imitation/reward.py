"""PhysDiff's imitation reward, as pure torch functions.

``r = w_p r_p + w_v r_v + w_j r_j + w_q r_q - c_w penalty``, each term ``exp(-k * error)``, with
weights ``(w_p, w_v, w_j, w_q) = (0.6, 0.1, 0.2, 0.1)`` and ``k = (60, 0.2, 100, 40)`` (the paper):

* ``r_p`` local joint rotations: sum over the 23 ball joints of the squared angle [rad^2] of the
  relative rotation between simulated and reference local rotations;
* ``r_v`` joint velocities: squared norm of the difference of the 23 ball joints' angular
  velocities [(rad/s)^2] (child frame, the simulator's ``qd[6:]``; the reference's by finite
  differences);
* ``r_j`` 3D world joint positions: sum over the 24 joints of squared distances [m^2];
* ``r_q`` global joint rotations: sum over the 24 bodies of squared relative-rotation angles.

With ``RewardConfig.joint_mean`` (ours, off by default) each error is the mean over the joints
instead of the sum: the same scales then forgive 23-24 times more error.

The residual wrench penalty (ours): ``c_w * mean(a_w^2)`` over the 6 components of the
normalised residual root wrench ``a_w`` in [-1, 1] (force and torque over their bounds), with
``c_w = 0.1``: the policy may use the wrench but pays for it, so it uses the joints when it can.
On the reference with no wrench the reward is exactly 1.

The foot-slip penalty (ours, off by default): ``c_s * slip`` with ``slip`` the mean squared
horizontal speed [m^2/s^2] of the foot bodies' contact points that are in ground contact
(:meth:`ImitationEnv.foot_slip`): a planted foot that slides costs reward, so the policy has a
reason to keep it still (docs/physdiff.md, "Where the Skate comes from").

The foot-skate penalty (ours, off by default): ``c_k * skate`` with ``skate`` the mean horizontal
speed [m/s] of the foot joints (L_Ankle, L_Foot, R_Ankle, R_Foot) whose body's lowest point is at
most ``skate_contact_height`` above the ground (:meth:`ImitationEnv.foot_skate`), the quantity the
Skate metric averages (docs/metrics.md). Unlike the slip of the contact points, it also counts a
foot rolling over its toe box while the ankle moves on, and a low swing foot skimming the ground.

Shapes: ``[B, J, ...]`` per-body tensors (any body order, the same for both arguments),
results ``[B]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

__all__ = ["RewardConfig", "rotation_angle_sq", "imitation_reward"]


@dataclass(frozen=True)
class RewardConfig:
    """Weights and scales of the imitation reward."""

    w_pose: float = 0.6
    """weight of r_p (local joint rotations)"""
    w_vel: float = 0.1
    """weight of r_v (joint velocities)"""
    w_pos: float = 0.2
    """weight of r_j (world joint positions)"""
    w_rot: float = 0.1
    """weight of r_q (global joint rotations)"""
    k_pose: float = 60.0
    """scale of the local rotation error [1/rad^2]"""
    k_vel: float = 0.2
    """scale of the joint velocity error [s^2/rad^2]"""
    k_pos: float = 100.0
    """scale of the joint position error [1/m^2]"""
    k_rot: float = 40.0
    """scale of the global rotation error [1/rad^2]"""
    wrench_penalty: float = 0.1
    """c_w: weight of the mean squared normalised residual wrench (ours)"""
    joint_mean: bool = False
    """average each error over the joints instead of summing (ours; the paper sums)"""
    foot_slip_penalty: float = 0.0
    """c_s: weight of the feet's mean squared slip speed in contact [s^2/m^2] (ours; 0 = off)"""
    foot_skate_penalty: float = 0.0
    """c_k: weight of the foot joints' mean horizontal speed near the ground [s/m] (ours; 0 = off)"""
    skate_contact_height: float = 0.02
    """a foot body counts as on the ground for the foot-skate term when its lowest point is at most
    this high [m] (the Skate metric's ``contact_height``)"""

    def __post_init__(self) -> None:
        for name in ("foot_slip_penalty", "foot_skate_penalty", "skate_contact_height"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and v >= 0):
                raise ValueError(f"RewardConfig.{name}: expected a number >= 0, got {v!r}")


def rotation_angle_sq(q_a: torch.Tensor, q_b: torch.Tensor) -> torch.Tensor:
    """Squared angle [rad^2] of the rotation between unit quaternions ``q_a``, ``q_b`` ``[..., 4]`` -> ``[...]``.

    The angle of ``q_a q_b^*`` (equal to that of ``q_b^* q_a``), in [0, pi], sign-invariant.
    """
    dot = (q_a * q_b).sum(-1).abs().clamp(max=1.0)
    # |v| of the relative rotation = sqrt(1 - dot^2); atan2 is accurate near 0 and near pi
    s = (1.0 - dot * dot).clamp_min(0.0).sqrt()
    return (2.0 * torch.atan2(s, dot)) ** 2


def imitation_reward(local_quat: torch.Tensor, ref_local_quat: torch.Tensor,
                     joint_vel: torch.Tensor, ref_joint_vel: torch.Tensor,
                     body_pos: torch.Tensor, ref_body_pos: torch.Tensor,
                     body_quat: torch.Tensor, ref_body_quat: torch.Tensor,
                     wrench_action: torch.Tensor | None = None,
                     config: RewardConfig = RewardConfig(),
                     foot_slip: torch.Tensor | None = None,
                     foot_skate: torch.Tensor | None = None) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """The imitation reward ``[B]`` and its terms.

    Args:
        local_quat, ref_local_quat: ball-joint local rotations ``[B, J - 1, 4]`` (no root).
        joint_vel, ref_joint_vel: ball-joint angular velocities ``[B, J - 1, 3]`` [rad/s].
        body_pos, ref_body_pos: world joint positions ``[B, J, 3]`` [m].
        body_quat, ref_body_quat: world body orientations ``[B, J, 4]``.
        wrench_action: normalised residual wrench ``[B, 6]`` in [-1, 1], or None (no penalty).
        config: weights and scales.
        foot_slip: the feet's mean squared slip speed in contact ``[B]`` [m^2/s^2], or None (no
            foot-slip penalty; it is also off while ``config.foot_slip_penalty`` is 0).
        foot_skate: the foot joints' mean horizontal speed near the ground ``[B]`` [m/s], or None
            (no foot-skate penalty; also off while ``config.foot_skate_penalty`` is 0).

    Returns:
        ``(reward [B], terms)`` with ``terms`` the errors ``err_pose``, ``err_vel``, ``err_pos``,
        ``err_rot``, the ``r_*`` terms, ``wrench_penalty`` and, with a foot-slip penalty,
        ``foot_slip_penalty`` and, with a foot-skate penalty, ``foot_skate_penalty``, each ``[B]``.
    """
    c = config
    red = (lambda x: x.mean(-1)) if c.joint_mean else (lambda x: x.sum(-1))
    err_pose = red(rotation_angle_sq(local_quat, ref_local_quat))
    err_vel = red(((joint_vel - ref_joint_vel) ** 2).sum(-1))
    err_pos = red(((body_pos - ref_body_pos) ** 2).sum(-1))
    err_rot = red(rotation_angle_sq(body_quat, ref_body_quat))
    r_p = torch.exp(-c.k_pose * err_pose)
    r_v = torch.exp(-c.k_vel * err_vel)
    r_j = torch.exp(-c.k_pos * err_pos)
    r_q = torch.exp(-c.k_rot * err_rot)
    reward = c.w_pose * r_p + c.w_vel * r_v + c.w_pos * r_j + c.w_rot * r_q
    if wrench_action is not None:
        pen = c.wrench_penalty * (wrench_action ** 2).mean(-1)
    else:
        pen = torch.zeros_like(reward)
    terms = {"err_pose": err_pose, "err_vel": err_vel, "err_pos": err_pos, "err_rot": err_rot,
             "r_pose": r_p, "r_vel": r_v, "r_pos": r_j, "r_rot": r_q, "wrench_penalty": pen}
    reward = reward - pen
    if foot_slip is not None and c.foot_slip_penalty > 0:
        slip_pen = c.foot_slip_penalty * foot_slip
        terms["foot_slip_penalty"] = slip_pen
        reward = reward - slip_pen
    if foot_skate is not None and c.foot_skate_penalty > 0:
        skate_pen = c.foot_skate_penalty * foot_skate
        terms["foot_skate_penalty"] = skate_pen
        reward = reward - skate_pen
    return reward, terms
