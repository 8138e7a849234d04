"""Throughput benchmark: SnakeAvoid-v0 beside Gymnasium's MuJoCo Swimmer-v5, the native vector
env, and PPO training with three kinds of VecEnv. Prints one markdown table, writes JSON.

    python -m train.benchmark            # full run (minutes)
    python -m train.benchmark --quick    # smoke run: few steps, no SubprocVecEnv

1. Single env via gymnasium.make (random actions from a seeded action space, reset at episode
   end): env steps/s and simulated seconds per wall second (env.unwrapped.dt), median of
   --repeats repeats of --steps steps; SnakeAvoid's and Swimmer's repeats are interleaved so both
   see the same machine load.
2. gymnasium.make_vec("SnakeAvoid-v0", num_envs=N, num_threads=T) for T = 1, 2: env steps/s
   (N x vector steps / time), per-env cost, 2-thread speedup and, at the largest N, the per-env
   cost relative to the single env's step (the speedup also as the median of the per-repeat
   ratios, each repeat's two runs being back to back, and their range; and as the ratio of the
   median step times with 1 and 2 threads, their steps alternating one by one, which a step
   stalled by the VM's host does not move; the repeats go round every (N, T) in turn, so each
   N's spread over the whole section). Each repeat runs about --steps env steps. With
   NEXT_STEP autoreset the step after an episode's end only resets (no simulation) yet counts
   as a step: ~3-4% of the steps under random actions, which flatters these rows a little.
3. stable-baselines3 PPO (train/hyperparams.yml's SnakeAvoid-v0 block, VecNormalize as in
   train.ppo, torch with one thread) for --ppo-steps timesteps with NativeVecEnv, DummyVecEnv and
   SubprocVecEnv: training steps/s and the share of model.learn's wall time spent inside the
   VecEnv (a timing VecEnvWrapper directly around it: reset, step_async, step_wait).

Actions are drawn before each timed loop, so the timings hold the env (and its wrappers) only.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Hashable
from dataclasses import asdict, dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any, TypeVar

import gymnasium as gym
import tyro

import snake_avoid  # noqa: F401 - registers SnakeAvoid-v0

SNAKE, SWIMMER = "SnakeAvoid-v0", "Swimmer-v5"
THREADS = (1, 2)
PPO_VEC_ENVS = ("native", "dummy", "subproc")
K = TypeVar("K", bound=Hashable)


@dataclass
class Row:
    """One line of the table; `us_per_step` is per env step (per training step for PPO)."""

    part: str
    config: str
    steps_per_s: float
    us_per_step: float
    sim_per_wall: float | None = None
    env_share: float | None = None
    compare: str = ""
    detail: dict[str, Any] = field(default_factory=dict)


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def machine() -> dict[str, Any]:
    cpu = platform.processor() or "unknown"
    try:
        cpu = next(
            line.split(":", 1)[1].strip()
            for line in Path("/proc/cpuinfo").read_text().splitlines()
            if line.startswith("model name")
        )
    except (OSError, StopIteration):
        pass
    return {
        "date": datetime.now().astimezone().isoformat(timespec="seconds"),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "cpu_count": os.cpu_count(),
        "cpu_model": cpu,
        "load_average": [round(x, 2) for x in os.getloadavg()],
    }


def interleave(runs: dict[K, Callable[[], float]], repeats: int) -> dict[K, list[float]]:
    """Each run returns steps/s of one repeat; repeat r of every run happens before repeat r + 1."""
    rates: dict[K, list[float]] = {k: [] for k in runs}
    for _ in range(repeats):
        for k, run in runs.items():
            rates[k].append(run())
    return rates


def single_run(env: gym.Env, steps: int) -> Callable[[], float]:
    def run() -> float:
        actions = [env.action_space.sample() for _ in range(steps)]
        start = time.perf_counter()
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        return steps / (time.perf_counter() - start)

    return run


def vector_run(venv: gym.vector.VectorEnv, vector_steps: int) -> Callable[[], float]:
    def run() -> float:
        actions = [venv.action_space.sample() for _ in range(vector_steps)]
        start = time.perf_counter()
        for a in actions:
            venv.step(a)  # NEXT_STEP autoreset: ended sub-envs reset themselves
        return venv.num_envs * vector_steps / (time.perf_counter() - start)

    return run


def stepwise_speedup(slow: gym.vector.VectorEnv, fast: gym.vector.VectorEnv, vector_steps: int) -> float:
    """The median step time of `slow` over that of `fast`, their steps alternating one by one, so
    that each pair of steps sees the machine of the moment and a stalled step (a core taken away
    for a while) moves neither median. (`fast`'s worker thread waits awake on the other core during
    `slow`'s steps, as between its own. Pausing between blocks of steps instead, longer than it
    stays awake, let Linux wake it onto the caller's core: the 2-thread steps then ran at 1-thread
    speed for the whole block.)"""
    actions = [(slow.action_space.sample(), fast.action_space.sample()) for _ in range(vector_steps)]
    times: tuple[list[float], list[float]] = ([], [])
    for pair in actions:
        for venv, action, ts in zip((slow, fast), pair, times, strict=True):
            start = time.perf_counter()
            venv.step(action)
            ts.append(time.perf_counter() - start)
    return statistics.median(times[0]) / statistics.median(times[1])


def bench_single(steps: int, repeats: int, seed: int) -> list[Row]:
    envs = {SNAKE: gym.make(SNAKE)}
    if importlib.util.find_spec("mujoco") is None:
        log(f"NOTE: {SWIMMER} skipped: the mujoco package is missing (pip install -e '.[bench]').")
    else:
        try:
            envs[SWIMMER] = gym.make(SWIMMER)
        except (gym.error.DependencyNotInstalled, ImportError) as e:
            log(f"NOTE: {SWIMMER} skipped: {e}")
    for env in envs.values():
        env.action_space.seed(seed)
        env.reset(seed=seed)
        single_run(env, min(steps, 10))()  # warm-up
    log(f"single env: {list(envs)}, {repeats} x {steps} steps")
    rates = interleave({k: single_run(env, steps) for k, env in envs.items()}, repeats)
    rows = []
    for k, env in envs.items():
        rate, dt = statistics.median(rates[k]), float(env.unwrapped.dt)
        rows.append(Row("single env", k, rate, 1e6 / rate, rate * dt, detail={"dt": dt, "repeats": rates[k]}))
        env.close()
    if len(rows) == 2:
        ratio = rows[0].sim_per_wall / rows[1].sim_per_wall  # type: ignore[operator]
        rows[0].compare = f"sim s/wall s = {ratio:.2f}x {SWIMMER}'s"
        rows[0].detail["sim_per_wall_ratio_vs_swimmer"] = ratio
    else:
        rows[0].compare = f"no ratio: {SWIMMER} skipped"
    return rows


def bench_vector(sizes: list[int], steps: int, repeats: int, seed: int, single_us: float) -> list[Row]:
    rows = []
    venvs = {(n, t): gym.make_vec(SNAKE, num_envs=n, num_threads=t) for n in sizes for t in THREADS}
    vector_steps = {n: max(10, math.ceil(steps / n)) for n in sizes}
    for venv in venvs.values():
        venv.action_space.seed(seed)
        venv.reset(seed=seed)
    log(
        f"vector env: N = {sizes}, T = {THREADS}, {repeats} rounds of every (N, T), "
        f"{[vector_steps[n] for n in sizes]} vector steps each"
    )
    # Round by round over every configuration, so that each N's repeats spread over the whole
    # section and a spell of a slow core (seconds on this VM) touches few of them.
    rates = interleave({(n, t): vector_run(venv, vector_steps[n]) for (n, t), venv in venvs.items()}, repeats)
    slow = THREADS[0]
    for n in sizes:
        base = statistics.median(rates[n, slow])
        for t in THREADS:
            rate = statistics.median(rates[n, t])
            detail = {"num_envs": n, "num_threads": t, "vector_steps": vector_steps[n], "repeats": rates[n, t]}
            notes = []
            if t != slow:
                # Also the median of the ratios within each round, whose two runs follow each
                # other and so share the machine's speed of the moment (their range shows how
                # much it moved), and the ratio of median step times, steps alternating.
                ratios = [r / b for r, b in zip(rates[n, t], rates[n, slow], strict=True)]
                detail["paired_speedup"] = paired = statistics.median(ratios)
                detail["stepwise_speedup"] = stepwise = stepwise_speedup(
                    venvs[n, slow], venvs[n, t], repeats * vector_steps[n]
                )
                notes.append(
                    f"{t} / {slow} threads: {rate / base:.2f}x (paired {paired:.2f}x, rounds "
                    f"{min(ratios):.2f}-{max(ratios):.2f}x; median steps {stepwise:.2f}x)"
                )
            if n == max(sizes):
                notes.append(f"per-env cost = {1e6 / rate / single_us:.2f}x single env step")
            rows.append(Row("vector env", f"N={n} T={t}", rate, 1e6 / rate, compare="; ".join(notes), detail=detail))
    for venv in venvs.values():
        venv.close()
    return rows


def ppo_setup(seed: int) -> tuple[Any, dict[str, Any]]:
    from train.ppo import Args, load_hyperparams

    args = Args(seed=seed)
    return args, load_hyperparams(args)


def bench_ppo(kinds: list[str], timesteps: int, seed: int) -> list[Row]:
    import torch

    from train.ppo import EnvTimer, build_model

    torch.set_num_threads(1)
    rows = []
    for kind in kinds:
        args, params = ppo_setup(seed)
        args.vec_env = kind
        model = build_model(args, params, wrap=EnvTimer)
        timer = model.get_env().venv  # VecNormalize(EnvTimer(VecEnv))
        log(f"PPO: {kind}, {timesteps} timesteps")
        start = time.perf_counter()
        model.learn(total_timesteps=timesteps)
        total = time.perf_counter() - start
        timer.close()
        rate = model.num_timesteps / total
        rows.append(
            Row(
                "PPO",
                kind,
                rate,
                1e6 / rate,
                env_share=timer.seconds / total,
                detail={"timesteps": model.num_timesteps, "wall_s": total, "env_s": timer.seconds},
            )
        )
    dummy = next((r for r in rows if r.config == "dummy"), None)
    for r in rows:
        if dummy is not None and r is not dummy:
            r.compare = f"{r.steps_per_s / dummy.steps_per_s:.2f}x dummy's training steps/s"
    return rows


def table(rows: list[Row]) -> str:
    def fmt(x: float | None, spec: str) -> str:
        return "" if x is None else format(x, spec)

    lines = [
        "| part | config | steps/s | us/step | sim s / wall s | env share | comparison |",
        "|---|---|---:|---:|---:|---:|---|",
    ]
    lines += [
        f"| {r.part} | {r.config} | {r.steps_per_s:,.0f} | {r.us_per_step:,.1f} | {fmt(r.sim_per_wall, ',.1f')} "
        f"| {fmt(r.env_share, '.0%')} "
        f"| {r.compare} |"
        for r in rows
    ]
    return "\n".join(lines)


@dataclass
class Args:
    """The command line; parse_args fills in the settings left unset (None)."""

    steps: int | None = None
    """Env steps per repeat (unset: 2000; --quick: 100)."""
    repeats: int | None = None
    """Repeats; the table shows the median (unset: 5; --quick: 2)."""
    ppo_steps: int | None = None
    """PPO timesteps per VecEnv (unset: 3 rollouts, 3 n_envs n_steps; --quick: 1 rollout)."""
    vec_envs: list[int] = field(default_factory=lambda: [1, 8, 16, 64])
    """num_envs of the vector env."""
    seed: int = 0
    """Seed of envs, action spaces and PPO."""
    out: Path = Path("bench_out/benchmark.json")
    """JSON output."""
    quick: bool = False
    """Smoke run: few steps and repeats, one rollout, no SubprocVecEnv."""


def parse_args(argv: list[str] | None = None) -> Args:
    """The Args of a command line (default: sys.argv[1:]), with the unset settings filled in."""
    args = tyro.cli(Args, args=argv, prog="python -m train.benchmark", description=__doc__)
    if args.steps is None:
        args.steps = 100 if args.quick else 2000
    if args.repeats is None:
        args.repeats = 2 if args.quick else 5
    if args.ppo_steps is None:
        _, params = ppo_setup(args.seed)
        args.ppo_steps = (1 if args.quick else 3) * int(params["n_envs"]) * int(params["n_steps"])
    if not args.vec_envs or min(args.steps, args.repeats, args.ppo_steps, *args.vec_envs) < 1:
        print("error: --steps, --repeats, --ppo-steps and --vec-envs must be >= 1", file=sys.stderr)
        raise SystemExit(2)
    return args


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    info = machine()
    print(f"# SnakeAvoid benchmark, {info['date']}\n")
    print(
        f"{info['platform']}, Python {info['python']}, {info['cpu_count']} CPUs ({info['cpu_model']}), "
        f"load average {' '.join(map(str, info['load_average']))}\n"
    )
    kinds = [k for k in PPO_VEC_ENVS if not (args.quick and k == "subproc")]

    rows = bench_single(args.steps, args.repeats, args.seed)
    rows += bench_vector(args.vec_envs, args.steps, args.repeats, args.seed, single_us=rows[0].us_per_step)
    rows += bench_ppo(kinds, args.ppo_steps, args.seed)
    print(table(rows))
    if args.quick:
        print("\n(--quick: small sizes, SubprocVecEnv skipped; not for quoting)")

    args.out.parent.mkdir(parents=True, exist_ok=True)
    settings = {k: str(v) if isinstance(v, Path) else v for k, v in asdict(args).items()}
    args.out.write_text(
        json.dumps({"machine": info, "settings": settings, "results": [asdict(r) for r in rows]}, indent=2)
    )
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
