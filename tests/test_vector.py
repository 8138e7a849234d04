"""The native vector env (snake_avoid.vector.SnakeAvoidVectorEnv) against N single envs, its
thread count, autoreset modes, validation, and the SB3 adapter (snake_avoid.sb3.NativeVecEnv)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from helpers import ENDLESS_SCENARIO, assert_identical, env_rollout, random_actions

from snake_avoid import MODEL_ERROR, OBS_DIM, InvalidParameterError, _core
from snake_avoid.vector import SnakeAvoidVectorEnv


def single_rollouts(
    num_envs: int, seed: int, actions: np.ndarray, same_step: bool = False, **kwargs: Any
) -> list[list[dict[str, Any]]]:
    """Sub-env i's expected run: a single env reset with seed + i, then reset() without a seed
    after every episode end."""
    out = []
    for i in range(num_envs):
        env = gym.make("SnakeAvoid-v0", **kwargs)
        out.append(env_rollout(env, seed + i, actions[:, i], same_step=same_step))
        env.close()
    return out


def vector_rollout(venv: Any, seed: int, actions: np.ndarray) -> list[tuple]:
    obs, info = venv.reset(seed=seed)
    steps = [(obs, None, None, None, info)]
    for a in actions:
        steps.append(venv.step(a))
    return steps


def assert_matches_singles(
    steps: list[tuple], singles: list[list[dict[str, Any]]], same_step: bool = False
) -> dict[str, int]:
    """Compare a vector run with the single envs' runs step by step; count what happened."""
    counts = {"terminated": 0, "truncated": 0, "autoreset": 0}
    for t, (obs, rewards, terminated, truncated, info) in enumerate(steps):
        assert obs.dtype == np.float32 and obs.shape == (len(singles), OBS_DIM)
        for i, run in enumerate(singles):
            rec = run[t]
            assert_identical(obs[i], rec["obs"], f"step {t}, env {i}, obs")
            if t == 0:
                continue
            assert rewards[i] == rec["reward"], (t, i, rewards[i], rec["reward"])
            assert bool(terminated[i]) == rec["terminated"], (t, i)
            assert bool(truncated[i]) == rec["truncated"], (t, i)
            counts["terminated"] += rec["terminated"]
            counts["truncated"] += rec["truncated"]
            if rec["reset"]:
                counts["autoreset"] += 1
                continue
            ended = same_step and (rec["terminated"] or rec["truncated"])
            # Same step: an ended sub-env's step info is the final one.
            step_info = info["final_info"] if ended else info
            for key, value in rec["info"].items():
                assert key in step_info, f"vector info lacks {key!r}"
                assert step_info[key][i] == value, (t, i, key, step_info[key][i], value)
                assert step_info["_" + key][i], (t, i, key)
            if ended:
                assert info["_final_obs"][i] and info["_final_info"][i]
                assert_identical(info["final_obs"][i], rec["final_obs"], f"step {t}, env {i}, final_obs")
    return counts


def test_make_vec_returns_native_vector_env(make_vec: Callable[..., Any]) -> None:
    venv = make_vec(3)
    assert type(venv) is SnakeAvoidVectorEnv
    assert venv.num_envs == 3
    assert venv.max_episode_steps == 200  # from the registration
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert venv.observation_space.shape == (3, OBS_DIM) and venv.action_space.shape == (3, 3)
    assert venv.single_observation_space == gym.make("SnakeAvoid-v0").observation_space
    assert venv.dt == 0.5


@pytest.mark.parametrize(
    ("num_envs", "seed", "steps", "kwargs"),
    [
        (3, 11, 120, {}),
        (4, 5, 70, {"max_episode_steps": 15}),
        (2, 0, 60, {"scenario_family": "corridor", "n": 8}),
        (3, 11, 120, dict(MODEL_ERROR)),
    ],
    ids=["default", "short-limit", "corridor-n8", "model-error"],
)
def test_vector_equals_single_envs_next_step(
    make_vec: Callable[..., Any], num_envs: int, seed: int, steps: int, kwargs: dict
) -> None:
    actions = random_actions(seed + 500, steps, (num_envs, 3))
    venv = make_vec(num_envs, **kwargs)
    counts = assert_matches_singles(
        vector_rollout(venv, seed, actions), single_rollouts(num_envs, seed, actions, **kwargs)
    )
    # The comparison covered episode ends and the autoreset steps after them.
    assert counts["terminated"] >= num_envs and counts["autoreset"] >= num_envs, counts
    if "max_episode_steps" in kwargs:
        assert counts["truncated"] >= 1, counts


