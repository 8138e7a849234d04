args:
  env_id: SnakeAvoid-v0
  exp_name: peak1_ep5_8m
  seed: 1
  total_timesteps: 8000000
  scenario_family: mixed
  vec_env: native
  n_envs: null
  num_threads: 2
  torch_threads: 1
  eval_freq: 100000
  eval_episodes: 200
  runs_dir: /tmp/exp
  hyperparams: /tmp/fz8/hp_peak.yml
  progress_bar: false
  device: cpu
  demos: null
  overrides:
  - n_epochs=5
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
    mixed: 3
    slalom: 1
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
    reward_clearance_weight: 5.0
    reward_axis_weight: 0.3
    reward_path_weight: 20.0
    reward_axis_peak_weight: 1.0
command: python -m train.ppo --exp-name peak1_ep5_8m --no-progress-bar --runs-dir
  /tmp/exp --seed 1 --total-timesteps 8000000 --hyperparams /tmp/fz8/hp_peak.yml --overrides
  n_epochs=5
