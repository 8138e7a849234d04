# PPO hyperparameters keyed by env id. Each block says where it came from.
SnakeAvoid-v0:
  # Source: RL Baselines3 Zoo's PPO blocks for MuJoCo locomotion (hyperparams/ppo.yml:
  # Swimmer-v3/HalfCheetah: gamma 0.99-0.9999, gae_lambda 0.9-0.95, clip 0.2, lr 3e-4,
  # normalize: true), adapted to SnakeAvoid's short decision horizon (~40-120 steps per episode):
  # more parallel envs and shorter rollouts, a small MLP, gamma 0.99.
  n_envs: 16
  n_steps: 128
  batch_size: 512
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: lin_3.0e-4  # linear decay to 0 (Zoo notation)
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  normalize_observations: true
  normalize_rewards: false
  net_arch: [128, 128]
  log_std_init: -0.5
  # SnakeAvoid-v0 arguments for training and its periodic evaluation. Source: our sweeps of
  # 2026-12-13 (1.2M steps each, 100 validation scenarios of seed 555): the near-miss penalty
  # raised success (89% vs 87% without); the axis weight trades success for detour (0.2: 87%,
  # 1.31 m mean max axis offset; 0.5: 72%, 0.60 m). Evaluation always uses the env's defaults.
  env_kwargs:
    reward_clearance_weight: 5.0
    reward_axis_weight: 0.45
