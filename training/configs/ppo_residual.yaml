# PPO residual on the walking controller's knobs, trained under randomized slip, stiction and IMU drift.
name: ppo_residual
env_id: AtlasWalk-v0          # the Gymnasium env trained and evaluated (one line to switch envs)
seed: 0
total_timesteps: 200000
n_envs: 2                     # one per core on the project's machines
checkpoint_every_steps: 20000
env:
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
evaluation:
  episodes: 10
  seed: 1000
