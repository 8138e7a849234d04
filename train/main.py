"""The main job: a short default training (behaviour cloning of planner demonstrations, then
PPO), then the evaluation of the new policy, the shipped one and the baselines on the default
scenario set (a held-out seeded draw of the `mixed` family).

    python -m train.main                       # quick default (a few minutes)
    python -m train.main --total-timesteps 3000000 --demo-episodes 1000 --episodes 100   # the full run
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import tyro

from snake_avoid.evaluation import DEFAULT_SEED, evaluate, paired_table, table
from snake_avoid.scenarios import draw_set
from train import ppo


@dataclass
class Args:
    total_timesteps: int = 100_000
    """PPO steps of the quick training."""
    demo_episodes: int = 200
    """Planner demonstrations cloned before PPO."""
    episodes: int = 40
    """Evaluation scenarios (mixed family, held-out seed)."""
    out: Path = Path("eval_out")
    """Evaluation output folder."""
    runs_dir: Path = Path("runs")
    """Folder of the training run folder."""


def parse_args(argv: list[str] | None = None) -> Args:
    """The Args of a command line (default: sys.argv[1:]); --help prints each field's docstring."""
    return tyro.cli(Args, args=argv, prog="python -m train.main", description=__doc__)


def ppo_args(args: Args) -> ppo.Args:
    """The training's arguments: `python -m train.ppo` with these flags would run the same."""
    return ppo.Args(
        total_timesteps=args.total_timesteps,
        exp_name="main",
        eval_freq=max(args.total_timesteps // 4, 1),
        eval_episodes=32,
        runs_dir=args.runs_dir,
        overrides=[f"pretrain.episodes={args.demo_episodes}"],
    )


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    run_dir = ppo.train(ppo_args(args))
    scenarios = draw_set("mixed", args.episodes, DEFAULT_SEED)
    report = evaluate([f"ppo:{run_dir}", "ppo", "handtuned", "planner", "no_switch"], scenarios, args.out)
    print(table({name: entry["summary"] for name, entry in report["policies"].items()}))
    print("\npaired (same scenarios):")
    print(paired_table(report["paired"]))


if __name__ == "__main__":
    main()
