"""Motion imitation on the Warp humanoid: motion library, reward, observation, env, training, projector.

See ``docs/imitation.md``.
"""

from .env import ACT_DIM, ImitationEnv, ImitationEnvConfig
from .export import SHIPPED_POLICY, export_policy, load_policy
from .library import MotionLibrary, ReferenceFrames, hash_uniform, load_corpus_motions
from .observation import imitation_observation, observation_dim
from .projector import PhysicsProjector, ProjectionResult, ProjectorConfig
from .reward import RewardConfig, imitation_reward, rotation_angle_sq
from .training import train_imitation

__all__ = [
    "MotionLibrary", "ReferenceFrames", "hash_uniform", "load_corpus_motions",
    "RewardConfig", "imitation_reward", "rotation_angle_sq",
    "imitation_observation", "observation_dim",
    "ImitationEnv", "ImitationEnvConfig", "ACT_DIM",
    "train_imitation",
    "export_policy", "load_policy", "SHIPPED_POLICY",
    "PhysicsProjector", "ProjectorConfig", "ProjectionResult",
]
