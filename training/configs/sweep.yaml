# A Ray Tune sweep (atlas-env sweep --config training/configs/sweep.yaml): each trial trains the base
# config with its overrides, then evaluates its policy on held-out seeds. Results: runs/sweeps/<name>/.
name: ppo_residual_seeds_lr
base: ppo_residual.yaml           # a training config (a path relative to this file)
overrides:                        # every trial (dotted keys into the training config)
  total_timesteps: 50000
grid:                             # every combination is one trial (or `trials:`, a list of override mappings)
  seed: [0, 1]
  ppo.learning_rate: [0.0003, 0.001]
evaluation:                       # the trained policy, at the end of each trial
  episodes: 50
  seed: 100000                    # reset seeds far from the training seeds (a clash is an error)
  env_kwargs: {}                  # over the training env's kwargs
max_concurrent_trials: null       # null: as many as the CPUs allow (each trial takes n_envs CPUs)
