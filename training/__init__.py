"""PPO training of the residual policy on AtlasWalk-v0 and its evaluation against the controller-only baseline."""
