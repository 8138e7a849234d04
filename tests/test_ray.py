"""Ray (`pip install ".[ray]"`): the sharded evaluation gives the local run's report.json byte for
byte, with tasks that die and are retried too; an interrupted run leaves only a partial report;
bad input and an unreachable cluster end with a message naming them; the RLlib creator makes the
env in a worker from Ray's registry; a 2-trial sweep of a tiny training leaves two complete run
folders, ASHA stops trailing trials, a finished sweep resumes to the same summary, and a bad sweep
file is named with its key.

The tests share one local Ray cluster of 2 CPUs (a session fixture). Without Ray they fail at the
import below, never skip: Ray is part of what CI tests."""

from __future__ import annotations

import json
import logging
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from functools import partial
from pathlib import Path
from typing import Any

import pytest
import ray  # a missing Ray fails this module: pip install ".[ray]"
import yaml

from snake_avoid import distributed
from snake_avoid.evaluation import evaluate
from snake_avoid.evaluation import main as evaluation_main
from snake_avoid.scenarios import Obstacle, Scenario, draw_set

REPO = Path(__file__).resolve().parents[1]
POLICIES = ["no_switch", "handtuned", "ppo", "planner"]
OVERRIDES = {"n": 8}


@pytest.fixture(scope="session")
def ray_cluster() -> Iterator[str]:
    """A local Ray cluster of 2 CPUs for the whole session; its address (other processes join it)."""
    ray.init(num_cpus=2, include_dashboard=False, logging_level=logging.WARNING)
    try:
        yield str(ray.get_runtime_context().gcs_address)
    finally:
        ray.shutdown()


@pytest.fixture(scope="module")
def scenarios() -> list[Scenario]:
    return draw_set("dense", 6, 11, {"count": [2, 3]})


