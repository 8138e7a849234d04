# PPO hyperparameters keyed by env id. Each block says where it came from.
SnakeAvoid-v0: &v0
  # Source: RL Baselines3 Zoo's PPO blocks for MuJoCo locomotion (hyperparams/ppo.yml:
  # Swimmer-v3/HalfCheetah: gamma 0.99-0.9999, gae_lambda 0.9-0.95, clip 0.2, lr 3e-4,
  # normalize: true), adapted to SnakeAvoid's short decision horizon (~40-120 steps per episode):
  # more parallel envs and shorter rollouts, a small MLP, gamma 0.99.
  n_envs: 16
  n_steps: 128
  batch_size: 512
  # 5 rather than the Zoo's 10: PPO's updates are most of the training time here, and at 5
  # epochs 8M PPO steps took 19.7 min alone, against 19.3 min for 6M steps at 10 (our runs of
  # 2026-12-14: 8M steps at 5 epochs shipped, 93.7% on validation; 6M at 5 epochs 89.3%).
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  # Linear decay to 0 (Zoo notation). 1e-4 rather than the Zoo's 3e-4: PPO fine-tunes a cloned
  # policy, and at 3e-4 it un-learned the clone (periodic evaluation 0.80 at 0 steps, ~0.77 from
  # 0.1M to 3M steps); at 1e-4 it rose to 0.875 by 1.5M (our runs of 2026-12-13).
  learning_rate: lin_1.0e-4
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  normalize_observations: true
  normalize_rewards: false
  net_arch: [128, 128]
  log_std_init: -0.5
  # SnakeAvoid-v0 arguments for training and its periodic evaluation (the evaluation CLI always
  # uses the env's defaults). Source: our runs of 2026-12-13, success / mean max axis offset on
  # 100 validation scenarios (mixed, seed 555; hand-tuned rule: 57% / 0.84 m):
  #   axis 0.2, 1.2M steps: 87% / 1.31 m;  axis 0.5, 0.9M: 72% / 0.60 m;
  #   axis 0.2 + near-miss 5, 0.6M: 89% / 1.37 m;  axis 0.35 + near-miss 5, 2.4M: 86% / 0.96 m;
  #   axis 0.45 + near-miss 5, 3.6M: 90% / 0.98 m;
  #   the same + training_families {mixed: 3, slalom: 1}: 89% / 0.85 m (all PPO alone, without
  #   the clone below; cloned then fine-tuned for 3M steps: 92% / 0.71 m with the trace previews
  #   in the observation, 93% / 0.71 m with them zeroed; the shipped policy, without them and at
  #   25 ms steps: 91% / 0.66 m).
  # Cloned + 3M PPO steps, 41-entry observation: axis 0.45: 91% / 0.66 m; axis 0.3 (shipped):
  # 95% / 0.81 m.
  # The near-miss penalty speeds up learning; the axis weight trades success for detour. A peak-
  # detour penalty (reward_axis_peak_weight 4, axis 0.35) slowed learning badly (69% vs 84% of
  # the periodic evaluation at 1.2M steps) and was stopped.
  # Scenario families of the training envs, as weights (the periodic evaluation draws
  # --scenario-family): slaloms, where most failures were, take half the training episodes.
  # {mixed: 3, slalom: 3} (two thirds slaloms) scored 89% / 0.69 m against 93% / 0.71 m.
  training_families: {mixed: 3, slalom: 1}
  # Behaviour cloning of planner demonstrations before PPO (train/bc.py; `pretrain=null` turns
  # it off). Source: our runs of 2026-12-13 (validation set as above): the clone alone, from 400
  # episodes, 74% / 0.46 m with the switch decision class-balanced (balance 1), 57% with
  # balance 0.5 and 46% without (it learns never to switch: switches are 5% of the steps); from
  # 1,000 episodes 76% (two obstacle slots in the observation); with three slots the clone passes
  # 80% of the periodic evaluation (200 episodes) before any PPO step, 75% with the previews
  # dropped from the observation (which PPO then overtakes: see above).
  pretrain:
    episodes: 1000
    seed: 777000  # scenario seeds seed .. seed + n_envs - 1 (disjoint from every evaluation seed)
    epochs: 40
    batch_size: 256
    learning_rate: 1.0e-3
    balance: 1.0
    # -1.5 (less exploration noise around the clone): 87.3% / 0.79 m / 0.003 m on validation
    # (300 scenarios; our run of 2026-12-14), against the shipped 92.7% / 0.81 m / 0 at -1.0.
    log_std: -1.0
    # Demonstrations with DART noise (Laskey et al., 2017): per step, the probability of a random
    # action, after which the planner replans (snake_avoid.demonstrations.collect). 0: none.
    # Source: our runs of 2026-12-14, validation as above: 0.05: 90.3% / 0.74 m / 0.0002 m (the
    # clone 67.5% at 0 steps, against 78%); 0.1: 92.0% / 0.81 m / 0.0004 m (72.5%); pretraining
    # took 473 s and 727 s (beside another run) instead of 290 s.
    perturb: 0.0
    # The teacher of the demonstrations and DAgger labels: planner (greedy, obstacle by
    # obstacle) or beam (snake_avoid.baselines.BeamPlanner), and its search budget (keys of
    # PlannerBudget, or BeamBudget for beam, e.g. {random: 32, refine: 16}); null: the default.
    teacher: planner
    planner: null
    # DAgger rounds after the clone (train/bc.py), e.g. {rounds: 2, episodes: 80, every: 2,
    # seed: 778000}: the clone drives `episodes` training scenarios (seeds seed + 1000 r + i), the
    # planner relabels every `every`-th state it reaches (~0.09 s per state), and the clone is fit
    # again on everything. null: none. Source: our run of 2026-12-14 (validation set as above),
    # {rounds: 2, episodes: 80, every: 2} (3,159 relabelled states): it made the clone worse (the
    # clone passed 64% of the first round's training episodes, 51% of the second's; periodic
    # evaluation 73% at 0 steps against 78%) and the final model too: 89.0% / 0.75 m / 0.001 m
    # against the shipped 92.7% / 0.81 m / 0, with 695 s of pretraining instead of 290. The
    # planner's independent searches from consecutive states disagree on when to switch (16% of
    # the relabelled states say "switch now", 5% of a demonstration's), so the labels conflict.
    dagger: null
  # Extra path (trace length beyond the nominal gait's for the same progress) at 20 per metre
  # instead of the env's 2: at 2 the policy raised the amplitude above nominal in 9 of 100
  # held-out episodes (0.038 m per episode on average; the hand-tuned rule, which only flattens,
  # scores 0). At 20, validation as above (25 ms steps): 92% / 0.70 m and no extra path at all
  # (final model; 95% / 0.81 m / 0.035 m at 2). At 50 ms steps on 300 validation scenarios
  # (hand-tuned 59.7% / 0.82 m): seeds 1, 3, 4 92.7% / 0.81 m / 0 (shipped), 90.3% / 0.88 m /
  # 0.0001 m, 92.7% / 0.77 m / 0.009 m; at 6, seeds 1, 2: 90.7% / 0.005 m, 91.7% / 0.027 m.
  # Also on those 300 validation scenarios, seed 1, none better (2026-12-13, 23:00-23:55 UTC):
  # training with a body 2 cm wider (half_width 0.12) 92.0% / 0.89 m; reward_clearance_weight 20
  # 91.7% / 0.95 m; net_arch [256, 256] 90.3% / 0.75 m; n_steps 256 with batch_size 1024 90.7% /
  # 0.80 m; the best periodic-evaluation checkpoints of the path-weight runs above, 87.0-92.0%.
  # Twice as long (--total-timesteps 6000000, 21.8 min alone; 2026-12-14): 94.7% / 0.90 m /
  # 0.0008 m, the best success so far but a larger peak detour than the hand-tuned rule's; with
  # reward_axis_weight 0.4 as well (23.9 min): 92.0% / 0.86 m / 0.007 m. 6M steps, seed 2:
  # 91.7% / 0.95 m / 0.0018 m. 6M steps with reward_axis_peak_weight 1.0, seeds 1 and 2: 92.3% /
  # 0.79 m / 0.0005 m and 92.3% / 0.73 m / 0.0037 m; the same with n_epochs 5, seed 1: 89.3% /
  # 0.67 m / 0 (26.2 min beside another run; the 10-epoch seed 2 beside it took 31.5 min).
  env_kwargs:
    reward_clearance_weight: 5.0
    reward_axis_weight: 0.3
    reward_path_weight: 20.0
    # The peak detour: 1 per metre by which the episode's largest |axis offset| grows (4 slowed
    # learning, see above). With it the largest axis offset stayed below the hand-tuned rule's
    # in all four runs of 2026-12-14 (0.67-0.79 m against 0.82 m on validation).
    reward_axis_peak_weight: 1.0

# SnakeAvoid-v1 (dense scenes, six obstacle slots): the v0 block, trained on the dense family
# (pass --scenario-family dense for the periodic evaluation). Source: v0's block (above), not
# tuned for v1 yet.
# Runs (dense_val, 300; planner 76.0%): 6M steps, seed 1 (shipped as ppo_v1): 61.7%. With
# pretrain.planner={random: 32, refine: 16} and 3.5M steps, seeds 1-5 (2026-12-22): 48.7%, 48.0%,
# 51.3%, 49.7%, 39.7%, 10.4-13.6 min each (docs/results.md). pretrain.teacher=beam made the clone
# worse (21.3% against 28.3% from 600 demonstrations; docs/experiments.md).
SnakeAvoid-v1:
  <<: *v0
  training_families: {dense: 1}
