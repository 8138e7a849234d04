"""Sharded evaluation on Ray (`pip install ".[ray]"`): the scenario set split over Ray tasks.

    python -m snake_avoid.evaluation --set dense --policies ppo handtuned --ray            # a local Ray for the run
    python -m snake_avoid.evaluation --set dense --policies ppo handtuned --ray HOST:6379  # an existing cluster

`run_sharded` returns, per policy spec, its `Episode` records in scenario order, which
`snake_avoid.evaluation.evaluate(..., runner=...)` turns into the same report.json, byte for byte,
as the run without Ray:

- The set is cut into chunks of consecutive scenario indices, one Ray task per (policy, chunk).
  Each task builds the policy and the env itself from the policy's spec, the env id and the
  overrides, and runs its scenarios with `evaluation.run_episode`, each passed at reset: what an
  episode does depends on its scenario only, never on the worker, the chunk or the order.
- A task whose worker dies is run again (`max_retries`, Ray's retry of system failures); the
  results are keyed by chunk, so a scenario is never lost or counted twice. Setting
  `SNAKE_AVOID_RAY_FAULT_DIR` to a folder makes every task exit on its first attempt (it leaves a
  marker there first): the fault injection of the tests.
- An error in a task (bad input: a scenario the env refuses, a policy folder the worker cannot
  read) is not retried; the run stops with `DistributedError` naming the policy, the scenario
  and the error.
- An interrupted or failed run writes no report.json; with `out` given it writes
  `report.partial.json`: `{"complete": false, "missing": {policy: [indices]}, "episodes": ...}`.
- Progress: a tqdm bar over completed tasks on a terminal, nothing elsewhere.
- Memory: an episode's head path (not in the report) is kept only for the first scenario of each
  family in each chunk, which covers the ones the plots draw.

Policy folders (`ppo:FOLDER`) are read by the workers: on a cluster of several machines the folder
must be at the same path on every node (a shared file system), see docs/distributed.md.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import logging
import math
import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from snake_avoid.scenarios import Scenario

__all__ = ["DistributedError", "FAULT_ENV", "connect", "chunks", "run_sharded"]

#: Fault injection: a folder; every task exits (os._exit) on its first attempt, leaving a marker.
FAULT_ENV = "SNAKE_AVOID_RAY_FAULT_DIR"
#: Seconds to wait for a cluster's address to answer (TCP), then for Ray to join it there.
CONNECT_TIMEOUT = 5.0
JOIN_TIMEOUT = 20.0
#: Default retries of a task whose worker died.
MAX_RETRIES = 3


class DistributedError(RuntimeError):
    """A sharded run that cannot go on: Ray missing, a cluster unreachable, a task's error."""


class ScenarioError(Exception):
    """Raised in a task: the policy and scenario that failed, and why (a plain message, so that
    it pickles whatever the original error held)."""


def _ray() -> Any:
    try:
        return importlib.import_module("ray")
    except ImportError:
        raise DistributedError('Ray is not installed: pip install ".[ray]"') from None


def _host_port(address: str) -> tuple[str, int] | None:
    """(host, port) of a "HOST:PORT" or "ray://HOST:PORT" address; None for "auto"."""
    text = address.removeprefix("ray://")
    if text == "auto":
        return None
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise DistributedError(f"invalid Ray address {address!r}: allowed HOST:PORT, ray://HOST:PORT or auto")
    return host.strip("[]"), int(port)


def connect(address: str | None, num_cpus: int | None = None) -> bool:
    """Make this process a Ray driver: `address` None starts a local Ray for the run (`num_cpus`
    CPUs, default all), else joins the cluster at `address`. Does nothing if Ray is already
    initialised (then the caller's cluster is used). True if it initialised Ray (and so should
    shut it down). An address that does not answer within CONNECT_TIMEOUT seconds, or where Ray
    cannot join a cluster within JOIN_TIMEOUT more (ray.init itself would wait for minutes),
    raises DistributedError naming it."""
    ray = _ray()
    if ray.is_initialized():
        return False
    if address is not None:
        target = _host_port(address)
        if target is not None:
            try:
                socket.create_connection(target, timeout=CONNECT_TIMEOUT).close()
            except OSError as e:
                raise DistributedError(
                    f"Ray cluster at {address} is unreachable ({type(e).__name__}: {e}): start it with "
                    f"`ray start --head` on that machine and pass the address it prints"
                ) from None
        _probe(address)
    try:
        ray.init(
            address=address,
            num_cpus=num_cpus if address is None else None,
            include_dashboard=False,
            logging_level=logging.WARNING,
        )
    except (ConnectionError, RuntimeError, ValueError) as e:
        where = "a local Ray" if address is None else f"the Ray cluster at {address}"
        raise DistributedError(f"could not start or join {where}: {type(e).__name__}: {e}") from None
    return True


