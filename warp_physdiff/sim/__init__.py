"""warp_physdiff.sim: the batched SMPL-humanoid simulator (Warp, reduced coordinates).

See ``docs/sim.md``. Public names: :class:`SimConfig`, :class:`Model`, :class:`State`,
:class:`Control`, :class:`Simulator`; :func:`rollout` (the torch autograd bridge) and
:class:`RolloutResult`.
"""

from .simulator import Simulator
from .coords import pose_from_q, q_from_pose, qd_from_q_pair
from .rigid import rigid_body_spec
from .types import Control, Model, SimConfig, State, TorchControl, TorchState, depth_first_order
from .torch_bridge import RolloutResult, rollout

__all__ = ["SimConfig", "Model", "State", "Control", "Simulator", "TorchState", "TorchControl", "depth_first_order", "rigid_body_spec",
           "q_from_pose", "pose_from_q", "qd_from_q_pair", "rollout", "RolloutResult"]
