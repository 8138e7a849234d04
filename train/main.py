"""The main job: a short default training (behaviour cloning of planner demonstrations, then
PPO), then the evaluation of the new policy, the shipped one and the baselines on the default
scenario set (a held-out seeded draw of the `mixed` family).

    python -m train.main                       # quick default (a few minutes)
    python -m train.main --total-timesteps 3000000 --demo-episodes 1000 --episodes 100   # the full run
"""

from __future__ import annotations

import argparse
from pathlib import Path

from snake_avoid.evaluation import DEFAULT_SEED, evaluate, table
from snake_avoid.scenarios import draw_set
from train import ppo


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--total-timesteps", type=int, default=100_000, help="PPO steps of the quick training")
    p.add_argument("--demo-episodes", type=int, default=200, help="planner demonstrations cloned before PPO")
    p.add_argument("--episodes", type=int, default=40, help="evaluation scenarios (mixed family, held-out seed)")
    p.add_argument("--out", type=Path, default=Path("eval_out"), help="evaluation output folder")
    p.add_argument("--runs-dir", type=Path, default=Path("runs"), help="folder of the training run folder")
    args = p.parse_args(argv)
    run_dir = ppo.train(
        ppo.parse_args(
            [
                "--total-timesteps",
                str(args.total_timesteps),
                "--exp-name",
                "main",
                "--eval-freq",
                str(max(args.total_timesteps // 4, 1)),
                "--eval-episodes",
                "32",
                "--runs-dir",
                str(args.runs_dir),
                "--overrides",
                f"pretrain.episodes={args.demo_episodes}",
            ]
        )
    )
    scenarios = draw_set("mixed", args.episodes, DEFAULT_SEED)
    report = evaluate([f"ppo:{run_dir}", "ppo", "handtuned", "planner", "no_switch"], scenarios, args.out)
    print(table(report))


if __name__ == "__main__":
    main()
