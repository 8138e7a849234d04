"""Smoke tests of the real training script, the evaluation CLI, the benchmark and the baselines
(the scripts in subprocesses)."""

from __future__ import annotations

import ast
import dataclasses
import importlib
import inspect
import itertools
import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

from snake_avoid.baselines import HANDTUNED_FILE, NoSwitch, Planner, PlannerBudget
from snake_avoid.evaluation import run_episode, wilson
from snake_avoid.scenarios import Scenario, draw_set, save

REPO = Path(__file__).resolve().parents[1]


def run(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    result = subprocess.run([sys.executable, *args], cwd=REPO, capture_output=True, text=True, timeout=600, env=env)
    assert result.returncode == 0, result.stderr[-3000:]
    return result


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A run folder of the real training script, a few hundred steps long."""
    runs = tmp_path_factory.mktemp("runs")
    run(
        "-m",
        "train.ppo",
        "--total-timesteps",
        "256",
        "--n-envs",
        "2",
        "--eval-freq",
        "128",
        "--eval-episodes",
        "2",
        "--runs-dir",
        str(runs),
        "--no-progress-bar",
        "--exp-name",
        "smoke",
        "--overrides",
        "n_steps=64",
        "batch_size=64",
        "n_epochs=1",
        "pretrain.episodes=2",
        "pretrain.epochs=1",
        "pretrain.dagger={rounds: 1, episodes: 2, every: 8, seed: 778000}",
        "pretrain.teacher=beam",
        "pretrain.planner={random: 16, refine: 8, keep: 2, beam: 2, branch: 2}",
    )
    (folder,) = runs.iterdir()
    return folder


def test_training_writes_a_complete_run_folder(trained_run: Path) -> None:
    assert trained_run.name.startswith("SnakeAvoid-v0__smoke__1__")
    for name in (
        "config.yml",
        "model.zip",
        "vecnormalize.pkl",
        "timing.yml",
        "evaluations.npz",
        "best/best_model.zip",
        "policy/policy.json",
        "policy/weights.pt",
        "policy/normalization.npz",
        "best/policy/policy.json",
        "demos.npz",
        "pretrain.yml",
        "relabelled.npz",
    ):
        assert (trained_run / name).exists(), name
    assert any((trained_run / "tb").rglob("events.out.tfevents.*"))
    config = yaml.safe_load((trained_run / "config.yml").read_text())
    assert config["hyperparams"]["n_steps"] == 64 and config["hyperparams"]["n_envs"] == 2
    timing = yaml.safe_load((trained_run / "timing.yml").read_text())
    assert timing["timesteps"] >= 256 and 0 < timing["pretrain_seconds"] < timing["wall_seconds"]
    assert config["hyperparams"]["pretrain"]["episodes"] == 2
    fits = yaml.safe_load((trained_run / "pretrain.yml").read_text())
    budget = {k: fits["planner_budget"][k] for k in ("random", "refine", "keep", "beam", "branch")}
    assert fits["teacher"] == "beam" and budget == {"random": 16, "refine": 8, "keep": 2, "beam": 2, "branch": 2}
    assert fits["dagger_round_1"]["relabelled_states"] == len(np.load(trained_run / "relabelled.npz")["actions"]) > 0
    assert list(np.load(trained_run / "evaluations.npz")["timesteps"][:2]) == [0, 128]  # the clone, then PPO


def test_training_without_tensorboard_leaves_no_log_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import tempfile

    from train import ppo

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    monkeypatch.delenv("SB3_LOGDIR", raising=False)
    args = ppo.parse_args(["--n-envs", "2"])
    params = {**ppo.load_hyperparams(args), "n_steps": 32, "batch_size": 64, "n_epochs": 1, "training_families": None}
    model = ppo.build_model(args, params)
    model.learn(total_timesteps=64)
    assert model.num_timesteps == 64
    # (torch may make a cache folder of its own there)
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith("SB3-")] == []


CLI_SCRIPTS = ("train.ppo", "train.main", "train.tune_handtuned", "train.benchmark")


def field_docstrings(module: str) -> dict[str, str]:
    """The docstring under each field of `module`'s Args dataclass, read from its source."""
    tree = ast.parse(inspect.getsource(importlib.import_module(module)))
    cls = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == "Args")
    return {
        prev.target.id: node.value.value
        for prev, node in itertools.pairwise(cls.body)
        if isinstance(prev, ast.AnnAssign) and isinstance(prev.target, ast.Name)
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant) and isinstance(node.value.value, str)
    }


def plain_text(help_text: str) -> str:
    """`--help`'s text without the boxes around it, every run of white space one space."""
    return " ".join(help_text.translate({ord(c): " " for c in "│╭╮╰╯─"}).split())