def _probe(address: str) -> None:
    """Join the cluster at `address` from a child process, which is ended after JOIN_TIMEOUT
    seconds: ray.init in this process could not be interrupted."""
    code = "import sys, ray; ray.init(address=sys.argv[1], include_dashboard=False, logging_level='ERROR')"
    try:
        probe = subprocess.run(
            [sys.executable, "-c", code, address], capture_output=True, text=True, timeout=JOIN_TIMEOUT
        )
    except subprocess.TimeoutExpired:
        raise DistributedError(
            f"Ray cluster at {address} did not answer as a Ray cluster within {JOIN_TIMEOUT:.0f} s "
            f"(the port is open: is it the address `ray start --head` printed?)"
        ) from None
    if probe.returncode != 0:
        lines = [line for line in probe.stderr.splitlines() if line.strip()]
        raise DistributedError(f"could not join the Ray cluster at {address}: {lines[-1] if lines else 'no message'}")


def chunks(count: int, size: int) -> list[range]:
    """Consecutive index ranges of at most `size` covering range(count)."""
    return [range(start, min(start + size, count)) for start in range(0, count, size)]


def default_chunk_size(count: int, cpus: int) -> int:
    """About four tasks per CPU for each policy (load balance), from 1 to 100 scenarios each."""
    return max(1, min(100, math.ceil(count / (4 * max(cpus, 1)))))


def _fault_marker(folder: str, spec: str, start: int) -> Path:
    key = hashlib.sha256(spec.encode()).hexdigest()[:12]
    return Path(folder) / f"{key}_{start}.attempted"


def run_chunk(
    spec: str,
    load_spec: str,
    env_id: str,
    overrides: dict[str, Any],
    start: int,
    scenarios: Sequence[Scenario],
    fault_dir: str | None = None,
) -> list[Any]:
    """The body of a task (also callable without Ray): `load_spec`'s policy (`spec` with its
    folder made absolute) on `scenarios`, the set's `start`, `start + 1`, ... Episodes in order."""
    from snake_avoid import evaluation

    if fault_dir is not None:
        marker = _fault_marker(fault_dir, spec, start)
        if not marker.exists():
            marker.parent.mkdir(parents=True, exist_ok=True)
            marker.write_text(f"{os.getpid()}\n")
            os._exit(17)  # a worker that dies: Ray runs the task again
    try:
        policy = evaluation.make_policy(load_spec)
        env, _, _ = evaluation.policy_env(policy, env_id, overrides)
    except Exception as e:
        raise ScenarioError(f"policy {spec} could not be built on the worker: {type(e).__name__}: {e}") from None
    episodes = []
    families: set[str] = set()
    try:
        for i, scenario in enumerate(scenarios, start):
            try:
                episode = evaluation.run_episode(env, policy, scenario, index=i)
            except Exception as e:
                raise ScenarioError(f"policy {spec} failed on scenario {i}: {type(e).__name__}: {e}") from None
            if scenario.family in families:
                episode.head_path = []  # not in the report; the plots show each family's first scenario
            families.add(scenario.family)
            episodes.append(episode)
    finally:
        env.close()
    return episodes


def load_spec_of(spec: str) -> str:
    """`spec` as a worker reads it: a `ppo:FOLDER` with the folder made absolute (a worker's
    working folder is not the driver's)."""
    if spec.startswith("ppo:"):
        return "ppo:" + str(Path(spec[4:]).resolve())
    return spec


def _is_cached(spec: str, env_id: str, overrides: dict[str, Any], set_sha256: str | None) -> bool:
    """Whether `evaluation.run_policy` would take `spec`'s episodes from the planner cache. Also
    builds the policy and its env on the driver, so that a bad spec fails before any task."""
    from snake_avoid import baselines, evaluation

    try:
        policy = evaluation.make_policy(load_spec_of(spec))
        env, policy_env_id, kwargs = evaluation.policy_env(policy, env_id, overrides)
    except Exception as e:
        raise DistributedError(f"policy {spec}: {type(e).__name__}: {e}") from None
    env.close()
    if not isinstance(policy, baselines.Planner) or set_sha256 is None:
        return False
    key = evaluation.planner_cache_key(set_sha256, policy_env_id, kwargs, policy)
    return (evaluation.cache_dir() / "planner" / f"{key}.json").is_file()


@contextmanager
def _driver(address: str | None, num_cpus: int | None) -> Iterator[Any]:
    ray = _ray()
    started = connect(address, num_cpus)
    try:
        yield ray
    finally:
        if started:
            ray.shutdown()


def _progress(total: int) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, desc="ray tasks", unit="task", leave=False, disable=not sys.stderr.isatty())


