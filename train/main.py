"""The main job: a short default training (behaviour cloning of planner demonstrations, then
PPO), then the evaluation of the new policy, the shipped one and the baselines on the main job's
frozen set (200 held-out scenarios of the `mixed` family, `snake_avoid.sets.MAIN`).

    python -m train.main                       # quick default (about 3 minutes)
    python -m train.main --episodes 40         # the first 40 scenarios of the set only
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import tyro

from snake_avoid.evaluation import evaluate, paired_table, table
from snake_avoid.sets import MAIN, build, digest
from train import ppo


@dataclass
class Args:
    total_timesteps: int = 600_000
    """PPO steps of the quick training."""
    learning_rate: str = "lin_3.0e-4"
    """PPO's learning rate, falling linearly to 0 (3x the long training's: over 600k steps from
    1000 demonstrations, 75.0% and 74.3% on mixed_val for seeds 1 and 2, against 73.0% and 72.0%
    at lin_1.0e-4; docs/experiments.md)."""
    demo_episodes: int = 1000
    """Planner demonstrations cloned before PPO."""
    demo_budget: tuple[int, int] = (32, 16)
    """The planner's random and refined candidates per obstacle for the demonstrations (its
    default is 128 and 64: a quarter of its search, about a sixth of its time)."""
    seed: int = 1
    """Seed of the training (PPO, its envs and the demonstrations' scenario draw stay fixed)."""
    episodes: int = MAIN.count
    """Evaluation scenarios: the first this many of the main job's frozen set."""
    out: Path = Path("main_out")
    """Evaluation output folder (refused if not empty, unless --overwrite)."""
    overwrite: bool = False
    """Write into a non-empty --out."""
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
        seed=args.seed,
        eval_freq=max(args.total_timesteps // 4, 1),
        eval_episodes=32,
        runs_dir=args.runs_dir,
        overrides=[
            f"pretrain.episodes={args.demo_episodes}",
            f"pretrain.planner={{random: {args.demo_budget[0]}, refine: {args.demo_budget[1]}}}",
            f"learning_rate={args.learning_rate}",
        ],
    )


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    if args.out.exists() and any(args.out.iterdir()) and not args.overwrite:
        raise SystemExit(f"--out {args.out} is not empty: pass --overwrite to replace its files, or another folder")
    if not 1 <= args.episodes <= MAIN.count:
        raise SystemExit(f"invalid --episodes {args.episodes}: allowed [1, {MAIN.count}]")
    run_dir = ppo.train(ppo_args(args))
    scenarios = build(MAIN.name)[: args.episodes]
    set_spec = {**MAIN.spec(), "count": args.episodes, "sha256": digest(scenarios)}
    specs = [f"ppo:{run_dir}", "ppo", "handtuned", "planner", "no_switch"]
    report = evaluate(specs, scenarios, args.out, set_spec=set_spec)
    print(table({name: entry["summary"] for name, entry in report["policies"].items()}))
    print("\npaired (same scenarios):")
    print(paired_table(report["paired"]))


if __name__ == "__main__":
    main()
