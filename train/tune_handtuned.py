"""Tune the hand-tuned switching rule by grid search on training scenarios.

    python -m train.tune_handtuned            # writes envs/snake_avoid/shipped/handtuned.json

The rule (snake_avoid.baselines.HandTuned) switches to a fixed (w, L) when the head is `trigger`
metres before an obstacle and back to the nominal gait once the tail has passed it. Each grid
point is scored by its success rate on `--episodes` scenarios drawn with `--seed` (never the
evaluation seed); ties go to the smaller mean axis offset.
"""

from __future__ import annotations

import itertools
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import tyro

from snake_avoid.baselines import HANDTUNED_FILE, HandTuned
from snake_avoid.evaluation import evaluate_policy_on
from snake_avoid.scenarios import Family, draw_set

GRID = {
    "w": [0.45, 0.6, 0.75, 0.9, 1.05],
    "L": [1.5, 2.0, 2.5, 3.0, 3.5],
    "trigger": [0.5, 1.5, 2.5, 3.5],
}


@dataclass
class Args:
    family: Family = "mixed"
    """Scenario family of the tuning draw."""
    episodes: int = 60
    """Tuning scenarios: each grid point's success rate is over these."""
    seed: int = 123
    """Seed of the tuning draw (not the evaluation seed)."""
    out: Path = HANDTUNED_FILE
    """JSON file of the chosen constants (what snake_avoid.baselines.HandTuned loads)."""


def parse_args(argv: list[str] | None = None) -> Args:
    """The Args of a command line (default: sys.argv[1:]); --help prints each field's docstring."""
    return tyro.cli(Args, args=argv, prog="python -m train.tune_handtuned", description=__doc__)


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    scenarios = draw_set(args.family, args.episodes, args.seed)
    best = None
    for w, L, trigger in itertools.product(*GRID.values()):
        summary = evaluate_policy_on(HandTuned(w=w, L=L, trigger=trigger), scenarios)
        key = (summary["success_rate"], -summary["mean_max_axis_offset"])
        print(f"w={w:.2f} L={L:.1f} trigger={trigger:.1f}: success {summary['success_rate']:.1%}", flush=True)
        if best is None or key > best[0]:
            best = (key, {"w": w, "L": L, "trigger": trigger}, summary)
    assert best is not None
    record = {
        "constants": best[1],
        "tuning_success_rate": best[2]["success_rate"],
        "grid": GRID,
        "scenarios": {"family": args.family, "episodes": args.episodes, "seed": args.seed},
        "command": " ".join(["python -m train.tune_handtuned", *sys.argv[1:]]),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=1))
    print(f"best {best[1]} with {best[2]['success_rate']:.1%} success -> {args.out}")


if __name__ == "__main__":
    main()