@pytest.fixture(scope="module")
def local_out(scenarios: list[Scenario], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The output folder of the run without Ray."""
    out = tmp_path_factory.mktemp("local")
    evaluate(POLICIES, scenarios, out, verbose=False, env_overrides=OVERRIDES, use_cache=False)
    return out


@pytest.fixture(scope="module")
def local_report(local_out: Path) -> bytes:
    return (local_out / "report.json").read_bytes()


def sharded(out: Path, scenarios: list[Scenario], **kwargs: Any) -> bytes:
    runner = partial(distributed.run_sharded, out=out, use_cache=False, **kwargs)
    evaluate(POLICIES, scenarios, out, verbose=False, env_overrides=OVERRIDES, use_cache=False, runner=runner)
    return (out / "report.json").read_bytes()


def test_sharded_evaluation_gives_the_local_report_byte_for_byte(
    ray_cluster: str, scenarios: list[Scenario], local_out: Path, local_report: bytes, tmp_path: Path
) -> None:
    # Chunks of 4 and 2: the last one short; 4 policies x 2 tasks.
    assert sharded(tmp_path, scenarios, chunk_size=4) == local_report
    assert not (tmp_path / "report.partial.json").exists()
    # The head paths the plots draw came back too.
    assert (tmp_path / "trajectories.png").read_bytes() == (local_out / "trajectories.png").read_bytes()
    report = json.loads(local_report)
    assert [e["scenario"] for e in report["episodes"]["planner"]] == list(range(len(scenarios)))


def test_tasks_that_die_are_retried_and_the_report_is_unchanged(
    ray_cluster: str,
    scenarios: list[Scenario],
    local_report: bytes,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    faults = tmp_path / "faults"
    monkeypatch.setenv(distributed.FAULT_ENV, str(faults))
    got = sharded(tmp_path / "out", scenarios, chunk_size=3)
    # Every task (4 policies x 2 chunks) exited once, was run again, and nothing was lost or doubled.
    assert len(list(faults.iterdir())) == 8
    assert got == local_report


def test_without_retries_a_dead_worker_ends_the_run_naming_the_task(
    ray_cluster: str, scenarios: list[Scenario], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(distributed.FAULT_ENV, str(tmp_path / "faults"))
    with pytest.raises(distributed.DistributedError, match=r"policy no_switch, scenarios 0-5: the task was lost"):
        distributed.run_sharded(
            ["no_switch"], scenarios, "SnakeAvoid-v0", OVERRIDES, chunk_size=6, max_retries=0, out=tmp_path
        )
    partial_report = json.loads((tmp_path / "report.partial.json").read_text())
    assert partial_report["complete"] is False and partial_report["missing"] == {"no_switch": list(range(6))}


def test_an_interrupted_run_writes_only_a_partial_report(
    ray_cluster: str, scenarios: list[Scenario], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    wait, finished = distributed._wait, []

    def interrupted_after_one_task(ray: Any, refs: list[Any]) -> Any:
        if finished:
            raise KeyboardInterrupt
        ready, _ = wait(ray, refs)
        finished.extend(ready[:1])
        return finished, [r for r in refs if r not in finished]

    monkeypatch.setattr(distributed, "_wait", interrupted_after_one_task)
    with pytest.raises(KeyboardInterrupt):
        sharded(tmp_path, scenarios, chunk_size=2)
    assert not (tmp_path / "report.json").exists()
    partial_report = json.loads((tmp_path / "report.partial.json").read_text())
    assert partial_report["complete"] is False and "KeyboardInterrupt" in partial_report["reason"]
    missing, episodes = partial_report["missing"], partial_report["episodes"]
    assert sum(len(v) for v in episodes.values()) == 2  # one task of two scenarios finished
    for spec in POLICIES:
        assert sorted(missing[spec] + [e["scenario"] for e in episodes[spec]]) == list(range(len(scenarios)))


def test_a_task_error_names_the_policy_and_the_scenario(ray_cluster: str, scenarios: list[Scenario]) -> None:
    # A scenario the env refuses (the core checks sizes at reset): only the worker sees it.
    bad = Scenario(obstacles=(Obstacle(shape="rect", x=0.0, y=8.0, width=-1.0, depth=0.5),), family="open")
    with pytest.raises(distributed.DistributedError, match=r"policy handtuned failed on scenario 4: InvalidParameter"):
        distributed.run_sharded(["handtuned"], [*scenarios[:4], bad], "SnakeAvoid-v0", OVERRIDES, chunk_size=2)


def test_a_bad_policy_spec_fails_before_any_task(ray_cluster: str, scenarios: list[Scenario], tmp_path: Path) -> None:
    with pytest.raises(distributed.DistributedError, match=r"policy ppo:.*nowhere"):
        distributed.run_sharded([f"ppo:{tmp_path / 'nowhere'}"], scenarios, "SnakeAvoid-v0", {})


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "snake_avoid.evaluation", *args], cwd=REPO, capture_output=True, text=True, timeout=300
    )


def test_the_cli_joins_a_cluster_by_address_and_writes_the_local_report(
    ray_cluster: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    common = ["--policies", "no_switch", "handtuned", "--family", "slalom", "--episodes", "5", "--no-cache"]
    evaluation_main([*common, "--out", str(tmp_path / "local")])
    capsys.readouterr()
    result = cli(*common, "--out", str(tmp_path / "ray"), "--ray", ray_cluster)
    assert result.returncode == 0, result.stderr[-3000:]
    assert (tmp_path / "ray" / "report.json").read_bytes() == (tmp_path / "local" / "report.json").read_bytes()


def test_an_unreachable_cluster_is_named_within_30_seconds(tmp_path: Path) -> None:
    address = f"127.0.0.1:{free_port()}"  # nothing listens there
    start = time.perf_counter()
    result = cli("--policies", "no_switch", "--episodes", "2", "--out", str(tmp_path), "--ray", address)
    assert time.perf_counter() - start < 30
    assert result.returncode != 0 and f"Ray cluster at {address} is unreachable" in result.stderr
    assert not (tmp_path / "report.json").exists()


def test_a_port_that_is_not_a_ray_cluster_is_named_within_30_seconds(tmp_path: Path) -> None:
    # A listener on the loopback that accepts and says nothing (ray.init alone would wait minutes).
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen(8)
        address = f"127.0.0.1:{server.getsockname()[1]}"
        start = time.perf_counter()
        result = cli("--policies", "no_switch", "--episodes", "2", "--out", str(tmp_path), "--ray", address)
        assert time.perf_counter() - start < 30
    assert result.returncode != 0 and f"Ray cluster at {address} did not answer as a Ray cluster" in result.stderr


def test_the_registered_rllib_creator_makes_the_native_vector_env_in_a_worker(ray_cluster: str) -> None:
    from snake_avoid.ray import ENV_ID, register_rllib_env

    assert register_rllib_env() == ENV_ID

    @ray.remote
    def make_and_step() -> tuple[str, str, tuple[int, ...]]:
        # What RLlib's env runner does: the creator from Ray's registry, called with the env config
        # (plus num_envs for its vector entry point).
        import numpy as np
        from ray.tune.registry import ENV_CREATOR, _global_registry

        creator = _global_registry.get(ENV_CREATOR, ENV_ID)
        single, vector = creator({"n": 8}), creator({"num_envs": 3, "scenario_family": "slalom"})
        vector.reset(seed=0)
        obs = vector.step(np.zeros((3, 3)))[0]
        return type(single.unwrapped).__name__, type(vector).__name__, obs.shape

    assert ray.get(make_and_step.remote()) == ("SnakeAvoidEnv", "SnakeAvoidVectorEnv", (3, 41))


# ------------------------------------------------------------------------------------ sweeps

TINY_SWEEP = """
name: tiny
runs_dir: {runs}
seeds: [1, 2]
args:
  total_timesteps: 256
  n_envs: 2
  eval_freq: 128
  eval_episodes: 2
  overrides: [n_steps=64, batch_size=64, n_epochs=1, pretrain=null]
search_space:
  ent_coef: {{uniform: [0.0, 0.01]}}
resources: {{torch_threads: 1, num_threads: 1}}
scheduler: {{grace_period: 128}}
"""

RUN_FOLDER = (
    "config.yml",
    "model.zip",
    "vecnormalize.pkl",
    "timing.yml",
    "evaluations.npz",
    "best/best_model.zip",
    "best/vecnormalize.pkl",
    "best/policy/policy.json",
    "policy/policy.json",
    "policy/weights.pt",
    "policy/normalization.npz",
)


def test_a_two_trial_sweep_leaves_two_complete_run_folders(
    ray_cluster: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from train import sweep

    config = tmp_path / "sweep.yml"
    config.write_text(TINY_SWEEP.format(runs=tmp_path / "runs"))
    sweep.main(["--config", str(config)])
    assert "wrote" in capsys.readouterr().out
    folder = tmp_path / "runs" / "tiny"
    rows = json.loads((folder / "summary.json").read_text())
    assert [r["seed"] for r in rows] == [1, 2] and {r["status"] for r in rows} == {"finished"}
    assert (folder / "summary.csv").read_text().splitlines()[0] == ",".join(sweep.SUMMARY_COLUMNS)
    for row in rows:
        run = Path(row["run"])
        assert run.parent == folder / "runs"
        assert run.name.startswith(f"SnakeAvoid-v0__tiny-{row['trial']}__{row['seed']}__")
        for name in RUN_FOLDER:
            assert (run / name).exists(), f"{run.name}/{name}"
        assert any((run / "tb").rglob("events.out.tfevents.*"))
        recorded = yaml.safe_load((run / "config.yml").read_text())
        # The trial's draw reached the training, and it ran with the threads it reserved.
        assert recorded["hyperparams"]["ent_coef"] == row["config"]["ent_coef"]
        assert recorded["args"]["seed"] == row["seed"]
        assert (recorded["args"]["torch_threads"], recorded["args"]["num_threads"]) == (1, 1)
        assert recorded["command"].startswith("python -m train.ppo ") and "--seed" in recorded["command"]
        assert row["timesteps"] >= 256 and 0 <= row["success"] <= 1 and row["trial_seconds"] > 0


def test_asha_stops_the_trailing_trials_and_resume_keeps_the_finished_sweep(
    ray_cluster: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from train import sweep

    def fake_trial(config: dict[str, Any], sweep: Any) -> None:
        """A trial that trains nothing: seed 1 succeeds at every evaluation, the others never.
        (Nested: Ray pickles it by value, since the workers cannot import this module.)"""
        from ray import tune

        for steps in (128, 256, 384, 512):
            success = 1.0 if config["seed"] == 1 else 0.0
            tune.report({"success": success, "best_success": success, "timesteps": steps, "finished": False})
            time.sleep(0.1)
        tune.report({"success": 1.0, "best_success": 1.0, "timesteps": 640, "run": "-", "finished": True})

    config = tmp_path / "sweep.yml"
    text = TINY_SWEEP.format(runs=tmp_path / "runs").replace("seeds: [1, 2]", "seeds: [1, 2, 3]")
    config.write_text(text.replace("total_timesteps: 256", "total_timesteps: 640"))
    monkeypatch.setattr(sweep, "run_trial", fake_trial)
    with pytest.raises(SystemExit, match="--resume: no sweep to continue"):
        sweep.main(["--config", str(config), "--resume"])
    rows = sweep.run_sweep(sweep.load_sweep(config))
    assert [r["status"] for r in rows] == ["finished", *["stopped early at 128 of 640 steps"] * 2]
    with pytest.raises(SystemExit, match="holds a sweep already: pass --resume"):
        sweep.main(["--config", str(config)])
    assert sweep.run_sweep(sweep.load_sweep(config), resume=True) == rows
    capsys.readouterr()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("name: x\nsedes: [1]", "sedes: unknown key"),
        ("name: x\nargs: {total_steps: 5}", "args.total_steps: not an argument of train.ppo"),
        ("name: x\nargs: {seed: 5}", "args.seed: set by the sweep"),
        ("name: x\nsearch_space: {ent_coef: {normal: [0, 1]}}", "search_space.ent_coef: .* allowed a value or one of"),
        ("name: x\nsearch_space: {ent_coef: {uniform: [1, 0]}}", r"search_space.ent_coef.uniform: \[1, 0\]"),
        ("name: x\nsearch_space: {not_a_key: {grid: [1, 2]}}", "search_space.not_a_key: unknown hyperparameter"),
        ("name: x\nresources: {gpus: 1}", "resources.gpus: unknown key"),
        ("name: x\nargs: {eval_freq: 0}", "args.eval_freq: the scheduler needs the periodic evaluation"),
        ("seeds: [1]", "name: None: allowed a folder name"),
        ("name: [x", "not YAML"),
    ],
)
def test_a_bad_sweep_file_is_named_with_its_key(tmp_path: Path, text: str, message: str) -> None:
    from train import sweep

    config = tmp_path / "bad.yml"
    config.write_text(text + "\n")
    with pytest.raises(SystemExit, match=message):
        sweep.main(["--config", str(config)])