def run_sharded(
    policy_specs: Sequence[str],
    scenarios: Sequence[Scenario],
    env_id: str,
    overrides: dict[str, Any],
    *,
    address: str | None = None,
    num_cpus: int | None = None,
    chunk_size: int | None = None,
    max_retries: int = MAX_RETRIES,
    out: Path | None = None,
    set_spec: dict[str, Any] | None = None,
    use_cache: bool = True,
) -> dict[str, list[Any]]:
    """Every policy of `policy_specs` on every scenario, over Ray tasks: {spec: its Episodes in
    scenario order}. A planner whose episodes on this set are cached is left out (evaluate reads
    the cache, as without Ray). `address`/`num_cpus`: see `connect`; `out`: where an interrupted
    or failed run leaves report.partial.json; `set_spec` is recorded there."""
    set_sha256 = (set_spec or {}).get("sha256")
    todo = [s for s in dict.fromkeys(policy_specs) if not (use_cache and _is_cached(s, env_id, overrides, set_sha256))]
    if not todo or not scenarios:
        return {}
    fault_dir = os.environ.get(FAULT_ENV) or None
    with _driver(address, num_cpus) as ray:
        size = chunk_size or default_chunk_size(len(scenarios), int(ray.cluster_resources().get("CPU", 1)))
        task = ray.remote(num_cpus=1, max_retries=max_retries)(run_chunk)
        pending: dict[Any, tuple[str, range]] = {}
        for spec in todo:
            for block in chunks(len(scenarios), size):
                ref = task.remote(
                    spec,
                    load_spec_of(spec),
                    env_id,
                    overrides,
                    block.start,
                    list(scenarios[block.start : block.stop]),
                    fault_dir,
                )
                pending[ref] = (spec, block)
        done: dict[str, dict[int, Any]] = {spec: {} for spec in todo}
        bar = _progress(len(pending))
        try:
            while pending:
                ready, _ = _wait(ray, list(pending))
                for ref in ready:
                    spec, block = pending.pop(ref)
                    episodes = _get(ray, ref, spec, block)
                    got = [e.scenario for e in episodes]
                    if got != list(block):
                        raise DistributedError(f"policy {spec}: the task of {_span(block)} returned scenarios {got}")
                    for e in episodes:
                        done[spec][e.scenario] = e
                    bar.update(1)
        except BaseException as e:
            for ref in pending:
                ray.cancel(ref, force=True)
            if out is not None:
                path = _write_partial(out, scenarios, done, set_spec, env_id, overrides, e)
                print(f"{type(e).__name__}: wrote {path} (no report.json)", file=sys.stderr, flush=True)
            raise
        finally:
            bar.close()
    if out is not None:
        (out / "report.partial.json").unlink(missing_ok=True)  # a finished run leaves no stale one
    return {spec: [done[spec][i] for i in range(len(scenarios))] for spec in todo}


def _wait(ray: Any, refs: list[Any]) -> tuple[list[Any], list[Any]]:
    """The tasks of `refs` finished within half a second, and the others (a module function:
    the tests interrupt it). One call per half second, not per task: cheap for 10^4 tasks."""
    ready, rest = ray.wait(refs, num_returns=len(refs), timeout=0.5)
    return list(ready), list(rest)


def _span(block: range) -> str:
    """ "scenario 3" or "scenarios 0-9"."""
    return f"scenario {block.start}" if len(block) == 1 else f"scenarios {block.start}-{block.stop - 1}"


def _get(ray: Any, ref: Any, spec: str, block: range) -> list[Any]:
    """A task's episodes; its error as DistributedError naming the policy and scenarios."""
    exceptions = importlib.import_module("ray.exceptions")
    try:
        episodes: list[Any] = ray.get(ref)
    except exceptions.RayTaskError as e:
        cause = getattr(e, "cause", None)
        if isinstance(cause, ScenarioError):  # names the policy and the scenario
            raise DistributedError(f"a Ray task failed: {cause}") from None
        what = f"{type(cause).__name__}: {cause}"
        raise DistributedError(f"a Ray task failed (policy {spec}, {_span(block)}): {what}") from None
    except (exceptions.WorkerCrashedError, exceptions.TaskCancelledError, exceptions.RayError) as e:
        raise DistributedError(
            f"policy {spec}, {_span(block)}: the task was lost after its retries: "
            f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"
        ) from None
    return episodes


def _write_partial(
    out: Path,
    scenarios: Sequence[Scenario],
    done: dict[str, dict[int, Any]],
    set_spec: dict[str, Any] | None,
    env_id: str,
    overrides: dict[str, Any],
    error: BaseException,
) -> Path:
    """report.partial.json: the episodes finished so far and the indices missing, marked incomplete."""
    from snake_avoid import evaluation

    n = len(scenarios)
    partial = {
        "schema_version": evaluation.SCHEMA_VERSION,
        "complete": False,
        "reason": f"{type(error).__name__}: {error}",
        "set": set_spec,
        "env": {"id": env_id, "overrides": overrides},
        "missing": {spec: [i for i in range(n) if i not in got] for spec, got in done.items()},
        "episodes": {spec: [got[i].record() for i in sorted(got)] for spec, got in done.items()},
        "written": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    out.mkdir(parents=True, exist_ok=True)
    path = out / "report.partial.json"
    evaluation.write_atomic(path, json.dumps(partial, indent=1, sort_keys=True) + "\n")
    return path
