# PPO residual on the walking controller's knobs, trained under randomized slip, stiction and IMU drift.
# Keys: see training/config.py (an unknown key is an error).
name: ppo_residual
seed: 0                       # PPO's seed; training env k of stage s first resets with seed + s * n_envs + k
total_timesteps: 200000
# n_envs: 2                   # absent or null: one per core this process may use (SubprocVecEnv above 1)
checkpoint_every_steps: 20000
checkpoint_every_s: 300       # and a checkpoint every 5 min of wall time
env_id: AtlasWalk-v0
env:                          # the env's kwargs, passed to gymnasium.make untouched
  speed_mps: [0.2, 0.5]
  randomize: true
  episode_s: 10.0
  policy_rate_hz: 25.0
  qp_rate_hz: 250.0
ppo:                          # Stable-Baselines3 PPO arguments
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
evaluation:                   # held-out episodes during training; best_model.zip is the best mean return
  every_steps: 20000          # 10 episodes of 10 s in one process: about 2 min on these machines
  episodes: 10
  seed: 1000000               # far from the training seeds and from `atlas-env evaluate`'s
  env: {}                     # overrides of the (last stage's) env kwargs
curriculum: null              # e.g. on AtlasWalk-v1:
#  - {until_step: 50000, env: {randomization: nominal}}
#  - {env: {randomization: hard}}
