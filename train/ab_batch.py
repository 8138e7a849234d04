"""A/B of two installed builds of snake_avoid side by side (issue 23: the batch's threads, e.g. the
rayon pool against the core's own worker threads). Each build is a Python interpreter whose
environment has its own snake_avoid installed (a venv per build).

    python -m train.ab_batch --a VENV_A/bin/python --b VENV_B/bin/python --pairs 10

K alternated pairs (a b, b a, a b, ...) of each measurement, every one in a fresh subprocess of
that build's interpreter, run from this repository's root (so `train` is this checkout's and
snake_avoid the build's own):

1. vector: `gym.make_vec("SnakeAvoid-v0", num_envs=16, num_threads=2)`, reset with --seed, the
   same random actions for both builds (the action space seeded with --seed, drawn before the
   timed loop), --warmup steps untimed, then the median wall time of each of --steps steps.
2. ppo: `train.benchmark`'s PPO part on the native VecEnv (train/hyperparams.yml's block: 16 envs,
   2 threads, VecNormalize, torch on one thread) for --ppo-steps timesteps: the share of
   model.learn's wall time spent inside the VecEnv (reset, step_async, step_wait), and those
   seconds per timestep.

Per pair the ratio b / a of each metric; over the pairs their median and two 95% intervals of the
median ratio: the exact binomial order-statistic interval (distribution-free; it needs K >= 6 for
95%, so with fewer pairs the widest one, [min, max], is given with its lower coverage) and a
percentile bootstrap over pairs. A ratio above 1 means b is slower (or spends more of PPO's time
in the env). Issue 23's rule keeps b's change only if the interval excludes 1 in its favour.
Prints a table, writes JSON. Nothing else on the machine should run meanwhile: the script does not
check it, only records the load average.
"""

from __future__ import annotations

import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from datetime import datetime
from pathlib import Path
from typing import Any, Literal

import tyro

ROOT = Path(__file__).resolve().parents[1]
RESULT = "AB_RESULT "
Part = Literal["vector", "ppo"]
# Per part, the metrics a measurement reports (the first is the headline).
METRICS: dict[str, tuple[str, ...]] = {
    "vector": ("median_step_us",),
    "ppo": ("env_share", "env_us_per_timestep"),
}


@dataclass
class Args:
    """The command line. --a and --b are needed unless --measure (the subprocess's own mode)."""

    a: Path | None = None
    """Python interpreter of build a (e.g. a venv's bin/python)."""
    b: Path | None = None
    """Python interpreter of build b."""
    pairs: int = 10
    """K, the alternated pairs (at least 5 for a measurement; 6 for an exact 95% interval)."""
    parts: tuple[Part, ...] = ("vector", "ppo")
    """Measurements to run, each in every pair."""
    num_envs: int = 16
    """Sub-envs of the vector measurement."""
    num_threads: int = 2
    """Threads of the vector measurement."""
    warmup: int = 200
    """Untimed vector steps before the timed ones."""
    steps: int = 3000
    """Timed vector steps (the median step time is over these)."""
    ppo_steps: int = 20480
    """PPO timesteps (10 rollouts of 16 envs x 128 steps)."""
    seed: int = 0
    """Seed of the env, its action space and PPO (the same for every run)."""
    bootstrap: int = 10000
    """Bootstrap resamples of the pairs."""
    out: Path = Path("bench_out/ab_batch.json")
    """JSON output."""
    measure: Part | None = None
    """Internal: run one measurement in this interpreter and print its result line."""


# --- the measurements (run in the subprocess) ---------------------------------------------------


def build_info() -> dict[str, Any]:
    """Where this interpreter's snake_avoid comes from."""
    import snake_avoid
    from snake_avoid import _core

    return {
        "python": sys.executable,
        "prefix": sys.prefix,
        "snake_avoid": str(Path(snake_avoid.__file__).resolve()),
        "core": str(Path(str(_core.__file__)).resolve()),
    }


def measure_vector(args: Args) -> dict[str, Any]:
    import gymnasium as gym

    import snake_avoid  # noqa: F401 - registers SnakeAvoid-v0

    venv = gym.make_vec("SnakeAvoid-v0", num_envs=args.num_envs, num_threads=args.num_threads)
    venv.action_space.seed(args.seed)
    venv.reset(seed=args.seed)
    actions = [venv.action_space.sample() for _ in range(args.warmup + args.steps)]
    for a in actions[: args.warmup]:
        venv.step(a)  # NEXT_STEP autoreset: ended sub-envs reset themselves
    times = []
    for a in actions[args.warmup :]:
        start = time.perf_counter()
        venv.step(a)
        times.append(time.perf_counter() - start)
    venv.close()
    q = statistics.quantiles(times, n=4) if len(times) > 1 else [times[0]] * 3
    return {
        "median_step_us": 1e6 * statistics.median(times),
        "quartiles_us": [1e6 * x for x in q],
        "mean_step_us": 1e6 * statistics.fmean(times),
    }


