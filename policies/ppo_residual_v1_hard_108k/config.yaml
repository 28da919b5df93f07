# PPO residual on AtlasWalk-v1 under the `hard` randomization (wide friction, stiction, sensor and model
# errors, strong pushes, commands up to the controller's limits, unperceived terrain): the conditions in
# which the controller-only baseline falls in a sizeable share of episodes. Sized for one session on a
# 2-core machine. Keys: see training/config.py (an unknown key is an error).
name: ppo_residual_v1_hard
seed: 0
total_timesteps: 150000
n_envs: 2
checkpoint_every_steps: 10000
checkpoint_every_s: 300
env_id: AtlasWalk-v1
env:
  randomization: hard
  episode_s: 10.0
  policy_rate_hz: 25.0
ppo:
  learning_rate: 0.0003
  n_steps: 512                # per env
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.5        # start near the zero residual (the controller-only baseline)
normalize_observations: true
evaluation:
  every_steps: 25000
  episodes: 6
  seed: 1000000               # far from the training seeds and from `atlas-env evaluate`'s
  env: {}
curriculum: null
