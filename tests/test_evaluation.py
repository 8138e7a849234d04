"""The evaluation's ground: frozen sets rebuild to their digests, report.json's schema (paired
comparisons, failure attribution, no timings), the policy/env contract, the planner cache, and a
policy folder loaded without running code from its files."""

from __future__ import annotations

import json
import pickle
import shutil
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from snake_avoid import InvalidParameterError
from snake_avoid.evaluation import evaluate, make_policy, parse_env_kwargs, run_episode
from snake_avoid.policy import SHIPPED, PolicyFolderError, shipped_dir
from snake_avoid.scenarios import Scenario, draw_set
from snake_avoid.sets import SETS, build, digest

SHIPPED_PPO = shipped_dir() / SHIPPED["ppo"]


@pytest.mark.parametrize("name", sorted(SETS))
def test_every_frozen_set_rebuilds_to_its_digest(name: str) -> None:
    frozen = SETS[name]
    scenarios = build(name)  # raises if the digest differs
    assert len(scenarios) == frozen.count >= 200 and len(frozen.sha256) == 64
    assert frozen.count >= 1000 or frozen.role == "validation" or name == "main"
    assert all(s.family in (frozen.family, "open", "corridor", "slalom") for s in scenarios)


def test_frozen_sets_use_seeds_of_their_own() -> None:
    seeds = [s.seed for s in SETS.values()]
    assert len(set(seeds)) == len(seeds)
    reserved = {*range(1, 17), 123, 555, 20261213, 20261214, 20261215}
    assert not reserved & set(seeds) and all(not 10_000 <= s < 11_000 and not 777_000 <= s < 800_000 for s in seeds)


def test_a_changed_draw_is_caught_by_the_digest() -> None:
    scenarios = build("narrow")
    moved = [Scenario.from_dict({**scenarios[0].to_dict(), "phase": scenarios[0].phase + 1e-12}), *scenarios[1:]]
    assert digest(moved) != SETS["narrow"].sha256


def test_harder_kinds_keep_their_documented_shape() -> None:
    for s in build("dense_slalom_val"):
        ys = [o.y for o in s.obstacles]
        assert 4 <= len(ys) <= 6 and s.corridor_width is None
        assert all(3.0 <= b - a <= 4.5 for a, b in zip(ys, ys[1:], strict=False))
    for s in build("narrow_val"):
        assert s.corridor_width is not None and 2.8 <= s.corridor_width <= 3.4 and len(s.obstacles) <= 2
    for s in build("large_val"):
        assert all(o.shape == "rect" and o.width >= 1.0 - 1e-12 for o in s.obstacles)
    assert all(s.corridor_width is not None and len(s.obstacles) >= 2 for s in build("corridor_multi_val"))


def test_env_kwargs_parse_as_json_values() -> None:
    assert parse_env_kwargs(["n=12", "l=0.4", "terminate_on_contact=false", "torque_limit=null", "x=abc"]) == {
        "n": 12,
        "l": 0.4,
        "terminate_on_contact": False,
        "torque_limit": None,
        "x": "abc",
    }
    with pytest.raises(InvalidParameterError, match="KEY=VALUE"):
        parse_env_kwargs(["n"])


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], Path]:
    out = tmp_path_factory.mktemp("eval")
    scenarios = draw_set("dense", 6, 11, {"count": [2, 3]})
    result = evaluate(["no_switch", "handtuned", "ppo"], scenarios, out, verbose=False, env_overrides={"n": 8})
    return result, out


