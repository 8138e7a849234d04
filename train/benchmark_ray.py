"""Throughput of the sharded evaluation (snake_avoid.distributed) against the plain run.

    python -m train.benchmark_ray                              # plain, then local Rays of 1 and 2 workers
    python -m train.benchmark_ray --episodes 400 --policies ppo handtuned
    python -m train.benchmark_ray --address HOST:6379          # an existing cluster, all its CPUs

On one machine it runs the same evaluation (`evaluate`, no files) without Ray and with a local
Ray of each `--workers` count (one task per CPU at a time), checks that every report equals the
plain run's, and prints per configuration: wall seconds, episodes (policy x scenario) per second,
the speed-up, the Ray start-up (once per run), and the overhead per episode, the worker-seconds
spent beyond the plain run's: (workers x wall - plain wall) / episodes, and the same in CPU time
(the local cluster's processes and the driver, beside the plain run's CPU time: hardly moved by
other jobs on the machine, unlike wall time), measured with warm workers (a cold run, which also
starts the workers and imports torch in them, is reported apart). From the plain run's CPU per
episode `c`, the CPU overhead `o` and the driver's CPU per episode `d` it estimates (labelled as
an estimate) the throughput of larger clusters: min(CPUs / (c + o), 1 / d). Writes everything to
`--out` (JSON).
"""

from __future__ import annotations

import json
import logging
import math
import os
import statistics
import time
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import tyro

from snake_avoid import distributed
from snake_avoid.evaluation import DEFAULT_SEED, evaluate
from snake_avoid.scenarios import draw_set


@dataclass
class Args:
    policies: list[str] = field(default_factory=lambda: ["ppo"])
    """Designers to evaluate (as python -m snake_avoid.evaluation's --policies)."""
    family: str = "mixed"
    """Scenario family of the seeded draw."""
    episodes: int = 200
    """Scenarios in the set."""
    seed: int = DEFAULT_SEED
    """Seed of the draw."""
    workers: list[int] = field(default_factory=lambda: [1, 2])
    """Local Ray clusters to measure, by CPU count (each a fresh Ray)."""
    address: str | None = None
    """Measure on the existing cluster at this address instead of local Rays."""
    chunk_size: int | None = None
    """Scenarios per task (default: snake_avoid.distributed's, about four tasks per CPU per policy)."""
    repeats: int = 3
    """Warm runs per configuration (the median is reported)."""
    nodes: list[int] = field(default_factory=lambda: [2, 4, 8, 16])
    """Cluster sizes of the estimate, in nodes of `cpus_per_node` CPUs."""
    cpus_per_node: int = 2
    """CPUs of a node in the estimate (this machine's 2 by default)."""
    out: Path = Path("bench_out/benchmark_ray.json")
    """JSON output."""


def parse_args(argv: list[str] | None = None) -> Args:
    """The Args of a command line (default: sys.argv[1:])."""
    return tyro.cli(Args, args=argv, prog="python -m train.benchmark_ray", description=__doc__)


def canonical(report: dict[str, Any]) -> str:
    return json.dumps(report, indent=1, sort_keys=True)


def cluster_cpu() -> float:
    """CPU seconds used so far by this process's descendants: a local Ray's workers, raylet and
    GCS (NaN without psutil). Unlike wall time, hardly moved by other jobs on the machine."""
    try:
        import psutil
    except ImportError:
        return math.nan
    total = 0.0
    for child in psutil.Process().children(recursive=True):
        try:
            times = child.cpu_times()
        except psutil.Error:
            continue
        total += times.user + times.system
    return total


def timed_sharded(args: Args, scenarios: list[Any], expected: str) -> tuple[float, float, float]:
    """(wall seconds, driver CPU seconds, the local cluster's CPU seconds) of one sharded
    evaluation; its report checked."""
    import functools

    runner = functools.partial(distributed.run_sharded, chunk_size=args.chunk_size, use_cache=False)
    wall, cpu, cluster = time.perf_counter(), time.process_time(), cluster_cpu()
    report = evaluate(args.policies, scenarios, None, verbose=False, use_cache=False, runner=runner)
    wall, cpu, cluster = time.perf_counter() - wall, time.process_time() - cpu, cluster_cpu() - cluster
    if canonical(report) != expected:
        raise SystemExit("benchmark_ray: the sharded report differs from the plain run's")
    return wall, cpu, cluster


