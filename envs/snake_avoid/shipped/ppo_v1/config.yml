args:
  env_id: SnakeAvoid-v1
  exp_name: v1_6m
  seed: 1
  total_timesteps: 6000000
  scenario_family: dense
  vec_env: native
  n_envs: null
  num_threads: 2
  torch_threads: 1
  eval_freq: 100000
  eval_episodes: 200
  runs_dir: runs
  hyperparams: train/hyperparams.yml
  progress_bar: false
  device: cpu
  demos: null
  overrides: []
hyperparams:
  n_envs: 16
  n_steps: 128
  batch_size: 512
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: lin_1.0e-4
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  normalize_observations: true
  normalize_rewards: false
  net_arch:
  - 128
  - 128
  log_std_init: -0.5
  training_families:
    dense: 1
  pretrain:
    episodes: 1000
    seed: 777000
    epochs: 40
    batch_size: 256
    learning_rate: 0.001
    balance: 1.0
    log_std: -1.0
    perturb: 0.0
    dagger: null
  env_kwargs:
    obstacle_slots: 6
    look_ahead: 6.0
    reward_clearance_weight: 5.0
    reward_axis_weight: 0.3
    reward_path_weight: 20.0
    reward_axis_peak_weight: 1.0
command: python -m train.ppo --env-id SnakeAvoid-v1 --scenario-family dense --exp-name
  v1_6m --seed 1 --total-timesteps 6000000 --no-progress-bar
