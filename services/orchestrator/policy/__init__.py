"""The exploration policy: the GCN actor-critic over the belief graph and its PPO update."""