@pytest.mark.parametrize("module", CLI_SCRIPTS)
def test_script_help_prints_every_field_and_its_docstring(module: str) -> None:
    out = plain_text(run("-m", module, "--help", env={**os.environ, "COLUMNS": "200"}).stdout)
    docs = field_docstrings(module)
    assert docs.keys() == {f.name for f in dataclasses.fields(importlib.import_module(module).Args)}
    for name, doc in docs.items():
        assert "--" + name.replace("_", "-") in out, name
        assert " ".join(doc.split()) in out, name
    assert f"usage: python -m {module}" in out


@pytest.mark.parametrize("module", CLI_SCRIPTS)
def test_script_refuses_an_unknown_flag_by_name(module: str) -> None:
    result = subprocess.run(
        [sys.executable, "-m", module, "--no-such-flag", "1"], cwd=REPO, capture_output=True, text=True, timeout=120
    )
    assert result.returncode != 0 and "--no-such-flag" in result.stderr, result.stderr


def test_training_flags_parse_as_before() -> None:
    from train import main, ppo

    assert ppo.parse_args(["--no-progress-bar"]).progress_bar is False
    assert ppo.parse_args(["--progress-bar"]).progress_bar is True and ppo.parse_args([]).progress_bar is True
    args = ppo.parse_args(["--n-envs", "2", "--runs-dir", "r", "--demos", "d.npz", "--overrides", "a=1", "b={c: 2}"])
    assert (args.n_envs, args.runs_dir, args.demos) == (2, Path("r"), Path("d.npz"))
    assert args.overrides == ["a=1", "b={c: 2}"]
    assert ppo.parse_args(["--overrides"]).overrides == [] and ppo.parse_args([]).n_envs is None
    # train.main trains as `python -m train.ppo` with these flags would (the flags it passed before).
    flags = ["--total-timesteps", "256", "--demo-episodes", "2", "--runs-dir", "rr"]
    assert main.ppo_args(main.parse_args(flags)) == ppo.parse_args(
        ["--total-timesteps", "256", "--exp-name", "main", "--eval-freq", "64", "--eval-episodes", "32"]
        + ["--runs-dir", "rr", "--overrides", "pretrain.episodes=2", "pretrain.planner={random: 32, refine: 16}"]
        + ["learning_rate=lin_3.0e-4"]
    )
    assert main.ppo_args(main.parse_args(["--seed", "3", "--demo-budget", "8", "4"])) == ppo.parse_args(
        ["--total-timesteps", "600000", "--exp-name", "main", "--eval-freq", "150000", "--eval-episodes", "32"]
        + ["--seed", "3", "--overrides", "pretrain.episodes=1000", "pretrain.planner={random: 8, refine: 4}"]
        + ["learning_rate=lin_3.0e-4"]
    )


def test_tuning_accepts_every_scenario_family() -> None:
    from snake_avoid.scenarios import FAMILIES
    from train import tune_handtuned

    assert [tune_handtuned.parse_args(["--family", f]).family for f in FAMILIES] == list(FAMILIES)
    assert tune_handtuned.parse_args([]).family == "mixed"
    with pytest.raises(SystemExit):
        tune_handtuned.parse_args(["--family", "no_such"])


def test_benchmark_fills_in_its_unset_settings_once() -> None:
    from train import benchmark, ppo

    params = ppo.load_hyperparams(ppo.Args())
    rollout = int(params["n_envs"]) * int(params["n_steps"])
    full, quick = benchmark.parse_args([]), benchmark.parse_args(["--quick"])
    assert (full.steps, full.repeats, full.ppo_steps, full.vec_envs) == (2000, 5, 3 * rollout, [1, 8, 16, 64])
    assert (quick.steps, quick.repeats, quick.ppo_steps, quick.quick) == (100, 2, rollout, True)
    given = benchmark.parse_args(
        ["--quick", "--steps", "20", "--repeats", "1", "--ppo-steps", "64", "--vec-envs", "1", "4"]
    )
    assert (given.steps, given.repeats, given.ppo_steps, given.vec_envs) == (20, 1, 64, [1, 4])
    for bad in (["--steps", "0"], ["--vec-envs"], ["--vec-envs", "0"]):
        with pytest.raises(SystemExit) as refused:
            benchmark.parse_args(bad)
        assert refused.value.code == 2, bad


@pytest.mark.parametrize(
    "override, message",
    [
        ("no_such=1", "unknown hyperparameter 'no_such'"),
        ("pretrain.no_such=1", "unknown hyperparameter 'pretrain.no_such'"),
        ("n_steps.x=1", "unknown hyperparameter block 'n_steps'"),
        ("pretrain.teacher=astar", "invalid pretrain.teacher 'astar': allowed planner, beam"),
    ],
)
def test_unknown_hyperparameter_override_is_refused(override: str, message: str) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "train.ppo", "--overrides", override],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode != 0 and message in result.stderr


