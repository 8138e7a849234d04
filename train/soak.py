"""Soak benchmark (issue 22): the env's whole life cycle over and over, with the process's memory
reported as it goes, to show that nothing leaks or drifts.

    python -m train.soak                        # 10 min, a line every 30 s
    python -m train.soak --seconds 3600 --every 120 --out soak.json

Each round makes a single env (SnakeAvoid-v1 or v0, with frames), resets it with a new seed,
steps it with random actions to the end of its episode rendering every `render_every` steps, then
closes it; steps a native vector env of `vector_envs` sub-envs `vector_steps` times (autoreset),
resets it, and closes it; runs a Simulator for a simulated minute; round-trips a scenario file;
and refuses a few bad calls. The lines report the counts and the resident memory (RSS, from
/proc/self/statm; elsewhere the peak from getrusage), and the last one its growth after the first
interval (the warm-up: allocators, caches and imports settle in it). A benchmark, not a test: it
asserts nothing unless `--max-growth-mib` is given (then it exits 1 beyond it).
"""

from __future__ import annotations

import json
import os
import resource
import sys
import tempfile
import time
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
import tyro

import snake_avoid
from snake_avoid import InvalidParameterError, Simulator
from snake_avoid.scenarios import load, sample, save


@dataclass
class Args:
    seconds: float = 600.0
    """How long to run, s."""
    every: float = 30.0
    """Seconds between report lines."""
    vector_envs: int = 8
    """Sub-envs of the vector env of each round."""
    vector_steps: int = 100
    """Steps of the vector env per round."""
    render_every: int = 10
    """Render a frame every this many single-env steps."""
    seed: int = 0
    max_growth_mib: float | None = None
    """Exit with status 1 if RSS grows by more than this after the warm-up."""
    out: Path | None = None
    """JSON file of the report lines."""


@dataclass
class Counts:
    rounds: int = 0
    steps: int = 0
    vector_steps: int = 0
    resets: int = 0
    makes: int = 0
    renders: int = 0
    refusals: int = 0


def rss_mib() -> float:
    """The process's resident memory, MiB (the peak where /proc is missing)."""
    try:
        pages = int(Path("/proc/self/statm").read_text().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return peak / 2**20 if sys.platform == "darwin" else peak / 2**10


def one_round(args: Args, counts: Counts, rng: np.random.Generator, folder: Path) -> None:
    env_id = "SnakeAvoid-v1" if counts.rounds % 2 == 0 else "SnakeAvoid-v0"
    env = gym.make(env_id, render_mode="rgb_array")
    counts.makes += 1
    env.reset(seed=int(rng.integers(2**31)))
    counts.resets += 1
    for k in range(1000):
        _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 3))
        counts.steps += 1
        if k % args.render_every == 0:
            env.render()
            counts.renders += 1
        if terminated or truncated:
            break
    env.close()

    venv = gym.make_vec("SnakeAvoid-v1", num_envs=args.vector_envs)
    counts.makes += 1
    venv.reset(seed=int(rng.integers(2**31)))
    counts.resets += 1
    for _ in range(args.vector_steps):
        venv.step(rng.uniform(-1, 1, (args.vector_envs, 3)))
        counts.vector_steps += args.vector_envs
    venv.reset()
    counts.resets += 1
    venv.close()

    sim = Simulator(n=int(rng.integers(6, 17)), dt=0.05, speed=1.0, torque_limit=10.0)
    sim.switch(0.6, 2.0, at_eta=3.0)
    sim.run(60.0)

    path = folder / "scenarios.json"
    save([sample("dense", rng) for _ in range(5)], path)
    load(path)
    for bad in ([np.nan, 0, 0], ["a", 0, 0], [10**400, 0, 0]):
        try:
            env.step(bad)
        except InvalidParameterError:
            counts.refusals += 1
    counts.rounds += 1


def main(argv: list[str] | None = None) -> int:
    args = tyro.cli(Args, args=argv, prog="python -m train.soak", description=__doc__)
    if args.seconds <= 0 or args.every <= 0 or args.vector_envs < 1 or args.render_every < 1:
        raise SystemExit("invalid --seconds, --every (> 0), --vector-envs or --render-every (>= 1)")
    warnings.filterwarnings("ignore", message=".*is out of date", category=DeprecationWarning)
    counts, rng = Counts(), np.random.default_rng(args.seed)
    lines: list[dict[str, float]] = []
    start = time.perf_counter()
    next_report = 0.0
    print(f"snake_avoid {snake_avoid.__version__}: soak for {args.seconds:g} s")
    header = f"{'elapsed[s]':>10}{'rounds':>8}{'steps':>9}{'vec steps':>11}{'resets':>8}{'makes':>7}"
    print(header + f"{'renders':>9}{'rss[MiB]':>10}")
    with tempfile.TemporaryDirectory() as tmp:
        while True:
            elapsed = time.perf_counter() - start
            if elapsed >= next_report or elapsed >= args.seconds:
                line = {"elapsed": elapsed, **asdict(counts), "rss_mib": rss_mib()}
                lines.append(line)
                print(
                    f"{elapsed:>10.1f}{counts.rounds:>8}{counts.steps:>9}{counts.vector_steps:>11}"
                    f"{counts.resets:>8}{counts.makes:>7}{counts.renders:>9}{line['rss_mib']:>10.1f}",
                    flush=True,
                )
                next_report += args.every
            if elapsed >= args.seconds:
                break
            one_round(args, counts, rng, Path(tmp))
    # The first interval is the warm-up: growth is measured from its end.
    base = lines[1] if len(lines) > 2 else lines[0]
    growth = lines[-1]["rss_mib"] - base["rss_mib"]
    hours = (lines[-1]["elapsed"] - base["elapsed"]) / 3600
    rate = f", {growth / hours:+.1f} MiB/h" if hours > 0 else ""
    print(f"RSS growth after the warm-up: {growth:+.1f} MiB{rate}; {counts.refusals} bad calls refused")
    if args.out is not None:
        args.out.write_text(json.dumps({"args": {k: str(v) for k, v in asdict(args).items()}, "lines": lines}) + "\n")
    if args.max_growth_mib is not None and growth > args.max_growth_mib:
        print(f"RSS grew by more than --max-growth-mib {args.max_growth_mib:g}")
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