def test_report_pairs_every_two_designers_and_names_what_failed(report: tuple[dict[str, Any], Path]) -> None:
    result, out = report
    assert json.loads((out / "report.json").read_text()) == result
    assert result["schema_version"] == 1 and result["env"]["overrides"] == {"n": 8}
    assert [(p["a"], p["b"]) for p in result["paired"]] == [
        ("no_switch", "handtuned"),
        ("no_switch", "ppo"),
        ("handtuned", "ppo"),
    ]
    succeeded = {k: [e["success"] for e in v] for k, v in result["episodes"].items()}
    for p in result["paired"]:
        a, b = succeeded[p["a"]], succeeded[p["b"]]
        assert p["only_a"] == sum(x and not y for x, y in zip(a, b, strict=True))
        assert p["both_fail"] == sum(not x and not y for x, y in zip(a, b, strict=True))
    assert result["policies"]["ppo"]["env_kwargs"] == {"n": 8}  # the policy's env, with --env on top
    failures = [e for v in result["episodes"].values() for e in v if not e["success"]]
    assert failures, "no_switch fails some of these scenes"
    for e in failures:
        assert e["failure"] in ("contact", "timeout", "numerical") and e["failed_link"] in range(8)
        assert e["failed_obstacle"] in ("left_wall", "right_wall") or 0 <= e["failed_obstacle"] < e["obstacles"]
    assert "seconds" in json.loads((out / "timings.json").read_text())
    assert "dense" in result["policies"]["no_switch"]["families"]


def test_contact_attribution_names_the_obstacle_hit() -> None:
    # The nominal gait runs into a wide block on the course line, the second obstacle by y.
    scenario = Scenario.from_dict(
        {
            "phase": 0.0,
            "obstacles": [
                {"shape": "circle", "x": 3.0, "y": 4.0, "radius": 0.2},
                {"shape": "rect", "x": 0.0, "y": 9.0, "width": 1.6, "depth": 0.6},
            ],
        }
    )
    env = gym.make("SnakeAvoid-v1")
    episode = run_episode(env, make_policy("no_switch"), scenario)
    assert episode.failure == "contact" and episode.failed_obstacle == 1 and episode.failed_link is not None


def test_a_policy_is_refused_in_an_env_of_another_observation(tmp_path: Path) -> None:
    shutil.copytree(SHIPPED_PPO, tmp_path / "p")
    card = json.loads((tmp_path / "p" / "policy.json").read_text())
    (tmp_path / "p" / "policy.json").write_text(json.dumps({**card, "env_id": "SnakeAvoid-v1"}))
    with pytest.raises(InvalidParameterError, match="observation layout"):
        evaluate([f"ppo:{tmp_path / 'p'}"], draw_set("open", 1, 1), None, verbose=False)
    # The --env overrides can change the layout too.
    with pytest.raises(InvalidParameterError, match="observation layout"):
        evaluate(["ppo"], draw_set("open", 1, 1), None, verbose=False, env_overrides={"obstacle_slots": 4})