def measure_cluster(args: Args, scenarios: list[Any], expected: str, label: str, cpus: int | None) -> dict[str, Any]:
    """Start-up, one cold and `repeats` warm runs on a Ray of `cpus` CPUs (or `args.address`)."""
    import ray

    start = time.perf_counter()
    if args.address is not None:
        distributed.connect(args.address)
    else:
        ray.init(num_cpus=cpus, include_dashboard=False, logging_level=logging.WARNING)
    startup = time.perf_counter() - start
    try:
        workers = int(ray.cluster_resources().get("CPU", 0))
        cold = timed_sharded(args, scenarios, expected)[0]
        warm = [timed_sharded(args, scenarios, expected) for _ in range(args.repeats)]
    finally:
        ray.shutdown()
    return {
        "config": label,
        "workers": workers,
        "startup_seconds": startup,
        "cold_seconds": cold,
        "seconds": statistics.median(w for w, _, _ in warm),
        "runs_seconds": [w for w, _, _ in warm],
        "driver_cpu_seconds": statistics.median(c for _, c, _ in warm),
        # (NaN on an existing cluster: its processes are not this one's children.)
        "cluster_cpu_seconds": statistics.median(c for _, _, c in warm) if args.address is None else math.nan,
    }


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    scenarios = draw_set(args.family, args.episodes, args.seed)
    episodes = len(scenarios) * len(args.policies)
    # The plain run (also the reference report), warmed up once (imports, the shipped policy).
    evaluate(args.policies, scenarios[:2], None, verbose=False, use_cache=False)
    plain_runs, plain_cpu, expected = [], [], ""
    for _ in range(args.repeats):
        start, cpu = time.perf_counter(), time.process_time()
        report = evaluate(args.policies, scenarios, None, verbose=False, use_cache=False)
        plain_runs.append(time.perf_counter() - start)
        plain_cpu.append(time.process_time() - cpu)
        expected = canonical(report)
    plain = statistics.median(plain_runs)
    rows: list[dict[str, Any]] = [
        {
            "config": "plain (no Ray)",
            "workers": 1,
            "seconds": plain,
            "runs_seconds": plain_runs,
            # CPU beside wall: on a loaded machine the wall time grows, the CPU time hardly.
            "cpu_seconds": statistics.median(plain_cpu),
        }
    ]
    if args.address is not None:
        rows.append(measure_cluster(args, scenarios, expected, f"Ray at {args.address}", None))
    else:
        for n in args.workers:
            rows.append(measure_cluster(args, scenarios, expected, f"Ray, {n} worker{'s' * (n > 1)}", n))
    cost, cpu_cost = plain / episodes, rows[0]["cpu_seconds"] / episodes
    for row in rows:
        row["episodes_per_second"] = episodes / row["seconds"]
        row["speedup"] = plain / row["seconds"]
        if "startup_seconds" in row:
            row["overhead_per_episode_seconds"] = (row["workers"] * row["seconds"] - plain) / episodes
            row["driver_cpu_per_episode_seconds"] = row["driver_cpu_seconds"] / episodes
            # CPU of the workers, raylet, GCS and driver per episode beyond the plain run's.
            cpu = row["cluster_cpu_seconds"] + row["driver_cpu_seconds"]
            row["cluster_cpu_overhead_per_episode_seconds"] = cpu / episodes - cpu_cost
    ray_rows = [r for r in rows if "startup_seconds" in r]
    driver = max(r["driver_cpu_per_episode_seconds"] for r in ray_rows) if ray_rows else 0.0
    # The estimate from CPU time where it was measured (a node's CPUs its own), else from wall time.
    cpu_overheads = [r["cluster_cpu_overhead_per_episode_seconds"] for r in ray_rows]
    if ray_rows and not any(math.isnan(o) for o in cpu_overheads):
        basis, per_episode = "CPU time", cpu_cost + max(0.0, statistics.median(cpu_overheads))
    else:
        overheads = [r["overhead_per_episode_seconds"] for r in ray_rows] or [0.0]
        basis, per_episode = "wall time", cost + max(0.0, min(overheads))
    estimate = [
        {
            "nodes": n,
            "cpus": n * args.cpus_per_node,
            "episodes_per_second": min(n * args.cpus_per_node / per_episode, 1 / driver if driver else math.inf),
            "driver_bound": bool(driver) and 1 / driver < n * args.cpus_per_node / per_episode,
        }
        for n in args.nodes
    ]
    result = {
        "date": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "machine_cpus": os.cpu_count(),
        "load_average_1_5_15": list(os.getloadavg()),
        "args": {k: str(v) if isinstance(v, Path) else v for k, v in asdict(args).items()},
        "episodes": episodes,
        "plain_seconds_per_episode": cost,
        "plain_cpu_seconds_per_episode": cpu_cost,
        "driver_cpu_per_episode_seconds": driver,
        "estimate_basis": basis,
        "estimate_seconds_per_episode_per_cpu": per_episode,
        "rows": rows,
        "estimate": estimate,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1) + "\n")

    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    what = f"{len(args.policies)} policies x {len(scenarios)} {args.family} scenarios"
    print(f"{episodes} episodes ({what}); load average {load}")
    head = f"{'config':<18} {'wall s':>8} {'ep/s':>8} {'speedup':>8} {'start s':>8} {'cold s':>8}"
    print(f"{head} {'ovh ms/ep':>10} {'cpu ovh ms/ep':>14}")
    for r in rows:
        extra = (
            f"{r['startup_seconds']:>8.2f} {r['cold_seconds']:>8.2f} {1e3 * r['overhead_per_episode_seconds']:>10.2f} "
            f"{1e3 * r['cluster_cpu_overhead_per_episode_seconds']:>14.2f}"
            if "startup_seconds" in r
            else ""
        )
        print(f"{r['config']:<18} {r['seconds']:>8.2f} {r['episodes_per_second']:>8.1f} {r['speedup']:>7.2f}x {extra}")
    print(
        f"\nplain cost {1e3 * cost:.2f} ms/episode ({1e3 * cpu_cost:.2f} CPU-ms), driver {1e3 * driver:.3f} "
        f"CPU-ms/episode; per CPU of a cluster ({basis}): {1e3 * per_episode:.2f} ms/episode"
    )
    print(f"ESTIMATE (not measured; from {basis}) for clusters of nodes like this one:")
    for e in estimate:
        bound = " (driver-bound)" if e["driver_bound"] else ""
        rate = e["episodes_per_second"]
        print(f"  {e['nodes']:>3} nodes x {args.cpus_per_node} CPUs: ~{rate:,.0f} episodes/s{bound}")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