def measure_ppo(args: Args) -> dict[str, Any]:
    from train.benchmark import bench_ppo

    (row,) = bench_ppo(["native"], args.ppo_steps, args.seed)
    assert row.env_share is not None
    detail = row.detail
    return {
        "env_share": row.env_share,
        "env_us_per_timestep": 1e6 * detail["env_s"] / detail["timesteps"],
        "timesteps_per_s": row.steps_per_s,
        **detail,
    }


def measure(args: Args) -> None:
    assert args.measure is not None
    run = {"vector": measure_vector, "ppo": measure_ppo}[args.measure]
    result = {"build": build_info(), "load_average": list(os.getloadavg()), **run(args)}
    print(RESULT + json.dumps(result), flush=True)


# --- the A/B (run in the parent) ----------------------------------------------------------------


def run_child(python: Path, part: str, args: Args) -> dict[str, Any]:
    cmd = [str(python), "-m", "train.ab_batch", "--measure", part]
    cmd += ["--num-envs", str(args.num_envs), "--num-threads", str(args.num_threads)]
    cmd += ["--warmup", str(args.warmup), "--steps", str(args.steps)]
    cmd += ["--ppo-steps", str(args.ppo_steps), "--seed", str(args.seed)]
    # The build's own snake_avoid, not one a PYTHONPATH points at.
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    lines = [line for line in done.stdout.splitlines() if line.startswith(RESULT)]
    if done.returncode != 0 or len(lines) != 1:
        sys.stderr.write(done.stderr)
        raise SystemExit(f"error: {' '.join(cmd)} failed (exit {done.returncode})")
    result: dict[str, Any] = json.loads(lines[0][len(RESULT) :])
    return result


def batch_threads(core: str) -> str:
    """Which batch threads a built _core carries, from its bytes (a label for the JSON)."""
    data = Path(core).read_bytes()
    workers, rayon = b"snake-batch-" in data, b"rayon" in data
    return "workers" if workers and not rayon else "rayon" if rayon and not workers else "unknown"


def check_builds(infos: dict[str, dict[str, Any]], same_python: bool) -> None:
    """Each build's snake_avoid lies in its interpreter's environment, and two interpreters are
    two builds (else the A/B would compare one build with itself, or with an editable install)."""
    for name, info in infos.items():
        prefix = Path(info["prefix"]).resolve()
        for key in ("snake_avoid", "core"):
            if not Path(info[key]).is_relative_to(prefix):
                raise SystemExit(f"error: build {name}'s {key} is {info[key]}, outside its environment {prefix}")
    if not same_python and len(infos) == 2 and infos["a"]["core"] == infos["b"]["core"]:
        raise SystemExit(f"error: both interpreters load the same build {infos['a']['core']}")


def order_interval(values: list[float], level: float = 0.95) -> tuple[float, float, float]:
    """The exact distribution-free interval of the median, [x_(j), x_(K+1-j)] for the largest j
    with coverage >= level, and its coverage; [min, max] with its coverage if none reaches level."""
    xs, k = sorted(values), len(values)
    below = [math.comb(k, i) / 2**k for i in range(k + 1)]  # P(Bin(k, 1/2) = i)
    j, cdf = 1, below[0]  # cdf = P(Bin < j)
    while j < (k + 1) / 2 and 1 - 2 * (cdf + below[j]) >= level:
        cdf += below[j]
        j += 1
    return xs[j - 1], xs[k - j], 1 - 2 * cdf


def summary(ratios: list[float], args: Args) -> dict[str, Any]:
    lo, hi, coverage = order_interval(ratios)
    from snake_avoid.statistics import bootstrap_interval

    blo, bhi = bootstrap_interval(ratios, statistics.median, samples=args.bootstrap, seed=args.seed)
    return {
        "ratios_b_over_a": ratios,
        "median_ratio": statistics.median(ratios),
        "order_interval": [lo, hi],
        "order_interval_coverage": coverage,
        "bootstrap_interval": [blo, bhi],
        "order_interval_excludes_1": not lo <= 1 <= hi,
        "bootstrap_interval_excludes_1": not blo <= 1 <= bhi,
    }