@pytest.mark.parametrize("kwargs", [{}, dict(MODEL_ERROR)], ids=["default", "model-error"])
def test_vector_equals_single_envs_same_step(make_vec: Callable[..., Any], kwargs: dict[str, Any]) -> None:
    """Also with observation noise: sub-env i draws what a single env seeded seed + i draws."""
    num_envs, seed = 3, 21
    actions = random_actions(9, 80, (num_envs, 3))
    venv = make_vec(num_envs, autoreset_mode=AutoresetMode.SAME_STEP, max_episode_steps=20, **kwargs)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    steps = vector_rollout(venv, seed, actions)
    counts = assert_matches_singles(
        steps,
        single_rollouts(num_envs, seed, actions, same_step=True, max_episode_steps=20, **kwargs),
        same_step=True,
    )
    assert counts["terminated"] + counts["truncated"] >= num_envs and counts["autoreset"] == 0, counts
    # final_obs appears exactly in the steps where some sub-env ended.
    for _obs, _rewards, terminated, truncated, info in steps[1:]:
        assert ("final_obs" in info) == bool(np.any(terminated | truncated))


def assert_same_vector_info(got: dict[str, Any], want: dict[str, Any], where: str) -> None:
    """`got` has `want`'s keys, each of its type, dtype and shape, with the same bits (for object
    arrays: None at the same places, identical arrays elsewhere); nested dicts alike."""
    assert set(got) == set(want), f"{where}: keys differ: {sorted(set(got) ^ set(want))}"
    for key, expected in want.items():
        value, at = got[key], f"{where}[{key!r}]"
        if isinstance(expected, dict):
            assert isinstance(value, dict), at
            assert_same_vector_info(value, expected, at)
        elif expected.dtype == object:
            assert isinstance(value, np.ndarray) and value.dtype == object and value.shape == expected.shape, at
            for j, (v, e) in enumerate(zip(value, expected, strict=True)):
                assert (v is None) == (e is None), f"{at}[{j}]"
                if e is not None:
                    assert_identical(v, e, f"{at}[{j}]")
        else:
            assert_identical(value, expected, at)


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP], ids=["next-step", "same-step"])
@pytest.mark.parametrize(("num_envs", "limit", "steps"), [(4, 12, 100), (2, 3, 24)], ids=["4-envs", "2-envs-short"])
def test_infos_follow_gymnasium_sync_vector_env_key_by_key(
    make_vec: Callable[..., Any], mode: AutoresetMode, num_envs: int, limit: int, steps: int
) -> None:
    """Gymnasium's vector info convention, checked against `make_vec(..., "sync")` of single
    envs: every key with its `_key` mask, dtypes, 0 where masked off, keys no sub-env has left
    out; the reset's info; in same-step mode final_obs (None where no episode ended) and
    final_info (a dict with masks), with `_final_obs` and `_final_info`."""
    native = make_vec(num_envs, autoreset_mode=mode, max_episode_steps=limit)
    sync = make_vec(
        num_envs, vectorization_mode="sync", vector_kwargs={"autoreset_mode": mode}, max_episode_steps=limit
    )
    assert type(native) is SnakeAvoidVectorEnv and type(sync) is gym.vector.SyncVectorEnv
    assert_same_vector_info(native.reset(seed=3)[1], sync.reset(seed=3)[1], "reset")
    seen = {"none ended": 0, "some ended": 0, "all ended": 0}
    for t, a in enumerate(random_actions(1, steps, (num_envs, 3))):
        got, want = native.step(a), sync.step(a)
        assert_identical(list(got[:4]), list(want[:4]), f"step {t}")
        assert_same_vector_info(got[4], want[4], f"step {t}")
        ended = int(np.count_nonzero(want[2] | want[3]))
        seen["none ended" if ended == 0 else "all ended" if ended == num_envs else "some ended"] += 1
        if mode == AutoresetMode.SAME_STEP:
            # Gymnasium's same-step loop over the ended sub-envs.
            for j in np.where(got[4].get("_final_obs", np.zeros(num_envs, dtype=bool)))[0]:
                assert got[4]["final_obs"][j].shape == native.single_observation_space.shape
    # The long run has steps where some sub-envs end; the short one, where all end at once.
    assert seen["none ended"] and (seen["all ended"] if num_envs == 2 else seen["some ended"]), seen
    mask = np.array([True, False] * (num_envs // 2))
    seeds: list[int | None] = [5, None] * (num_envs // 2)
    assert_same_vector_info(
        native.reset(seed=seeds, options={"reset_mask": mask})[1],
        sync.reset(seed=seeds, options={"reset_mask": mask})[1],
        "masked reset",
    )


def test_thread_count_does_not_change_results(make_vec: Callable[..., Any]) -> None:
    actions = random_actions(2, 100, (5, 3))
    one = vector_rollout(make_vec(5, num_threads=1), 3, actions)
    two = vector_rollout(make_vec(5, num_threads=2), 3, actions)
    assert_identical([list(s) for s in one], [list(s) for s in two])
    assert sum(int(s[2].sum()) for s in one[1:]) >= 5  # episodes did end


def test_unobserved_batch_steps_give_the_same_results() -> None:
    # The planner steps its candidates without observations; nothing else may change.
    from snake_avoid.env import CORE_DEFAULTS
    from snake_avoid.scenarios import draw_set

    specs = [s.core() for s in draw_set("mixed", 4, 3)]
    observed, blind, partly = (_core.BatchEnv(dict(CORE_DEFAULTS), specs, 2) for _ in range(3))
    rows = [True, False, False, True]
    for a in random_actions(3, 12, (4, 3)):
        actions = a.astype(np.float64)
        obs, r1, t1, i1 = observed.step(actions, [None] * 4, [True] * 4)
        none, r2, t2, i2 = blind.step(actions, [None] * 4, [True] * 4, observe=False)
        some, r3, t3, i3 = partly.step(actions, [None] * 4, [True] * 4, observe=rows)
        assert obs.shape == (4, OBS_DIM) and none is None
        np.testing.assert_array_equal(some[rows], obs[rows])
        assert not some[~np.array(rows)].any()  # rows not asked for read 0
        for r, t, i in ((r2, t2, i2), (r3, t3, i3)):
            np.testing.assert_array_equal(r1, r)
            np.testing.assert_array_equal(t1, t)
            assert i1.keys() == i.keys() and all(np.array_equal(i1[k], i[k]) for k in i1)
    with pytest.raises(_core.InvalidParameterError, match="len\\(observe\\)"):
        partly.step(np.zeros((4, 3)), [None] * 4, [True] * 4, observe=[True])


def test_vector_reset_with_seed_list_and_pinned_scenario(make_vec: Callable[..., Any], pass_scenario: dict) -> None:
    venv = make_vec(2)
    obs_a, _ = venv.reset(seed=[7, 8])
    obs_b, _ = venv.reset(seed=7)
    assert_identical(obs_a, obs_b)
    single = gym.make("SnakeAvoid-v0")
    obs, _ = single.reset(options={"scenario": pass_scenario})
    obs_v, _ = venv.reset(options={"scenario": pass_scenario})
    assert_identical(obs_v[0], obs)
    assert_identical(obs_v[1], obs)
    with pytest.raises(InvalidParameterError, match="len"):
        venv.reset(seed=[1, 2, 3])


def test_pinned_and_masked_resets_keep_each_sub_envs_draws_in_order(pass_scenario: dict) -> None:
    """The vector env draws each episode's scenario ahead (the core restarts ended episodes
    itself); a sub-env must still meet the scenarios a single env would: reset(seed), a pinned
    episode, unseeded resets, a masked reset, then autoresets."""
    venv = SnakeAvoidVectorEnv(num_envs=2, max_episode_steps=3)
    singles = [gym.make("SnakeAvoid-v0").unwrapped for _ in range(2)]
    history: list[list[Any]] = [[], []]
    expected: list[list[Any]] = [[], []]

    def record(which: list[bool]) -> None:
        for i, env in enumerate(singles):
            if which[i]:
                history[i].append(venv.scenarios[i])
                expected[i].append(env.scenario)

    venv.reset(seed=5)
    for i, env in enumerate(singles):
        env.reset(seed=5 + i)
    record([True, True])
    venv.reset(options={"scenario": pass_scenario})
    for env in singles:
        env.reset(options={"scenario": pass_scenario})
    record([True, True])
    venv.reset()
    for env in singles:
        env.reset()
    record([True, True])
    venv.reset(options={"reset_mask": [False, True]})
    singles[1].reset()
    record([False, True])
    for _ in range(3):  # two episodes of 3 steps each, truncated: the restarts of NEXT_STEP
        for _step in range(4):
            venv.step(np.zeros((2, 3)))
        for env in singles:
            env.reset()
        record([True, True])
    assert [len(h) for h in history] == [6, 7]
    assert history == expected


def test_core_autoreset_step_refuses_bad_arguments_unchanged() -> None:
    venv = SnakeAvoidVectorEnv(num_envs=2)
    venv.reset(seed=3)
    core, actions = venv._core, np.zeros((2, 3))
    before = [core.stats(i) for i in range(2)]
    with pytest.raises(InvalidParameterError, match="mode"):
        core.step_autoreset(actions, "later")
    with pytest.raises(InvalidParameterError, match="max_episode_steps"):
        core.step_autoreset(actions, "same_step", 0)
    with pytest.raises(InvalidParameterError, match="actions.shape"):
        core.step_autoreset(np.zeros((3, 3)), "same_step")
    state = core.source_state(0)
    with pytest.raises(InvalidParameterError, match="i = 2"):
        core.set_source(2, "mixed", state)
    with pytest.raises(InvalidParameterError, match="scenario_family"):
        core.set_source(0, "maze", (1, 1, False, 0))
    with pytest.raises(InvalidParameterError, match="resets"):
        core.step(actions, ["redraw", None], [True, True])
    assert core.source_state(0) == state
    fresh = _core.BatchEnv(venv._config, [s.core() for s in venv.scenarios], 1)
    with pytest.raises(InvalidParameterError, match="scenario source"):  # no source set yet
        fresh.step_autoreset(actions, "next_step")
    with pytest.raises(InvalidParameterError, match="scenario source"):
        fresh.step(actions, [None, "draw"], [True, True])
    assert [core.stats(i) for i in range(2)] == before
    assert fresh.stats(0)["steps"] == 0 and fresh.drawn_scenario(1) is None


def test_core_generators_continue_numpy_streams() -> None:
    """The core's PCG64, which draws each sub-env's next scenarios, is left where numpy's
    generator seeded alike is left after drawing the same scenarios (its buffered 32-bit half
    included), and the current scenarios are the last ones drawn."""
    from snake_avoid.scenarios import sample
    from snake_avoid.vector import pcg64_state

    venv = SnakeAvoidVectorEnv(
        num_envs=3,
        scenario_family=["mixed", "slalom", "corridor"],
        autoreset_mode=AutoresetMode.SAME_STEP,
        max_episode_steps=3,
    )
    parities = set()
    # Odd and even numbers of draws: a mixed draw takes one 32-bit half, so after an even number
    # the generator holds a used-up half, whose value numpy keeps.
    for seed, steps in ((40, 20), (41, 23), (42, 20), (43, 23)):
        venv.reset(seed=seed)
        draws = np.ones(3, dtype=int)
        for a in random_actions(seed, steps, (3, 3)):
            _, _, terminated, truncated, _ = venv.step(a)
            draws += terminated | truncated
        assert draws.min() >= 5
        parities.add(int(draws[0]) % 2)
        for i, family in enumerate(venv.families):
            rng = np.random.default_rng(seed + i)
            drawn = [sample(family, rng) for _ in range(draws[i])]
            assert venv._core.source_state(i) == pcg64_state(rng)
            assert venv.scenarios[i] == drawn[-1]
    assert parities == {0, 1}


def test_reset_mask_leaves_the_masked_off_sub_envs_alone() -> None:
    """As Gymnasium's vector envs: a sub-env the mask leaves out ignores its seed; a bad mask or
    scenario list is refused before anything changes."""
    venv = SnakeAvoidVectorEnv(num_envs=2)
    venv.reset(seed=5)
    venv.step(np.zeros((2, 3)))
    states, steps = [venv._core.source_state(i) for i in range(2)], venv.episode_stats(1)["steps"]
    venv.reset(seed=[None, 99], options={"reset_mask": [True, False]})
    assert venv._core.source_state(1) == states[1] and venv.episode_stats(1)["steps"] == steps
    states = [venv._core.source_state(i) for i in range(2)]
    with pytest.raises(InvalidParameterError, match="reset_mask"):
        venv.reset(seed=7, options={"reset_mask": [True, False, True]})
    with pytest.raises(InvalidParameterError, match="len\\(scenario\\)"):
        venv.reset(seed=7, options={"scenario": [ENDLESS_SCENARIO]})
    assert [venv._core.source_state(i) for i in range(2)] == states


def test_one_scenario_family_per_sub_env() -> None:
    venv = SnakeAvoidVectorEnv(num_envs=3, scenario_family=["open", "slalom", "corridor"])
    for seed in range(3):
        venv.reset(seed=seed)
        assert [s.family for s in venv.scenarios] == ["open", "slalom", "corridor"]
        assert [len(s.obstacles) for s in venv.scenarios] == [1, 3, 1]
        assert venv.scenarios[2].corridor_width is not None and venv.scenarios[0].corridor_width is None


def test_vector_constructor_validation() -> None:
    for kwargs, name in [
        ({"num_envs": 0}, "num_envs"),
        ({"num_envs": 2, "num_threads": 0}, "num_threads"),
        ({"num_envs": 2, "max_episode_steps": 0}, "max_episode_steps"),
        ({"num_envs": 2, "render_mode": "human"}, "render_mode"),
        ({"num_envs": 2, "scenario_family": "x"}, "scenario_family"),
        ({"num_envs": 2, "scenario_family": ["open"]}, "scenario_family"),
        ({"num_envs": 2, "scenario_family": ["open", "x"]}, "scenario_family"),
        ({"num_envs": 2, "dt": 0.0}, "dt"),
    ]:
        with pytest.raises(InvalidParameterError, match=name):
            SnakeAvoidVectorEnv(**kwargs)
    with pytest.raises(TypeError, match="bogus"):
        SnakeAvoidVectorEnv(num_envs=2, bogus=1)


@pytest.mark.parametrize(
    "bad",
    [
        np.zeros((2, 4)),
        np.zeros((3, 3)),
        np.zeros((6,)),  # flat: must not be reinterpreted as (2, 3)
        np.zeros((3, 2)),  # transposed: must not be reinterpreted as (2, 3)
        np.zeros((2, 3, 1)),
        np.array([[0.0, np.nan, 0.0], [0.0, 0.0, 0.0]]),
        np.array([[0.0, 0.0, 0.0], [np.inf, 0.0, 0.0]]),
    ],
    ids=["2x4", "3x3", "flat6", "3x2", "2x3x1", "nan", "inf"],
)
def test_invalid_actions_raise_and_change_nothing(make_vec: Callable[..., Any], bad: np.ndarray) -> None:
    venv, reference = make_vec(2), make_vec(2)
    actions = random_actions(6, 5, (2, 3))
    venv.reset(seed=1)
    reference.reset(seed=1)
    venv.step(actions[0])
    reference.step(actions[0])
    with pytest.raises(ValueError):
        venv.step(bad)
    for a in actions[1:]:
        assert_identical(list(venv.step(a)[:4]), list(reference.step(a)[:4]))


def test_vector_render(make_vec: Callable[..., Any]) -> None:
    venv = make_vec(2, render_mode="rgb_array")
    venv.reset(seed=0)
    frames = venv.render()
    assert len(frames) == 2 and all(f.shape == (480, 480, 3) and f.dtype == np.uint8 for f in frames)
    assert not np.array_equal(frames[0], frames[1])  # different scenarios
    assert make_vec(1).render() is None


# ----------------------------------------------------------------------------- SB3 adapter


def test_sb3_adapter_infos() -> None:
    from snake_avoid.sb3 import NativeVecEnv

    venv = NativeVecEnv(3, seed=4, max_episode_steps=25)
    obs = venv.reset()
    assert obs.shape == (3, OBS_DIM) and obs.dtype == np.float32
    returns, lengths = np.zeros(3), np.zeros(3, dtype=int)
    finished = []
    for a in random_actions(4, 90, (3, 3)):
        venv.step_async(a)
        obs, rewards, dones, infos = venv.step_wait()
        assert obs.shape == (3, OBS_DIM) and rewards.dtype == np.float32 and dones.dtype == bool and len(infos) == 3
        returns += rewards
        lengths += 1
        for i, info in enumerate(infos):
            if not dones[i]:
                assert set(info) == {"is_success", "contact", "min_clearance"}
                continue
            assert {"switches", "energy", "numerical_failure"} <= set(info)
            term = info["terminal_observation"]
            assert term.shape == (OBS_DIM,) and term.dtype == np.float32 and venv.observation_space.contains(term)
            assert not np.array_equal(term, obs[i])  # obs is already the next episode's first
            assert isinstance(info["TimeLimit.truncated"], bool)
            assert info["TimeLimit.truncated"] == (
                info["episode"]["l"] == 25
                and not info["is_success"]
                and not info["contact"]
                and not info["numerical_failure"]
            )
            assert info["episode"]["l"] == lengths[i]
            assert info["episode"]["r"] == pytest.approx(returns[i], abs=1e-3)
            finished.append(info)
            returns[i], lengths[i] = 0.0, 0
    assert len(finished) >= 3
    assert any(f["TimeLimit.truncated"] for f in finished) or any(f["contact"] or f["is_success"] for f in finished)


def test_sb3_adapter_matches_dummy_vec_env_over_single_envs() -> None:
    """NativeVecEnv, whose step the core builds, against SB3's own DummyVecEnv over gym.make
    envs with the same seeds: the same observations, rewards and dones bit for bit, the same
    terminal observations and info entries, and episode = {r, l} as SB3's VecMonitor counts."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    from snake_avoid.sb3 import NativeVecEnv

    n, limit = 3, 25
    native = NativeVecEnv(n, seed=4, max_episode_steps=limit)
    reference = VecMonitor(DummyVecEnv([lambda: gym.make("SnakeAvoid-v0", max_episode_steps=limit)] * n))
    reference.seed(4)
    assert_identical(native.reset(), reference.reset())
    ended = 0
    for a in random_actions(4, 90, (n, 3)):
        obs, rewards, dones, infos = native.step(a)
        expected_obs, expected_rewards, expected_dones, expected_infos = reference.step(a)
        assert_identical(obs, expected_obs)
        assert_identical(rewards, expected_rewards)
        assert_identical(dones, expected_dones)
        for info, expected, done in zip(infos, expected_infos, dones, strict=True):
            shared = {"is_success", "contact", "min_clearance"}
            if done:
                assert_identical(info["terminal_observation"], expected["terminal_observation"])
                assert info["TimeLimit.truncated"] is expected["TimeLimit.truncated"]
                assert info["episode"]["l"] == expected["episode"]["l"]
                assert info["episode"]["r"] == pytest.approx(
                    expected["episode"]["r"], abs=1e-4
                )  # VecMonitor sums float32
                shared |= {
                    "switches",
                    "energy",
                    "numerical_failure",
                    "terminal_observation",
                    "TimeLimit.truncated",
                    "episode",
                }
                ended += 1
            assert set(info) == shared
            assert all(info[k] == expected[k] for k in shared - {"terminal_observation", "episode"})
    assert ended >= 3


def test_sb3_adapter_reset_matches_vector_env() -> None:
    from snake_avoid.sb3 import NativeVecEnv

    venv = NativeVecEnv(2, seed=10)
    obs = venv.reset()
    native = SnakeAvoidVectorEnv(num_envs=2)
    expected, _ = native.reset(seed=10)
    assert_identical(obs, expected)
    assert venv.seed(3) == [3, 4]
    assert_identical(venv.reset(), native.reset(seed=3)[0])


def test_sb3_ppo_learns_a_few_hundred_steps() -> None:
    from stable_baselines3 import PPO

    from snake_avoid.sb3 import NativeVecEnv

    venv = NativeVecEnv(4, seed=0)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu", verbose=0)
    model.learn(256)
    assert model.num_timesteps >= 256
    assert len(model.ep_info_buffer) > 0  # the adapter's "episode" infos reached SB3
    assert all({"r", "l"} <= set(ep) for ep in model.ep_info_buffer)
    action, _ = model.predict(venv.reset(), deterministic=True)
    assert action.shape == (4, 3)


def test_sb3_adapter_methods_and_attributes_act_on_the_chosen_sub_envs() -> None:
    """SB3's VecEnv conventions: env_method, get_attr and set_attr on the sub-envs that
    `indices` selects (one result per sub-env), the batch's own attributes shared."""
    from snake_avoid.sb3 import NativeVecEnv

    venv = NativeVecEnv(3, seed=2)
    venv.reset()
    single = gym.make("SnakeAvoid-v0").unwrapped
    expected = single.encode_action(0.6, 2.0, 0.4)
    for indices, count in ((None, 3), ([0, 2], 2), (1, 1), (range(2), 2)):
        actions = venv.env_method("encode_action", 0.6, 2.0, indices=indices, at=0.4)
        assert len(actions) == count
        for a in actions:
            assert_identical(a, expected)
    decoded = single.core.decode_action(tuple(map(float, expected)))
    assert venv.env_method("decode_action", expected, indices=[0]) == [decoded]
    venv.set_attr("curriculum_level", 3, indices=[1])
    assert venv.get_attr("curriculum_level", indices=[1]) == [3]
    with pytest.raises(AttributeError):
        venv.get_attr("curriculum_level", indices=[0])  # set on sub-env 1 only
    venv.set_attr("curriculum_level", 5)
    assert venv.get_attr("curriculum_level") == [5, 5, 5]
    assert venv.get_attr("dt") == [0.5] * 3 and venv.get_attr("render_mode", [2]) == [None]
    assert venv.get_attr("observation_space", 0) == [venv.observation_space]
    assert venv.get_attr("scenario") == venv.venv.scenarios
    assert venv.env_method("stats", indices=2)[0]["steps"] == venv.venv.episode_stats(2)["steps"]
    with pytest.raises(AttributeError, match="every sub-env"):
        venv.env_method("step", np.zeros(3), indices=[0])
    # A sub-env's reset restarts it alone, as a single env reset with that seed.
    venv.step(np.zeros((3, 3)))
    steps_before = [venv.venv.episode_stats(i)["steps"] for i in range(3)]
    ((obs, info),) = venv.env_method("reset", seed=11, indices=[1])
    expected_obs, expected_info = gym.make("SnakeAvoid-v0").reset(seed=11)
    assert_identical(obs, expected_obs)
    assert info["clearance"] == expected_info["clearance"]
    assert [venv.venv.episode_stats(i)["steps"] for i in range(3)] == [steps_before[0], 0, steps_before[2]]


def test_sb3_adapter_counts_as_monitor_wrapped_and_evaluate_policy_does_not_warn() -> None:
    import warnings

    from stable_baselines3 import PPO
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    from snake_avoid.sb3 import NativeVecEnv

    venv = NativeVecEnv(2, seed=0, max_episode_steps=20)
    assert venv.env_is_wrapped(Monitor) == [True, True] and venv.env_is_wrapped(Monitor, indices=[1]) == [True]
    assert venv.env_is_wrapped(gym.wrappers.TimeLimit) == [True, True]
    assert venv.env_is_wrapped(gym.wrappers.RecordVideo) == [False, False]
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=8, device="cpu", seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # evaluate_policy warns when it finds no Monitor
        rewards, lengths = evaluate_policy(model, venv, n_eval_episodes=4, return_episode_rewards=True)
    assert len(rewards) == 4 and all(1 <= n <= 20 for n in lengths)


def test_noise_generators_follow_the_seeds() -> None:
    """Each sub-env's noise generator is its seed's child (`noise_state`), set at the first reset
    and by every seeded reset; an unseeded reset after it continues the stream, a masked-off
    sub-env keeps its own; bad seeds are refused with nothing changed."""
    from snake_avoid.env import noise_state

    venv = SnakeAvoidVectorEnv(3, observation_noise=0.05, num_threads=1)
    core = venv._core
    venv.reset(seed=40)
    after_first = [core.noise_state(i) for i in range(3)]
    for i in range(3):  # seeded, then one draw for the reset's observation: as a single env
        assert after_first[i] != noise_state(40 + i)
        single = gym.make("SnakeAvoid-v0", observation_noise=0.05).unwrapped
        single.reset(seed=40 + i)
        assert single.core.noise_state == after_first[i]
    venv.step(np.zeros((3, 3)))
    moved = [core.noise_state(i) for i in range(3)]
    assert all(m != a for m, a in zip(moved, after_first, strict=True))
    with pytest.raises(InvalidParameterError):
        venv.reset(seed=-3)
    assert [core.noise_state(i) for i in range(3)] == moved
    venv.reset(seed=[None, 40, None], options={"reset_mask": np.array([False, True, False])})
    assert [core.noise_state(i) for i in range(3)] == [moved[0], after_first[0], moved[2]]
