"""PPO for vectorized torch environments (installed as ``warp_physdiff.policy``)."""