def test_dotted_override_changes_only_its_block_entry() -> None:
    from train.ppo import load_hyperparams, parse_args

    plain = load_hyperparams(parse_args([]))
    changed = load_hyperparams(parse_args(["--overrides", "pretrain.episodes=3"]))
    assert changed["pretrain"] == {**plain["pretrain"], "episodes": 3}
    assert load_hyperparams(parse_args([]))["pretrain"] == plain["pretrain"]  # the file's values are untouched
    assert load_hyperparams(parse_args(["--overrides", "pretrain=null"]))["pretrain"] is None


def test_training_families_split_the_envs_by_weight() -> None:
    from train.ppo import training_families

    assert training_families({"mixed": 3, "slalom": 1}, 16) == ["mixed"] * 12 + ["slalom"] * 4
    assert training_families({"mixed": 3, "slalom": 1}, 2) == ["mixed", "slalom"]
    assert training_families({"open": 1, "corridor": 0, "slalom": 1}, 4) == ["open", "open", "slalom", "slalom"]
    assert training_families(None, 4) is None
    with pytest.raises(SystemExit, match="weights"):
        training_families({"mixed": -1}, 4)


def test_evaluation_cli_writes_report_plots_videos_and_is_deterministic(trained_run: Path, tmp_path: Path) -> None:
    scenarios = tmp_path / "set.json"
    save(draw_set("mixed", 3, 7), scenarios)
    reports = []
    for out in (tmp_path / "a", tmp_path / "b"):
        stdout = run(
            "-m",
            "snake_avoid.evaluation",
            "--policies",
            "no_switch",
            "handtuned",
            f"ppo:{trained_run}",
            "--scenarios",
            str(scenarios),
            "--out",
            str(out),
            "--videos",
            "1",
        ).stdout
        assert "95% CI" in stdout and "handtuned" in stdout
        reports.append((out / "report.json").read_text())
        for name in ("trajectories.png", "success_vs_size.png", "videos/no_switch_0.gif"):
            assert (out / name).stat().st_size > 1000, name
    assert reports[0] == reports[1]
    report = json.loads(reports[0])
    assert report["schema_version"] == 1 and report["set"]["count"] == 3 and len(report["set"]["sha256"]) == 64
    assert (tmp_path / "a" / "timings.json").exists() and "seconds" not in reports[0]
    for entry in report["policies"].values():
        summary = entry["summary"]
        lo, hi = summary["success_ci95"]
        assert 0.0 <= lo <= summary["success_rate"] <= hi <= 1.0
        assert entry["env_id"] == "SnakeAvoid-v0" and len(entry["observation_hash"]) == 64
        assert summary["contact_rate"] + summary["success_rate"] <= 1.0 + 1e-12
    assert len(report["paired"]) == 3  # every pair of three
    for pair in report["paired"]:
        assert pair["both_succeed"] + pair["only_a"] + pair["only_b"] + pair["both_fail"] == 3
    for episodes in report["episodes"].values():
        for e in episodes:
            assert (e["failure"] is None) == e["success"]
            assert e["success"] or e["failed_link"] in range(10)
    # A non-empty output folder is refused unless --overwrite.
    refused = subprocess.run(
        [
            sys.executable,
            "-m",
            "snake_avoid.evaluation",
            "--policies",
            "no_switch",
            "--scenarios",
            str(scenarios),
            "--out",
            str(tmp_path / "a"),
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert refused.returncode == 2 and "--overwrite" in refused.stderr


def test_benchmark_smoke_run_reports_every_part(tmp_path: Path) -> None:
    out = tmp_path / "benchmark.json"
    stdout = run(
        "-m",
        "train.benchmark",
        "--quick",
        "--steps",
        "20",
        "--repeats",
        "1",
        "--vec-envs",
        "1",
        "4",
        "--ppo-steps",
        "64",
        "--out",
        str(out),
    ).stdout
    results = json.loads(out.read_text())["results"]
    rows = [(r["part"], r["config"]) for r in results if r["config"] != "Swimmer-v5"]  # Swimmer: only with mujoco
    assert rows == [
        ("single env", "SnakeAvoid-v0"),
        ("vector env", "N=1 T=1"),
        ("vector env", "N=1 T=2"),
        ("vector env", "N=4 T=1"),
        ("vector env", "N=4 T=2"),
        ("PPO", "native"),
        ("PPO", "dummy"),
    ]
    assert all(np.isfinite(r["steps_per_s"]) and r["steps_per_s"] > 0 for r in results)
    assert all(0 < r["env_share"] < 1 for r in results if r["part"] == "PPO")
    env = gym.make("SnakeAvoid-v0")
    dt = env.unwrapped.dt
    env.close()
    assert results[0]["detail"]["dt"] == dt and results[0]["sim_per_wall"] == pytest.approx(
        results[0]["steps_per_s"] * dt
    )
    assert (
        "| vector env | N=4 T=2 |" in stdout
        and "paired" in stdout
        and "median steps" in stdout
        and "dummy's training steps/s" in stdout
    )


def test_wilson_interval_matches_known_values() -> None:
    lo, hi = wilson(8, 10)
    assert abs(lo - 0.4902) < 1e-3 and abs(hi - 0.9433) < 1e-3
    assert wilson(0, 5)[0] == 0.0 and wilson(5, 5)[1] == 1.0


def test_planner_passes_where_the_nominal_gait_collides() -> None:
    # A box near the course line that the nominal gait hits at this phase (first of draw_set("open", 12, 5)).
    scenario = Scenario.from_dict(
        {
            "phase": 5.057982542713582,
            "obstacles": [
                {
                    "shape": "rect",
                    "x": -0.3265671338005489,
                    "y": 8.423822369209482,
                    "width": 0.500060966061699,
                    "depth": 0.34853763214349076,
                }
            ],
        }
    )
    env = gym.make("SnakeAvoid-v0")
    assert not run_episode(env, NoSwitch(), scenario).success
    planned = run_episode(env, Planner(PlannerBudget(random=48, refine=16, keep=4)), scenario)
    assert planned.success and planned.min_clearance > 0


def test_tuned_handtuned_constants_record_their_command() -> None:
    record = json.loads(HANDTUNED_FILE.read_text())
    assert record["command"].startswith("python -m train.tune_handtuned")
    assert set(record["constants"]) == {"w", "L", "trigger"}


def test_shipped_policy_acts_in_the_current_env() -> None:
    # The shipped policy must match today's observation layout (it is what evaluation uses).
    from snake_avoid.evaluation import make_policy, policy_env
    from snake_avoid.policy import SHIPPED, shipped_dir

    meta = json.loads((shipped_dir() / SHIPPED["ppo"] / "meta.json").read_text())
    assert meta["command"].startswith("python -m train.ppo") and meta["commit"]
    policy = make_policy("ppo")
    env, env_id, kwargs = policy_env(policy, "SnakeAvoid-v1", {})
    assert (env_id, kwargs) == ("SnakeAvoid-v0", {})
    episode = run_episode(env, policy, draw_set("open", 1, 4)[0])
    assert episode.steps > 5
    assert policy.card.obs_dim == env.observation_space.shape[0]


def test_main_job_trains_then_prints_the_comparison(tmp_path: Path) -> None:
    out = run(
        "-m",
        "train.main",
        "--total-timesteps",
        "256",
        "--demo-episodes",
        "2",
        "--episodes",
        "2",
        "--out",
        str(tmp_path / "eval"),
        "--runs-dir",
        str(tmp_path / "runs"),
    ).stdout
    for name in ("ppo:" + str(tmp_path / "runs"), "handtuned", "planner", "no_switch", "95% CI", "McNemar"):
        assert name in out, name
    assert (tmp_path / "eval" / "report.json").exists()


def test_training_on_v1_writes_a_v1_policy(tmp_path: Path) -> None:
    """The training script trains on SnakeAvoid-v1 too: its registered observation arguments
    reach the training envs, the demonstrations and the policy folder, which evaluates in v1."""
    run(
        "-m", "train.ppo", "--env-id", "SnakeAvoid-v1", "--scenario-family", "dense", "--total-timesteps", "128",
        "--n-envs", "2", "--eval-freq", "0", "--runs-dir", str(tmp_path), "--no-progress-bar", "--exp-name", "v1",
        "--overrides", "n_steps=64", "batch_size=64", "n_epochs=1", "pretrain.episodes=2", "pretrain.epochs=1",
    )  # fmt: skip
    (folder,) = tmp_path.iterdir()
    card = json.loads((folder / "policy" / "policy.json").read_text())
    assert card["env_id"] == "SnakeAvoid-v1" and card["obs_dim"] == 71
    assert card["env_kwargs"] == {"obstacle_slots": 6, "look_ahead": 6.0}
    assert np.load(folder / "demos.npz")["obs"].shape[1] == 71
    from snake_avoid.evaluation import evaluate

    report = evaluate([f"ppo:{folder}"], draw_set("dense", 2, 3), None, verbose=False)
    assert report["policies"][f"ppo:{folder}"]["env_id"] == "SnakeAvoid-v1"
