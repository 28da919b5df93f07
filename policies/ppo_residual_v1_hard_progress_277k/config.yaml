# PPO residual on AtlasWalk-v1 under `hard`, continued from policies/ppo_residual_v1_hard_108k with the
# reward's `progress` term on: the second run (ppo_residual_v1_hard_wide.yaml) learned to walk slower
# everywhere, trading the distance half of `is_success` for fewer falls, which the symmetric velocity
# term let it do. Resume with:
#   atlas-env train --resume policies/ppo_residual_v1_hard_108k --config training/configs/ppo_residual_v1_hard_progress.yaml
# Keys: see training/config.py (an unknown key is an error).
name: ppo_residual_v1_hard_progress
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
  reward_scales:
    progress: 1.0           # per step at the commanded speed: 0.2 of it lost at 80 % of the command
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
    log_std_init: -1.5        # the resumed model's (a resume keeps its policy's shape and settings)
normalize_observations: true
evaluation:
  every_steps: 50000
  episodes: 24
  seed: 1000000               # far from the training seeds and from `atlas-env evaluate`'s
  env: {}
curriculum: null
