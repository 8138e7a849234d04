"""What a decision costs: the planner's planning time per episode divided by that episode's
decisions, against the learned policy's call as the evaluation makes it (normalisation
included), one observation at a time and in batches of 64.

    python -m train.benchmark_decisions                  # ~1 min
    python -m train.benchmark_decisions --set dense_val --episodes 30 --calls 20000

Prints a table and writes JSON (`--out`). Medians: the planner's over episodes, the policy's over
single calls timed one by one (at least 10^4).
"""

from __future__ import annotations

import json
import platform
import statistics
import time
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
import tyro

from snake_avoid.baselines import Planner
from snake_avoid.evaluation import make_policy
from snake_avoid.sets import SETS, build


@dataclass
class Args:
    set: str = "dense_val"
    """Frozen set whose first scenarios the planner plans (a validation set)."""
    episodes: int = 20
    """Scenarios planned."""
    policy: str = "ppo"
    """The learned policy (an evaluation spec: ppo or ppo:FOLDER)."""
    calls: int = 10_000
    """Timed policy calls of each batch size."""
    out: Path | None = None
    """JSON file for the figures."""


def planner_seconds_per_decision(set_name: str, episodes: int) -> list[float]:
    """Per episode: planning time / decisions of the planned episode."""
    env = gym.make("SnakeAvoid-v1")
    planner = Planner()
    per_decision = []
    for scenario in build(set_name)[:episodes]:
        env.reset(options={"scenario": scenario.to_dict()})
        start = time.perf_counter()
        planner.reset(env.unwrapped)  # plans the whole episode
        seconds = time.perf_counter() - start
        decisions = 0
        obs = None
        while True:
            obs, _, terminated, truncated, _ = env.step(planner.act(obs))
            decisions += 1
            if terminated or truncated:
                break
        per_decision.append(seconds / decisions)
    return per_decision


def policy_seconds_per_decision(spec: str, calls: int, batch: int) -> list[float]:
    """Per call: the call's time / its batch size."""
    policy = make_policy(spec)
    rng = np.random.default_rng(0)
    obs = rng.uniform(-1, 1, (calls + 100, batch, policy.card.obs_dim)).astype(np.float32)
    call = policy.act if batch == 1 else policy.act_batch
    times = []
    for i in range(calls + 100):
        x = obs[i, 0] if batch == 1 else obs[i]
        start = time.perf_counter_ns()
        call(x)
        times.append((time.perf_counter_ns() - start) * 1e-9 / batch)
    return times[100:]  # the first calls warm up


def main(argv: list[str] | None = None) -> None:
    args = tyro.cli(Args, args=argv, prog="python -m train.benchmark_decisions", description=__doc__)
    if args.set not in SETS or args.episodes < 1 or args.calls < 1:
        raise SystemExit(f"invalid --set {args.set!r} (allowed {sorted(SETS)}), --episodes or --calls (>= 1)")
    planner = statistics.median(planner_seconds_per_decision(args.set, args.episodes))
    one = statistics.median(policy_seconds_per_decision(args.policy, args.calls, 1))
    many = statistics.median(policy_seconds_per_decision(args.policy, args.calls, 64))
    figures = {
        "machine": f"{platform.machine()}, {platform.python_version()}",
        "set": args.set,
        "episodes": args.episodes,
        "calls": args.calls,
        "planner_us_per_decision": planner * 1e6,
        "policy_batch1_us_per_decision": one * 1e6,
        "policy_batch64_us_per_decision": many * 1e6,
        "planner_over_batch1": planner / one,
        "planner_over_batch64": planner / many,
    }
    print(f"{'per decision':<28}{'median':>12}{'planner / this':>16}")
    print(f"{'planner (plan / decisions)':<28}{planner * 1e6:>10.0f}us{'':>16}")
    print(f"{'policy, batch 1':<28}{one * 1e6:>10.1f}us{planner / one:>15.0f}x")
    print(f"{'policy, batch 64':<28}{many * 1e6:>10.2f}us{planner / many:>15.0f}x")
    if args.out is not None:
        args.out.write_text(json.dumps(figures, indent=1) + "\n")


if __name__ == "__main__":
    main()