class Planted:
    """Unpickling this runs code: it writes a marker file."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[Any, ...]:
        return (Path.write_text, (self.marker, "code ran"))


def test_loading_a_policy_folder_runs_no_code_from_its_files(tmp_path: Path) -> None:
    folder = tmp_path / "downloaded"
    shutil.copytree(SHIPPED_PPO, folder)
    marker = tmp_path / "marker"
    payload = pickle.dumps(Planted(marker))
    # A code-running pickle in every file of the folder, and in the files an SB3 loader reads.
    for name in ("vecnormalize.pkl", "model.zip", *[p.name for p in folder.iterdir() if p.name != "policy.json"]):
        (folder / name).write_bytes(payload)
    with pytest.raises(PolicyFolderError):
        make_policy(f"ppo:{folder}")
    (folder / "policy.json").write_bytes(payload)
    with pytest.raises(PolicyFolderError):
        make_policy(f"ppo:{folder}")
    assert not marker.exists(), "loading ran code from the folder"
    # The same loader reads the intact folder.
    assert make_policy(f"ppo:{SHIPPED_PPO}").card.obs_dim == 41


def test_an_old_layout_folder_is_refused_with_the_converter_named(tmp_path: Path) -> None:
    (tmp_path / "model.zip").write_bytes(b"x")
    (tmp_path / "vecnormalize.pkl").write_bytes(b"x")
    with pytest.raises(PolicyFolderError, match="snake_avoid.policy convert"):
        make_policy(f"ppo:{tmp_path}")
    with pytest.raises(PolicyFolderError, match="not a folder"):
        make_policy(f"ppo:{tmp_path / 'missing'}")


def test_the_planner_cache_returns_the_planners_episodes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SNAKE_AVOID_CACHE", str(tmp_path / "cache"))
    scenarios = draw_set("open", 2, 5)
    first = evaluate(["planner"], scenarios, None, verbose=False)
    (cached,) = (tmp_path / "cache" / "planner").iterdir()
    again = evaluate(["planner"], scenarios, None, verbose=False)
    assert again == first
    # The head paths are cached too (the trajectory figure draws them), to 0.1 mm.
    from snake_avoid.evaluation import run_policy

    _, fresh = run_policy("planner", scenarios, "SnakeAvoid-v0", {}, None, use_cache=False)
    _, cached_episodes = run_policy("planner", scenarios, "SnakeAvoid-v0", {}, digest(scenarios))
    for a, b in zip(fresh, cached_episodes, strict=True):
        assert len(b.head_path) == len(a.head_path) > 1
        assert np.allclose(a.head_path, b.head_path, atol=1e-4)
    # The key follows the set: another set is planned afresh.
    evaluate(["planner"], draw_set("open", 2, 6), None, verbose=False)
    assert len(list((tmp_path / "cache" / "planner").iterdir())) == 2
    # What is cached is what is reported (a tampered cache shows; nothing re-runs the planner).
    records = json.loads(cached.read_text())
    records[0]["steps"] = 12345
    cached.write_text(json.dumps(records))
    assert evaluate(["planner"], scenarios, None, verbose=False)["episodes"]["planner"][0]["steps"] == 12345
    assert np.isfinite(first["policies"]["planner"]["summary"]["success_rate"])


def test_the_shipped_v1_policy_acts_in_v1() -> None:
    policy = make_policy("ppo_v1")
    assert (policy.card.env_id, policy.card.obs_dim) == ("SnakeAvoid-v1", 71)
    report = evaluate(["ppo_v1"], draw_set("dense", 2, 8), None, verbose=False)
    assert report["policies"]["ppo_v1"]["env_id"] == "SnakeAvoid-v1"
    assert all(e["steps"] > 5 for e in report["episodes"]["ppo_v1"])


def test_noisy_episodes_depend_on_their_index_alone_and_saturation_is_reported() -> None:
    from snake_avoid import MODEL_ERROR

    scenarios = build("dense_val")[:3]
    env = gym.make("SnakeAvoid-v1", **{**MODEL_ERROR, "torque_limit": 2.0})
    policy = make_policy("handtuned")
    alone = run_episode(env, policy, scenarios[2], index=2).record()
    after_others = [run_episode(env, policy, s, index=i).record() for i, s in enumerate(scenarios)][2]
    assert after_others == alone
    moved = run_episode(env, policy, scenarios[2], index=7).record()
    assert moved != alone  # another index, other noise
    assert 0 < alone["torque_saturation"] <= 1  # 2 N m is below what the gait needs
    exact = run_episode(gym.make("SnakeAvoid-v1"), policy, scenarios[2], index=2).record()
    assert exact["torque_saturation"] < alone["torque_saturation"]


def test_summaries_carry_the_mean_torque_saturation_unless_some_episode_lacks_it() -> None:
    from snake_avoid.evaluation import summarise

    env = gym.make("SnakeAvoid-v1", torque_limit=2.0)
    episodes = [run_episode(env, make_policy("handtuned"), s, index=i) for i, s in enumerate(build("dense_val")[:3])]
    mean = summarise(episodes)["mean_torque_saturation"]
    assert mean == pytest.approx(np.mean([e.torque_saturation for e in episodes])) and mean > 0
    episodes[0].torque_saturation = None  # as in a planner cache written before it was recorded
    assert summarise(episodes)["mean_torque_saturation"] is None


def test_first_takes_the_head_of_a_frozen_set_and_records_it(tmp_path: Path) -> None:
    from snake_avoid.evaluation import main

    main(["--set", "dense_val", "--first", "3", "--policies", "no_switch", "--animations", "0", "--out", str(tmp_path)])
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["set"]["name"] == "dense_val" and report["set"]["count"] == 3
    assert report["set"]["sha256"] == digest(build("dense_val")[:3]) != SETS["dense_val"].sha256
    assert len(report["episodes"]["no_switch"]) == 3
    with pytest.raises(SystemExit):
        main(["--family", "open", "--first", "3", "--out", str(tmp_path / "other")])
