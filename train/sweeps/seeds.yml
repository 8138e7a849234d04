# Ten seeds of the shipped policy's training (python -m train.ppo --exp-name ship: cloning, then
# 8M PPO steps with the periodic evaluation every 100k steps on 200 held-out scenarios), as Ray
# Tune trials:
#
#     pip install ".[train,ray]" && python -m train.sweep --config train/sweeps/seeds.yml
#
# Each trial reserves 2 CPUs (1 torch thread + 1 Rust thread of the native vector env), so this
# 2-core machine runs one trial at a time (~25 min each); a cluster runs as many as it has CPUs
# for (docs/distributed.md). Run folders: runs/sweeps/seeds/runs/; the table:
# runs/sweeps/seeds/summary.csv. Every key is described in `python -m train.sweep --help`.
name: seeds
runs_dir: runs/sweeps
seeds: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
args:
  total_timesteps: 8000000
  eval_freq: 100000
  eval_episodes: 200
# The training's own hyperparameters (train/hyperparams.yml); a search crosses its grids with the
# seeds and draws its choices and ranges per trial, e.g.:
#   learning_rate: {grid: [lin_1.0e-4, lin_3.0e-4]}
#   ent_coef: {uniform: [0.0, 0.01]}
#   n_epochs: {choice: [5, 10]}
search_space: {}
resources: {torch_threads: 1, num_threads: 1}
# ASHA on the periodic evaluation's success rate: from 2M steps on, a trial whose success is
# below the best half of those that reached the same step count (2M, 4M) is stopped.
scheduler:
  grace_period: 2000000
  reduction_factor: 2
