# PPO residual on AtlasWalk-v1 under the `hard` randomization (wide friction, stiction, sensor and model
# errors, strong pushes, commands up to the controller's limits, unperceived terrain): the conditions in
# which the controller-only baseline falls in a sizeable share of episodes. The second run, after
# ppo_residual_v1_hard.yaml's: the current defaults (IMU attitude filter, tilt correction), a wider
# initial exploration, a held-out evaluation on more episodes, and as many steps as one session on a
# 2-core machine allows. Keys: see training/config.py (an unknown key is an error).
name: ppo_residual_v1_hard_wide
seed: 0
total_timesteps: 400000     # more than a session gives: the run is stopped by SIGTERM and saves itself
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
    log_std_init: -1.0        # a unit action's std 0.37 (v1_hard's -1.5: 0.22, too timid to find much)
normalize_observations: true
evaluation:
  every_steps: 30000
  episodes: 12
  seed: 1000000               # far from the training seeds and from `atlas-env evaluate`'s
  env: {}
curriculum: null