def machine() -> dict[str, Any]:
    return {
        "date": datetime.now().astimezone().isoformat(timespec="seconds"),
        "platform": platform.platform(),
        "cpu_count": os.cpu_count(),
        "load_average": list(os.getloadavg()),
    }


def ab(args: Args) -> None:
    if args.a is None or args.b is None:
        raise SystemExit("error: --a and --b (the two builds' Python interpreters) are needed")
    if min(args.pairs, args.steps, args.ppo_steps, args.num_envs, args.num_threads, args.bootstrap) < 1:
        raise SystemExit("error: --pairs, --steps, --ppo-steps, --num-envs, --num-threads, --bootstrap must be >= 1")
    if not args.parts:
        raise SystemExit("error: --parts needs at least one of vector, ppo")
    if args.pairs < 5:
        print(f"NOTE: {args.pairs} pairs, fewer than 5: not a measurement", file=sys.stderr)
    pythons = {"a": args.a, "b": args.b}
    same_python = args.a.resolve() == args.b.resolve()
    start_machine = machine()
    runs: list[dict[str, Any]] = []
    infos: dict[str, dict[str, Any]] = {}
    for k in range(args.pairs):
        order = ("a", "b") if k % 2 == 0 else ("b", "a")
        for part in args.parts:
            for name in order:
                start = time.perf_counter()
                result = run_child(pythons[name], part, args)
                wall = time.perf_counter() - start
                info = result.pop("build")
                if name not in infos:
                    infos[name] = info
                    check_builds({name: info}, same_python)
                elif info != infos[name]:
                    raise SystemExit(f"error: build {name} changed during the A/B: {infos[name]} then {info}")
                runs.append({"pair": k, "part": part, "build": name, "wall_s": wall, **result})
                headline = METRICS[part][0]
                print(
                    f"pair {k + 1}/{args.pairs} {part} {name}: {headline} {result[headline]:.4g} ({wall:.1f} s)",
                    file=sys.stderr,
                    flush=True,
                )
    check_builds(infos, same_python)
    for info in infos.values():
        info["batch_threads"] = batch_threads(info["core"])

    results: dict[str, Any] = {}
    for part in args.parts:
        for metric in METRICS[part]:
            a, b = ([r[metric] for r in runs if r["part"] == part and r["build"] == name] for name in ("a", "b"))
            results[f"{part}.{metric}"] = {"a": a, "b": b, **summary([y / x for x, y in zip(a, b, strict=True)], args)}

    print(f"# A/B of two builds, {start_machine['date']}, {args.pairs} alternated pairs\n")
    for name in pythons:
        print(f"- {name}: {infos[name]['python']} ({infos[name]['batch_threads']}): {infos[name]['core']}")
    print()
    print("| metric | a (median) | b (median) | b / a per pair | median b / a | exact CI (coverage) | bootstrap 95% |")
    print("|---|---:|---:|---|---:|---|---|")
    for key, r in results.items():
        per_pair = " ".join(f"{x:.3f}" for x in r["ratios_b_over_a"])
        lo, hi = r["order_interval"]
        blo, bhi = r["bootstrap_interval"]
        print(
            f"| {key} | {statistics.median(r['a']):.4g} | {statistics.median(r['b']):.4g} | {per_pair} "
            f"| {r['median_ratio']:.3f} | {lo:.3f}-{hi:.3f} ({r['order_interval_coverage']:.1%}) "
            f"| {blo:.3f}-{bhi:.3f} |"
        )
    if args.pairs < 5:
        print("\n(fewer than 5 pairs: not a measurement)")

    args.out.parent.mkdir(parents=True, exist_ok=True)
    settings = {k: str(v) if isinstance(v, Path) else v for k, v in asdict(args).items()}
    record = {
        "machine": {"start": start_machine, "end": machine()},
        "settings": settings,
        "builds": infos,
        "results": results,
        "runs": runs,
    }
    args.out.write_text(json.dumps(record, indent=2))
    print(f"\nwrote {args.out}")


def main(argv: list[str] | None = None) -> None:
    args = tyro.cli(Args, args=argv, prog="python -m train.ab_batch", description=__doc__)
    if args.measure is not None:
        measure(args)
    else:
        ab(args)


if __name__ == "__main__":
    main()
