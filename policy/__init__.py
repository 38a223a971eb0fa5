"""PPO for vectorized torch environments (installed as ``warp_physdiff.policy``).

See :mod:`.trainer` for the env interface PPO trains.
"""

from .checkpoint import latest_checkpoint, load_checkpoint, save_checkpoint
from .distributed import Distributed, exit_process, init_distributed, local_share, shutdown_distributed
from .losses import gae, policy_loss, value_loss
from .networks import ActorCritic, GaussianPolicy, ValueNetwork, gaussian_log_prob
from .normalizer import ObsNormalizer
from .storage import RolloutStorage
from .trainer import Args, Sizes, TrainResult, Trainer, VecEnv, check_init_from, load_actor_critic, train

__all__ = [
    "Args", "Sizes", "TrainResult", "Trainer", "VecEnv", "train", "load_actor_critic", "check_init_from",
    "ActorCritic", "GaussianPolicy", "ValueNetwork", "gaussian_log_prob", "ObsNormalizer",
    "RolloutStorage", "gae", "policy_loss", "value_loss",
    "save_checkpoint", "load_checkpoint", "latest_checkpoint",
    "Distributed", "init_distributed", "shutdown_distributed", "exit_process", "local_share",
]
