"""SnakeAvoid-v0 (snake_avoid.env.SnakeAvoidEnv): API conformance, rewards, determinism,
pickling, pinned scenarios, validation, rendering and the scenario format."""

from __future__ import annotations

import itertools
import json
import math
import pickle
import threading
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from helpers import NOMINAL, PASS_SCENARIO, assert_identical, env_rollout, episode_digest, random_actions, run_python

import snake_avoid
from snake_avoid import InvalidParameterError, _core
from snake_avoid.env import SnakeAvoidEnv
from snake_avoid.scenarios import FAMILIES, Obstacle, Scenario, draw_set, load, sample, save

REWARD_KEYS = {
    "reward_progress",
    "reward_contact",
    "reward_axis",
    "reward_path",
    "reward_energy",
    "reward_success",
    "reward_clearance",
    "reward_axis_peak",
    "reward_failure",
}
BODY_COLOUR = (40, 110, 200)
CONTACT_RED = (220, 30, 30)
BACKGROUND = (246, 244, 238)


def run_nominal(
    env: gym.Env, scenario: dict[str, Any], max_steps: int = 300
) -> list[tuple[np.ndarray, float, bool, bool, dict]]:
    """Reset into `scenario` and keep the nominal gait until the episode ends."""
    env.reset(options={"scenario": scenario})
    out = []
    for _ in range(max_steps):
        obs, reward, terminated, truncated, info = env.step(NOMINAL)
        out.append((obs, float(reward), terminated, truncated, info))
        if terminated or truncated:
            break
    return out


def colour_count(frame: np.ndarray, colour: tuple[int, int, int]) -> int:
    return int(np.all(frame == np.array(colour, dtype=np.uint8), axis=-1).sum())


# ----------------------------------------------------------------------------- checkers


def registered(env_id: str, **kwargs: Any) -> SnakeAvoidEnv:
    """The env `gym.make(env_id)` wraps. gym.make warns that v0 is not the newest version; the
    checkers below then run with every warning an error."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*is out of date", category=DeprecationWarning)
        return gym.make(env_id, **kwargs).unwrapped  # type: ignore[return-value]


@pytest.mark.parametrize("env_id", ["SnakeAvoid-v0", "SnakeAvoid-v1"])
def test_gymnasium_env_checker_passes_without_warnings(env_id: str) -> None:
    from gymnasium.utils.env_checker import check_env

    env = registered(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env)


@pytest.mark.parametrize("env_id", ["SnakeAvoid-v0", "SnakeAvoid-v1"])
def test_gymnasium_env_checker_with_rgb_array_rendering(env_id: str) -> None:
    from gymnasium.utils.env_checker import check_env

    env = registered(env_id, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env)


@pytest.mark.parametrize("env_id", ["SnakeAvoid-v0", "SnakeAvoid-v1"])
def test_sb3_env_checker_passes_without_warnings(env_id: str) -> None:
    from stable_baselines3.common.env_checker import check_env

    env = registered(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, warn=True)


def test_v1_has_six_slots_a_look_ahead_and_the_dense_default() -> None:
    env = gym.make("SnakeAvoid-v1")
    assert env.observation_space.shape == (71,) and env.spec is not None and env.spec.max_episode_steps == 400
    assert env.unwrapped.scenario_family == "dense"
    assert [f[0] for f in env.unwrapped.observation_fields[:41]] == [
        f[0] for f in registered("SnakeAvoid-v0").observation_fields
    ]


def test_make_with_module_prefix_in_fresh_process() -> None:
    code = (
        "import sys, gymnasium as gym\n"
        "assert 'snake_avoid' not in sys.modules\n"
        "env = gym.make('snake_avoid:SnakeAvoid-v0')\n"
        "assert type(env.unwrapped).__module__ == 'snake_avoid.env', type(env.unwrapped)\n"
        "obs, info = env.reset(seed=0)\n"
        "assert env.observation_space.contains(obs)\n"
        "obs, r, term, trunc, info = env.step(env.action_space.sample())\n"
        "print(env.spec.id, env.spec.max_episode_steps, obs.shape)\n"
    )
    assert run_python(code) == "SnakeAvoid-v0 200 (41,)"


def test_registration_is_idempotent() -> None:
    snake_avoid.register_envs()
    snake_avoid.register_envs()
    spec = gym.spec("SnakeAvoid-v0")
    assert spec.max_episode_steps == 200
    assert spec.entry_point == "snake_avoid.env:SnakeAvoidEnv"
    assert spec.vector_entry_point == "snake_avoid.vector:SnakeAvoidVectorEnv"


# ----------------------------------------------------------------------------- spaces, rewards


def test_spaces(env: gym.Env) -> None:
    assert env.observation_space.shape == (snake_avoid.OBS_DIM,) == (41,)
    assert env.observation_space.dtype == np.float32
    assert env.action_space.shape == (3,) and env.action_space.dtype == np.float32
    assert np.all(env.action_space.low == -1.0) and np.all(env.action_space.high == 1.0)


def test_a_slalom_shows_all_three_obstacles_nearest_first(make_env: Callable[..., gym.Env]) -> None:
    # The body spans ~8.6 m along the course: the head must see the third obstacle while the tail
    # is still beside the first.
    from snake_avoid.env import OBSERVATION_FIELDS

    names = [f[0] for f in OBSERVATION_FIELDS]
    env = make_env(scenario_family="slalom")
    obs, _ = env.reset(seed=1)  # the nominal gait passes the first two obstacles of this one
    dy = [obs[names.index(f"obstacle{s}_dy_head")] for s in (1, 2, 3)]
    assert [obs[names.index(f"obstacle{s}_present")] for s in (1, 2, 3)] == [1, 1, 1]
    assert 0 < dy[0] < dy[1] < dy[2]
    while obs[names.index("obstacle1_dy_head")] > -5:  # until the head is 5 m past the first obstacle
        obs, _, terminated, truncated, _ = env.step(NOMINAL)
        assert not (terminated or truncated)
    assert obs[names.index("obstacle3_present")] == 1


@pytest.mark.parametrize("family", FAMILIES)
def test_reward_terms_sum_to_reward_and_obs_in_space(make_env: Callable[..., gym.Env], family: str) -> None:
    env = make_env(scenario_family=family)
    steps = 0
    for episode in range(4):
        obs, info = env.reset(seed=100 + episode)
        assert env.observation_space.contains(obs), obs
        assert isinstance(info["clearance"], float)
        for a in random_actions(episode, 200):
            obs, reward, terminated, truncated, info = env.step(a)
            steps += 1
            assert isinstance(reward, float)
            assert obs.dtype == np.float32 and obs.shape == (snake_avoid.OBS_DIM,)
            assert env.observation_space.contains(obs), obs
            terms = {k: v for k, v in info.items() if k.startswith("reward_")}
            assert set(terms) == REWARD_KEYS
            assert abs(sum(terms.values()) - reward) <= 1e-12, (terms, reward)
            # Each term has its fixed sign and meaning.
            assert terms["reward_contact"] == (-10.0 if info["contact"] else 0.0)
            assert terms["reward_success"] == (10.0 if info["is_success"] else 0.0)
            assert terms["reward_axis"] <= 0.0 and terms["reward_path"] <= 0.0 and terms["reward_energy"] <= 0.0
            assert info["contact"] == (info["obstacle_contact"] or info["wall_contact"])
            assert info["terminated"] == terminated
            if terminated or truncated:
                break
    assert steps > 20


def test_default_dt_and_time_per_step(make_env: Callable[..., gym.Env]) -> None:
    env = make_env()
    assert env.unwrapped.dt == 0.5
    env.reset(seed=0)
    env.step(NOMINAL)
    assert env.unwrapped.core.time == pytest.approx(0.5, abs=1e-12)
    assert make_env(decision_steps=10, dt=0.01).unwrapped.dt == pytest.approx(0.1)


def test_core_defaults_come_from_the_rust_config() -> None:
    """One source of defaults: the keys the core accepts, with the documented values."""
    from snake_avoid.env import CORE_DEFAULTS

    scenario = Scenario.from_dict(PASS_SCENARIO).core()
    assert CORE_DEFAULTS["n"] == 10 and CORE_DEFAULTS["decision_steps"] == 10
    assert CORE_DEFAULTS["dt"] == 0.05 and CORE_DEFAULTS["nominal_w"] == math.pi / 4
    assert CORE_DEFAULTS["torque_limit"] == 10.0 and CORE_DEFAULTS["terminate_on_contact"] is True
    assert CORE_DEFAULTS["reward_clearance_weight"] == 0.0 and CORE_DEFAULTS["clearance_margin"] == 0.3
    assert len(CORE_DEFAULTS) == 37 and CORE_DEFAULTS["obstacle_slots"] == 3 and CORE_DEFAULTS["look_ahead"] is None
    for key in CORE_DEFAULTS:  # every key is accepted on its own
        snake_avoid._core.Env({key: CORE_DEFAULTS[key]}, *scenario)


def test_default_rk4_step_is_converged(make_env: Callable[..., gym.Env], pass_scenario: dict) -> None:
    """Through switches, the body at the env's 50 ms RK4 step agrees with 2.5 ms steps to a few
    um (three orders below the contact sampling's ~1 mm), and halving the step divides the error by
    about 16: RK4's fourth order (measured 2.2e-5, 1.2e-6, 7.2e-8 m at 100, 50, 25 ms)."""
    actions = [
        np.array([0.3, -0.5, 0.4], np.float32),
        NOMINAL,
        NOMINAL,
        np.array([-0.6, 0.8, 0.9], np.float32),
        NOMINAL,
        np.array([0.0, 0.0, 0.2], np.float32),
    ]
    bodies = {}
    for dt in (1e-1, 5e-2, 2.5e-2, 2.5e-3):
        env = make_env(dt=dt, decision_steps=round(0.5 / dt))
        env.reset(options={"scenario": pass_scenario})
        for a in actions + [NOMINAL] * 6:
            env.step(a)
        bodies[dt] = env.unwrapped.core.body_points.copy()
    error = {dt: np.abs(bodies[dt] - bodies[2.5e-3]).max() for dt in (1e-1, 5e-2, 2.5e-2)}
    assert error[5e-2] < 5e-6, error
    assert error[1e-1] > 10 * error[5e-2] > 100 * error[2.5e-2], error


#: A slalom the nominal gait passes 0.16 m from its obstacles.
CLOSE_SLALOM = {
    "family": "slalom",
    "phase": 3.3887,
    "obstacles": [
        {"shape": "rect", "x": -0.977, "y": 6.272, "width": 0.705, "depth": 1.012},
        {"shape": "circle", "x": 0.741, "y": 11.230, "radius": 0.383},
        {"shape": "rect", "x": -0.051, "y": 17.049, "width": 0.461, "depth": 0.502},
    ],
}


def test_contact_sampling_of_the_default_step(make_env: Callable[..., gym.Env]) -> None:
    """Contact is checked halfway through and at the end of every RK4 step: at 50 ms (every 2.5 cm
    of travel) the smallest clearance of a close pass is that of 2.5 ms steps to 1 mm (a sampled
    minimum errs by ~h^2 / 8R, and only upwards beyond the bodies' ~1e-7 m disagreement)."""
    clearances = []
    for dt in (5e-2, 2.5e-3):
        env = make_env(dt=dt, decision_steps=round(0.5 / dt))
        env.reset(options={"scenario": CLOSE_SLALOM})
        terminated = truncated = False
        while not (terminated or truncated):
            _, _, terminated, truncated, info = env.step(NOMINAL)
        assert info["is_success"] and not info["contact"]
        clearances.append(info["episode_min_clearance"])
    assert 0.0 < clearances[1] - 1e-6 <= clearances[0] < clearances[1] + 1e-3, clearances


# ----------------------------------------------------------------------------- determinism


def test_same_seed_same_actions_bit_identical(make_env: Callable[..., gym.Env]) -> None:
    actions = random_actions(7, 120)
    a = env_rollout(make_env(), 42, actions)
    b = env_rollout(make_env(), 42, actions)
    assert sum(r["reset"] for r in a) >= 3  # several episodes, reset without a seed in between
    assert_identical(a, b)


def test_seed_determines_scenario(make_env: Callable[..., gym.Env]) -> None:
    env = make_env()
    scenarios = []
    for seed in (1, 2, 1):
        env.reset(seed=seed)
        scenarios.append(env.unwrapped.scenario)
    assert scenarios[0] == scenarios[2] != scenarios[1]
    # The first reset's scenario is the one sample() draws from the seeded generator.
    assert scenarios[0] == sample("mixed", np.random.default_rng(1))


def reference_dense(rng: np.random.Generator, p: dict[str, Any]) -> Scenario:
    """The dense family as documented in snake_avoid.scenarios, with the Generator's own calls."""
    phase = rng.uniform(0.0, 2.0 * math.pi)
    lo, hi = (int(c) for c in p["count"])
    count = int(rng.integers(lo, hi + 1)) if hi > lo else lo
    width = rng.uniform(*p["corridor_width"]) if rng.random() < p["corridor_probability"] else None
    y, obstacles = rng.uniform(*p["first_y"]), []
    for _ in range(count):
        if rng.random() < p["rect_probability"]:
            size: dict[str, float] = {"width": rng.uniform(*p["rect_width"]), "depth": rng.uniform(*p["rect_depth"])}
        else:
            size = {"radius": rng.uniform(*p["circle_radius"])}
        if width is None:
            x = rng.uniform(*p["lateral"])
        else:
            largest_half = 0.5 * (width - p["min_gap"])
            if "width" in size:
                size["width"] = min(size["width"], 2.0 * largest_half)
            else:
                size["radius"] = min(size["radius"], largest_half)
            half = 0.5 * size["width"] if "width" in size else size["radius"]
            touches = rng.random() < p["wall_probability"]
            side = -1.0 if rng.random() < 0.5 else 1.0
            inside = 0.5 * width - half
            x = side * inside if touches else side * rng.uniform(-inside, max(inside - p["min_gap"], -inside))
        obstacles.append(Obstacle("rect" if "width" in size else "circle", x, y, **size))
        y += rng.uniform(*p["spacing"])
    return Scenario(obstacles=tuple(obstacles), corridor_width=width, phase=phase, family="dense")


def test_dense_parameters_draw_what_the_documented_calls_draw() -> None:
    """With other parameters too (a fixed count, walls always), the core's draws are the
    reference's, and the module docstring's table gives the core's defaults and bounds."""
    from snake_avoid import scenarios as sc

    for kwargs in ({"count": [4, 4], "corridor_probability": 1.0, "wall_probability": 0.5}, {"count": [2, 6]}):
        params = {**sc.DENSE_DEFAULTS, **kwargs}
        ours, theirs = np.random.default_rng(3), np.random.default_rng(3)
        for _ in range(50):
            assert sample("dense", ours, kwargs) == reference_dense(theirs, params)
    doc = sc.__doc__ or ""
    for name, (default, lo, hi, is_range) in sc.DENSE_PARAMETERS.items():
        shown = "[" + ", ".join(f"{v:g}" for v in default) + "]" if is_range else f"{default[0]:g}"
        allowed = f"[lo, hi] in [{lo:g}, {hi:g}]" if is_range else f"[{lo:g}, {hi:g}]"
        row = next((line for line in doc.splitlines() if line.startswith(name + " ")), None)
        assert (
            row is not None
            and row.split()[1:] == [*shown.replace(", ", ",").split(), *allowed.split()]
            or (row is not None and " ".join(row.split()[1:]) == f"{shown} {allowed}")
        ), (name, row, shown, allowed)


def reference_sample(family: str, rng: np.random.Generator) -> Scenario:
    """The scenario distribution of snake_avoid.scenarios written with the Generator's own
    uniform() and integers(), the calls `sample` reproduces through the bit generator."""
    from snake_avoid import scenarios as sc

    def obstacle(y: float, inside: float | None = None) -> Obstacle:
        if rng.random() < sc.RECT_PROBABILITY:
            width, depth = rng.uniform(*sc.RECT_WIDTH), rng.uniform(*sc.RECT_DEPTH)
            x = rng.uniform(*(sc.OBSTACLE_X if inside is None else (-inside + width / 2, inside - width / 2)))
            return Obstacle("rect", x, y, width=width, depth=depth)
        radius = rng.uniform(*sc.CIRCLE_RADIUS)
        x = rng.uniform(*(sc.OBSTACLE_X if inside is None else (-inside + radius, inside - radius)))
        return Obstacle("circle", x, y, radius=radius)

    if family == "mixed":
        family = FAMILIES[int(rng.integers(0, 3))]
    if family == "dense":
        return reference_dense(rng, sc.DENSE_DEFAULTS)
    phase, width = rng.uniform(0.0, 2.0 * math.pi), None
    if family == "open":
        obstacles = [obstacle(rng.uniform(*sc.OBSTACLE_Y))]
    elif family == "corridor":
        width = rng.uniform(*sc.CORRIDOR_WIDTH)
        obstacles = [obstacle(rng.uniform(*sc.OBSTACLE_Y), inside=width / 2)]
    else:
        y, obstacles = rng.uniform(*sc.SLALOM_FIRST_Y), []
        for _ in range(sc.SLALOM_COUNT):
            obstacles.append(obstacle(y))
            y += rng.uniform(*sc.SLALOM_SPACING)
    return Scenario(obstacles=tuple(obstacles), corridor_width=width, phase=phase, family=family)


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("bit_generator", [np.random.PCG64, np.random.MT19937, np.random.Philox])
def test_sample_draws_what_the_generator_calls_draw(family: str, bit_generator: type) -> None:
    """Consecutive scenarios of one generator, and the generator's draws after them (its buffered
    32-bit half included), equal the reference's bit for bit, whatever the bit generator."""
    for seed in range(40):
        ours, theirs = np.random.Generator(bit_generator(seed)), np.random.Generator(bit_generator(seed))
        for _ in range(5):
            assert sample(family, ours) == reference_sample(family, theirs)
        # The generators continue alike, 32-bit draws first (they use a buffered half, if any).
        assert ours.integers(0, 2**32, 3).tolist() == theirs.integers(0, 2**32, 3).tolist()
        assert ours.random(3).tolist() == theirs.random(3).tolist()


def test_core_draws_wait_for_the_bit_generators_lock() -> None:
    """The core draws under the bit generator's lock, as numpy's own draws do: while another
    thread holds it (as numpy's bulk draws do with the GIL released), a draw waits, then draws
    what it would have drawn, and leaves the lock free."""
    rng = np.random.default_rng(5)
    expected = sample("mixed", np.random.default_rng(5))
    drawn: list[Scenario] = []
    worker = threading.Thread(
        target=lambda: drawn.append(Scenario.from_drawn(_core.sample_scenario("mixed", rng.bit_generator)))
    )
    with rng.bit_generator.lock:
        worker.start()
        worker.join(timeout=0.2)
        assert worker.is_alive() and not drawn, "the draw must wait for the lock"
    worker.join(timeout=10.0)
    assert drawn == [expected]
    assert rng.bit_generator.lock.acquire(blocking=False), "the draw must release the lock"
    rng.bit_generator.lock.release()


def test_sample_refuses_what_is_not_a_generator() -> None:
    for rng in (np.random.RandomState(0), np.random.PCG64(0), None):
        with pytest.raises(InvalidParameterError, match="rng"):
            sample("mixed", rng)  # type: ignore[arg-type]
    with pytest.raises(InvalidParameterError, match="scenario_family"):
        sample("maze", np.random.default_rng(0))


def test_bit_identical_across_processes() -> None:
    here = episode_digest(11, 80)
    child = run_python("import helpers; print(helpers.episode_digest(11, 80))")
    assert child == here
    assert episode_digest(12, 80) != here  # the digest does depend on the run


# ----------------------------------------------------------------------------- pickling


@pytest.mark.parametrize("wrapped", [True, False])
def test_pickle_mid_episode_continues_bit_identically(make_env: Callable[..., gym.Env], wrapped: bool) -> None:
    env = make_env() if wrapped else make_env().unwrapped
    actions = random_actions(3, 90)
    env.reset(seed=5)
    # Advance to the middle of an episode.
    for a in actions[:6]:
        _, _, terminated, truncated, _ = env.step(a)
        assert not (terminated or truncated)
    clone = pickle.loads(pickle.dumps(env))
    assert clone is not env and clone.unwrapped.scenario == env.unwrapped.scenario
    # Same continuation, including the resets (without seed) after the episode ends.
    ends = 0
    for a in actions[6:]:
        x, y = env.step(a), clone.step(a)
        assert_identical(list(x), list(y))
        if x[2] or x[3]:
            ends += 1
            assert_identical(list(env.reset()), list(clone.reset()))
    assert ends >= 2
    assert_identical(env.unwrapped.core.body_points, clone.unwrapped.core.body_points)


def test_pickle_right_after_reset(env: gym.Env) -> None:
    env.reset(seed=9)
    clone = pickle.loads(pickle.dumps(env))
    for a in random_actions(0, 10):
        assert_identical(list(env.step(a)), list(clone.step(a)))


def test_core_copy_is_bit_identical_and_independent(env: gym.Env) -> None:
    env.reset(seed=12)
    core = env.unwrapped.core
    for a in random_actions(4, 5):
        core.step(tuple(float(x) for x in a))
    copy, eta = core.copy(), core.eta
    assert type(copy) is type(core)
    for a in random_actions(5, 8):
        a = tuple(float(x) for x in a)
        assert_identical(list(copy.step(a)), list(core.step(a)))
    copy.step((0.0, 0.0, -1.0))
    assert core.eta != copy.eta and core.eta > eta  # stepping the copy leaves the original alone


# ----------------------------------------------------------------------------- pinned scenarios


def test_near_miss_penalty_follows_the_step_clearance(make_env: Callable[..., gym.Env], collide_scenario: dict) -> None:
    """reward_clearance = -weight x max(0, margin - the step's smallest clearance); 0 by default."""
    assert all(i["reward_clearance"] == 0.0 for *_, i in run_nominal(make_env(), collide_scenario))
    steps = run_nominal(make_env(reward_clearance_weight=2.0, clearance_margin=0.5), collide_scenario)
    penalties = [i["reward_clearance"] for *_, i in steps]
    for *_, i in steps:
        assert i["reward_clearance"] == pytest.approx(-2.0 * max(0.0, 0.5 - i["min_clearance"]), abs=1e-12)
    assert penalties[0] == 0.0 and penalties[-1] <= -1.0  # far at the start, touching at the end


def test_axis_peak_penalty_charges_the_growth_of_the_largest_offset(
    make_env: Callable[..., gym.Env], pass_scenario: dict
) -> None:
    """Summed over an episode, reward_axis_peak = -weight x the largest |axis offset|."""
    env = make_env(reward_axis_peak_weight=2.0)
    env.reset(options={"scenario": pass_scenario})
    peak, charged = 0.0, 0.0
    for a in [[0.5, 0.5, 0.5], NOMINAL, [-0.8, 0.2, 0.3], NOMINAL, [0.9, -0.9, 0.6], NOMINAL]:
        obs, _, terminated, _, info = env.step(np.asarray(a, np.float32))
        peak = max(peak, abs(env.unwrapped.core.stats()["axis_offset"]))
        charged += info["reward_axis_peak"]
        assert info["reward_axis_peak"] <= 0.0
    assert peak > 0.1
    assert charged == pytest.approx(-2.0 * peak, abs=1e-12)
    assert peak == env.unwrapped.core.stats()["max_axis_offset"]


@pytest.mark.parametrize("phase", [0.0, 1.5, 3.0, 4.7])
def test_nominal_gait_hits_wide_wall(env: gym.Env, collide_scenario: dict, phase: float) -> None:
    collide_scenario["phase"] = phase
    steps = run_nominal(env, collide_scenario)
    *before, (obs, reward, terminated, truncated, info) = steps
    assert terminated and not truncated
    assert info["contact"] and info["obstacle_contact"] and not info["wall_contact"]
    assert not info["is_success"]
    assert info["reward_contact"] == -10.0
    assert info["clearance"] <= 0.0 and info["episode_min_clearance"] <= 0.0
    assert not any(i["contact"] or i["switch_requested"] for *_, i in before)
    assert info["switches"] == 0
    assert 5 < len(steps) < 30  # the wall is 7 m ahead, at about 0.45 m per step
    assert env.unwrapped.scenario == Scenario.from_dict(collide_scenario)
    assert env.unwrapped.scenario.to_dict() == collide_scenario


@pytest.mark.parametrize("phase", [0.0, 1.5, 3.0, 4.7])
def test_nominal_gait_passes_far_obstacle(env: gym.Env, pass_scenario: dict, phase: float) -> None:
    pass_scenario["phase"] = phase
    steps = run_nominal(env, pass_scenario)
    *before, (obs, reward, terminated, truncated, info) = steps
    assert terminated and not truncated
    assert info["is_success"] and not info["contact"]
    assert info["reward_success"] == 10.0
    assert reward == pytest.approx(sum(v for k, v in info.items() if k.startswith("reward_")), abs=1e-12)
    assert all(not i["contact"] and not i["is_success"] and i["min_clearance"] > 0 for *_, i in before)
    # Success means the whole body is past the obstacle's far edge.
    tail_y = env.unwrapped.core.body_points[:, 1].min()
    assert tail_y > 7.0 + 0.25 + 0.1
    assert env.unwrapped.scenario.to_dict() == pass_scenario


def test_contact_without_termination(make_env: Callable[..., gym.Env], collide_scenario: dict) -> None:
    env = make_env(terminate_on_contact=False)
    env.reset(options={"scenario": collide_scenario})
    contacts = 0
    for _ in range(40):
        _, reward, terminated, truncated, info = env.step(NOMINAL)
        contacts += info["contact"]
        if info["contact"]:
            assert info["reward_contact"] == -10.0 and not terminated
    assert contacts >= 2


def test_narrow_corridor_wall_contact(env: gym.Env) -> None:
    steps = run_nominal(
        env, {"corridor_width": 1.0, "obstacles": [{"shape": "circle", "x": 0.0, "y": 50.0, "radius": 0.1}]}
    )
    info = steps[-1][-1]
    assert info["wall_contact"] and not info["obstacle_contact"] and steps[-1][2]


def test_pinned_scenario_with_seed_ignores_the_generator(env: gym.Env, pass_scenario: dict) -> None:
    env.reset(seed=0, options={"scenario": pass_scenario})
    assert env.unwrapped.scenario == Scenario.from_dict(pass_scenario)
    env.reset(options={"scenario": Scenario.from_dict(pass_scenario)})  # a Scenario works too
    assert env.unwrapped.scenario == Scenario.from_dict(pass_scenario)


RECT = {"shape": "rect", "x": 0.5, "y": 7.0, "width": 0.6, "depth": 0.6}
BAD_SCENARIOS = [
    ({"obstacles": [RECT], "bogus": 1}, "bogus"),
    ({"phase": 0.0}, "obstacles"),
    ({"obstacles": []}, "obstacles"),
    ({"obstacles": "rect"}, "obstacles"),
    ({"obstacles": [{**RECT, "shape": "triangle"}]}, "shape"),
    ({"obstacles": [{**RECT, "width": -1.0}]}, "obstacle.width"),
    ({"obstacles": [{**RECT, "depth": 0.0}]}, "obstacle.depth"),
    ({"obstacles": [{**RECT, "x": math.nan}]}, "obstacle.x"),
    ({"obstacles": [{**RECT, "y": math.inf}]}, "obstacle.y"),
    ({"obstacles": [{**RECT, "x": "0"}]}, "obstacle.x"),
    ({"obstacles": [{"shape": "circle", "x": 0.0, "y": 7.0}]}, "obstacle.radius"),
    ({"obstacles": [{"shape": "circle", "x": 0.0, "y": 7.0, "radius": -0.2}]}, "obstacle.radius"),
    ({"obstacles": [{"shape": "circle", "x": 0.0, "y": 7.0, "radius": 0.3, "width": 1.0}]}, "width"),
    ({"obstacles": [RECT], "corridor_width": -1}, "corridor_width"),
    ({"obstacles": [RECT], "corridor_width": math.nan}, "corridor_width"),
    ({"obstacles": [RECT], "phase": math.inf}, "phase"),
    ({"obstacles": [RECT], "family": 3}, "family"),
]


@pytest.mark.parametrize(
    ("scenario", "name"), BAD_SCENARIOS, ids=[n + str(i) for i, (_, n) in enumerate(BAD_SCENARIOS)]
)
def test_invalid_scenario_raises_and_changes_nothing(
    make_env: Callable[..., gym.Env], scenario: dict, name: str
) -> None:
    env, reference = make_env(), make_env()
    actions = random_actions(1, 6)
    for e in (env, reference):
        e.reset(seed=21)
        e.step(actions[0])
    pinned = env.unwrapped.scenario
    with pytest.raises(InvalidParameterError) as info:
        env.reset(options={"scenario": scenario})
    assert name in str(info.value), str(info.value)
    assert env.unwrapped.scenario == pinned
    for a in actions[1:]:
        assert_identical(list(env.step(a)), list(reference.step(a)))


def test_unknown_reset_option(env: gym.Env) -> None:
    with pytest.raises(InvalidParameterError, match="scenaro"):
        env.reset(options={"scenaro": {}})


# ----------------------------------------------------------------------------- constructor


BAD_KWARGS = [
    ({"n": 1}, "n"),
    ({"n": 300}, "n"),
    ({"n": 2.5}, "n"),
    ({"dt": 0.0}, "dt"),
    ({"dt": 1.0}, "dt"),
    ({"l": -1.0}, "l"),
    ({"speed": 0.0}, "speed"),
    ({"torque_limit": -1.0}, "torque_limit"),
    ({"w_min": 1.0, "w_max": 0.5}, "w_max"),
    ({"w_min": 0.0}, "w_min"),
    ({"L_min": 3.0, "L_max": 2.0}, "L_max"),
    ({"decision_steps": 0}, "decision_steps"),
    ({"decision_steps": 1.5}, "decision_steps"),
    ({"reward_contact_weight": -1.0}, "reward_contact_weight"),
    ({"reward_clearance_weight": -1.0}, "reward_clearance_weight"),
    ({"clearance_margin": 6.0}, "clearance_margin"),
    ({"terminate_on_contact": "yes"}, "terminate_on_contact"),
    ({"nominal_w": 0.0}, "nominal_w"),
    ({"nominal_L": 0.01}, "nominal_L"),
    ({"scenario_family": "x"}, "scenario_family"),
    ({"render_mode": "x"}, "render_mode"),
]


@pytest.mark.parametrize(
    ("kwargs", "name"), BAD_KWARGS, ids=[",".join(f"{k}={v}" for k, v in kw.items()) for kw, _ in BAD_KWARGS]
)
def test_invalid_constructor_argument(kwargs: dict, name: str) -> None:
    with pytest.raises(InvalidParameterError) as info:
        SnakeAvoidEnv(**kwargs)
    assert isinstance(info.value, ValueError)
    assert f"invalid {name} =" in str(info.value), str(info.value)


def test_invalid_constructor_argument_through_make() -> None:
    with pytest.raises(InvalidParameterError, match="invalid n ="):
        gym.make("SnakeAvoid-v0", n=1)
    with pytest.raises(InvalidParameterError, match="invalid dt ="):
        gym.make("SnakeAvoid-v0", dt=0)


def test_unknown_constructor_argument_is_type_error() -> None:
    with pytest.raises(TypeError, match="bogus"):
        gym.make("SnakeAvoid-v0", bogus=1)
    with pytest.raises(TypeError, match="bogus"):
        SnakeAvoidEnv(bogus=1)


def test_constructor_arguments_take_effect(make_env: Callable[..., gym.Env]) -> None:
    env = make_env(n=6, decision_steps=8, scenario_family="slalom")
    env.reset(seed=0)
    assert env.unwrapped.core.body_points.shape == (7, 2)
    assert env.unwrapped.dt == pytest.approx(0.4)  # 8 RK4 steps of 50 ms
    assert len(env.unwrapped.scenario.obstacles) == 3


# ----------------------------------------------------------------------------- actions


@pytest.mark.parametrize(
    "bad",
    [
        [math.nan, 0.0, 0.0],
        [0.0, math.inf, 0.0],
        [0.0, 0.0, -math.inf],
        [0.0, 0.0],
        [[0.0, 0.0, 0.0]],
        [0.0, 0.0, 0.0, 0.0],
    ],
    ids=["nan", "inf", "-inf", "short", "2d", "long"],
)
def test_invalid_action_raises_and_changes_nothing(make_env: Callable[..., gym.Env], bad: list) -> None:
    env, reference = make_env().unwrapped, make_env().unwrapped
    actions = random_actions(4, 8)
    for e in (env, reference):
        e.reset(seed=13)
        e.step(actions[0])
    body = env.core.body_points.copy()
    with pytest.raises(ValueError):
        env.step(np.array(bad, dtype=np.float32))
    assert_identical(env.core.body_points, body)
    for a in actions[1:]:
        assert_identical(list(env.step(a)), list(reference.step(a)))


@pytest.mark.parametrize(
    ("raw", "clipped"),
    [([5.0, -7.0, 3.0], [1.0, -1.0, 1.0]), ([-3.0, 2.0, -5.0], [-1.0, 1.0, -1.0]), ([1.5, 0.2, 0.4], [1.0, 0.2, 0.4])],
)
def test_actions_outside_box_are_clipped(make_env: Callable[..., gym.Env], raw: list, clipped: list) -> None:
    env, reference = make_env(), make_env()
    env.reset(seed=8)
    reference.reset(seed=8)
    for _ in range(3):
        x = env.step(np.array(raw, dtype=np.float32))
        y = reference.step(np.array(clipped, dtype=np.float32))
        assert_identical(list(x), list(y))


def test_encode_action_round_trip(env: gym.Env) -> None:
    u = env.unwrapped
    a = u.encode_action(0.6, 2.0, 0.5)
    assert a.dtype == np.float32 and a.shape == (3,) and env.action_space.contains(a)
    w, L, at = u.core.decode_action(tuple(float(x) for x in a))
    assert (w, L, at) == pytest.approx((0.6, 2.0, 0.5), abs=1e-6)
    assert u.encode_action(0.6, 2.0)[2] <= 0.0  # no switch


def test_switch_action_changes_gait(env: gym.Env) -> None:
    env.reset(seed=3)
    obs, *_, info = env.step(env.unwrapped.encode_action(1.0, 3.0, 0.1))
    assert info["switch_requested"]
    obs, *_, info = env.step(NOMINAL)
    assert env.unwrapped.core.gait[:2] == pytest.approx((1.0, 3.0), abs=1e-6)
    assert obs[2] == pytest.approx(1.0, abs=1e-6) and obs[3] == pytest.approx(3.0, abs=1e-6)
    assert info["switches"] == 1


# ----------------------------------------------------------------------------- time limit


def test_time_limit_truncation(env: gym.Env, endless_scenario: dict) -> None:
    env.reset(options={"scenario": endless_scenario})
    for k in range(1, 201):
        _, _, terminated, truncated, info = env.step(NOMINAL)
        assert not terminated
        assert truncated == (k == 200), k
    assert not info["numerical_failure"] and not info["is_success"]


def test_custom_max_episode_steps(make_env: Callable[..., gym.Env], endless_scenario: dict) -> None:
    env = make_env(max_episode_steps=5)
    env.reset(options={"scenario": endless_scenario})
    flags = [env.step(NOMINAL)[3] for _ in range(5)]
    assert flags == [False] * 4 + [True]


# ----------------------------------------------------------------------------- rendering


def test_rgb_array_shows_the_robot(make_env: Callable[..., gym.Env], pass_scenario: dict) -> None:
    env = make_env(render_mode="rgb_array")
    env.reset(options={"scenario": pass_scenario})
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.shape == (480, 480, 3) and frame.dtype == np.uint8
    assert colour_count(frame, BODY_COLOUR) > 300
    assert (frame != np.array(BACKGROUND, dtype=np.uint8)).any(axis=-1).sum() > 1000
    assert colour_count(frame, CONTACT_RED) == 0
    env.step(NOMINAL)
    assert not np.array_equal(env.render(), frame)  # the picture follows the robot


def test_contact_frame_is_red(make_env: Callable[..., gym.Env], collide_scenario: dict) -> None:
    env = make_env(render_mode="rgb_array")
    steps = run_nominal(env, collide_scenario)
    assert steps[-1][-1]["contact"]
    frame = env.render()
    assert colour_count(frame, CONTACT_RED) > 20
    reds = (frame[..., 0] > 180) & (frame[..., 1] < 80) & (frame[..., 2] < 80)
    assert reds.sum() > 50


def test_render_without_mode_warns(env: gym.Env) -> None:
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.unwrapped.render() is None


# ----------------------------------------------------------------------------- scenarios


@pytest.mark.parametrize("family", FAMILIES)
def test_scenario_dict_round_trip(family: str) -> None:
    for s in draw_set(family, 15, seed=4):
        d = s.to_dict()
        assert set(d) == set(Scenario.KEYS)
        assert Scenario.from_dict(d) == s
        assert Scenario.from_dict(json.loads(json.dumps(d))) == s
        assert Scenario.from_dict(d).to_dict() == d
        if family != "mixed":
            assert s.family == family
        assert 0.0 <= s.phase < 2 * math.pi


def test_scenario_families_follow_their_ranges() -> None:
    for s in draw_set("corridor", 30, seed=1):
        assert s.corridor_width is not None and 3.4 <= s.corridor_width <= 4.2
        (o,) = s.obstacles
        assert abs(o.x) + o.half_extents()[0] <= 0.5 * s.corridor_width + 1e-12
    for s in draw_set("slalom", 30, seed=1):
        assert len(s.obstacles) == 3 and s.corridor_width is None
        ys = [o.y for o in s.obstacles]
        assert 6.0 <= ys[0] <= 8.0 and all(4.5 <= b - a <= 6.5 for a, b in itertools.pairwise(ys))
    for s in draw_set("open", 30, seed=1):
        (o,) = s.obstacles
        assert 6.0 <= o.y <= 9.0 and -1.4 <= o.x <= 1.4


def test_scenario_save_load_round_trip(tmp_path: Path) -> None:
    scenarios = draw_set("mixed", 25, seed=99) + [
        Scenario.from_dict({"obstacles": [RECT], "corridor_width": 3.0, "phase": -0.25})
    ]
    path = tmp_path / "eval.json"
    save(scenarios, path)
    loaded = load(path)
    assert loaded == scenarios
    assert [s.to_dict() for s in loaded] == [s.to_dict() for s in scenarios]
    save(loaded, tmp_path / "again.json")
    assert (tmp_path / "again.json").read_text() == path.read_text()


def test_load_rejects_non_list(tmp_path: Path) -> None:
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"obstacles": [RECT]}))
    with pytest.raises(InvalidParameterError):
        load(path)


def test_loaded_scenario_replays_identically(make_env: Callable[..., gym.Env], tmp_path: Path) -> None:
    env = make_env()
    env.reset(seed=17)
    original = env.unwrapped.scenario
    save([original], tmp_path / "one.json")
    (loaded,) = load(tmp_path / "one.json")
    actions = random_actions(17, 12)
    a = [env.step(x) for x in actions]
    env2 = make_env()
    env2.reset(options={"scenario": loaded.to_dict()})
    assert env2.unwrapped.scenario == original
    b = [env2.step(x) for x in actions]
    assert_identical([list(x) for x in a], [list(x) for x in b])


def test_obstacle_helpers() -> None:
    rect = Obstacle.from_dict(RECT)
    assert rect.half_extents() == (0.3, 0.3) and rect.core() == ("rect", 0.5, 7.0, 0.6, 0.6)
    circle = Obstacle.from_dict({"shape": "circle", "x": 1, "y": 2, "radius": 0.4})
    assert circle.to_dict() == {"shape": "circle", "x": 1.0, "y": 2.0, "radius": 0.4}
    assert circle.core() == ("circle", 1.0, 2.0, 0.4, 0.0)
    s = Scenario.from_dict({"obstacles": [RECT, circle.to_dict()]})
    assert Scenario.from_dict(s.to_dict()) == s and s.obstacles[1] == circle


def docstring_table(doc: str, header: str) -> list[list[str]]:
    """The rows of the markdown table under `## header` of a docstring, as cells."""
    section = doc.split(f"## {header}", 1)[1].split("\n    ## ", 1)[0]
    rows = [line.strip() for line in section.splitlines() if line.strip().startswith("|")]
    return [[cell.strip() for cell in row.strip("|").split("|")] for row in rows[2:]]


def test_the_docstring_tables_are_the_cores_values() -> None:
    """The env docstring's tables (of v1) give the core's observation bounds and action ranges."""
    from snake_avoid.env import CORE_DEFAULTS

    env = gym.make("SnakeAvoid-v1").unwrapped
    fields = env.observation_fields
    doc = SnakeAvoidEnv.__doc__ or ""
    slots = CORE_DEFAULTS["obstacle_slots"]
    assert f"of {len(fields)} entries" in doc and f"SnakeAvoid-v0 has {slots} slots" in doc
    base = 11
    for index, _, lo, hi, unit in docstring_table(doc, "Observation Space"):
        first = int(index.replace("..", ",").split(",")[0].split("+")[0].strip())
        for i in [first] if "+" not in index else [first + 10 * s for s in range(6)]:
            name, low, high, field_unit = fields[i]
            assert (float(lo), float(hi), unit) == (low, high, field_unit), (index, name)
    assert len(fields) == base + 10 * gym.spec("SnakeAvoid-v1").kwargs["obstacle_slots"]
    rows = docstring_table(doc, "Action Space")
    assert rows[0][3] == f"[{CORE_DEFAULTS['w_min']}, {CORE_DEFAULTS['w_max']}]"
    assert rows[1][3] == f"[{CORE_DEFAULTS['L_min']}, {CORE_DEFAULTS['L_max']}]"
    assert f"{gym.spec('SnakeAvoid-v1').max_episode_steps} steps" in doc


# ----------------------------------------------------------------------------- model error


def test_the_model_error_table_is_the_cores() -> None:
    """The docstring's model-error table gives the core's defaults and ranges: each end is
    accepted, a value beyond it refused naming the argument and that range."""
    from snake_avoid.env import CORE_DEFAULTS

    rows = docstring_table(SnakeAvoidEnv.__doc__ or "", "Arguments")
    assert [r[0] for r in rows] == [
        "controller_mass_scale",
        "controller_friction_scale",
        "observation_noise",
        "torque_limit",
    ]
    for name, _, default, allowed, _ in rows:
        assert float(default) == CORE_DEFAULTS[name], name
        interval = allowed.split(" or ")[0]
        lo, hi = (float(x) for x in interval.strip("[]()").split(","))
        inside = [hi] + ([lo] if interval.startswith("[") else [])
        for value in inside:
            _core.Env({name: value}, *Scenario.from_dict(PASS_SCENARIO).core())
        for value in [lo - 0.25 * (hi - lo) if lo > 0 else -0.5, hi * 1.5, math.nan]:
            with pytest.raises(InvalidParameterError, match=rf"invalid {name} = .*: allowed \{interval[0]}"):
                gym.make("SnakeAvoid-v1", **{name: value})
    assert snake_avoid.MODEL_ERROR.keys() == {r[0] for r in rows}
    gym.make("SnakeAvoid-v1", **snake_avoid.MODEL_ERROR)


def test_defaults_are_the_exact_model_bit_for_bit(make_env: Callable[..., gym.Env]) -> None:
    """Scales of 1 and no noise, given explicitly, are the defaults: the same run, bit for bit."""
    exact = {"controller_mass_scale": 1.0, "controller_friction_scale": 1.0, "observation_noise": 0.0}
    actions = random_actions(31, 60)
    assert_identical(env_rollout(make_env(), 4, actions), env_rollout(make_env(**exact), 4, actions))


def test_a_mistaken_controller_changes_the_motion(make_env: Callable[..., gym.Env], pass_scenario: dict) -> None:
    """Masses and frictions now matter: with the model off, the plant's mass moves the robot."""
    heads = []
    wrong = {"controller_mass_scale": 2.0, "controller_friction_scale": 0.5}
    for kwargs in ({}, {"m": 2.0, "c_t": 0.05}, wrong, {**wrong, "m": 2.0, "c_t": 0.05}):
        env = make_env(**kwargs)
        run_nominal(env, pass_scenario, max_steps=12)
        heads.append(np.array(env.unwrapped.core.head))
    exact, other_plant, mistaken, mistaken_other_plant = heads
    # The exact controller makes the plant's mass and friction irrelevant (to round-off); the
    # mistaken one lags by centimetres, by another amount on another plant.
    assert np.abs(exact - other_plant).max() < 1e-9
    assert np.abs(exact - mistaken).max() > 1e-2 and np.abs(mistaken_other_plant - mistaken).max() > 1e-3, heads


def test_observation_noise_is_seeded_reproducible_and_leaves_the_dynamics(make_env: Callable[..., gym.Env]) -> None:
    """Noise changes only what the agent sees: a noisy env moves as a clean one (same rewards and
    infos) with observations a few centimetres off; the same seed gives the same noise bit for
    bit, also in another process; another seed other noise; the scenarios drawn are the same."""
    from snake_avoid.env import noise_state

    assert make_env().unwrapped.core.noise_state == noise_state(0)  # a noise-free env draws nothing
    actions = random_actions(7, 90)
    clean = env_rollout(make_env(), 3, actions)
    noisy = env_rollout(make_env(observation_noise=0.05), 3, actions)
    again = env_rollout(make_env(observation_noise=0.05), 3, actions)
    other = env_rollout(make_env(observation_noise=0.05), 4, actions)
    assert_identical(noisy, again)
    resets = 0
    for c, n in zip(clean, noisy, strict=True):
        assert {k: v for k, v in c.items() if k != "obs"} == {k: v for k, v in n.items() if k != "obs"}
        diff = np.abs(n["obs"] - c["obs"])
        assert 0 < diff.max() < 0.5 and np.all(diff[[2, 3, 10]] == 0)  # w, L, switch_pending exact
        resets += c["reset"]
    assert resets >= 2
    assert not any(np.array_equal(a["obs"], b["obs"]) for a, b in zip(noisy[1:], other[1:], strict=True))
    here = episode_digest(3, 60, observation_noise=0.05)
    child = run_python("import helpers; print(helpers.episode_digest(3, 60, observation_noise=0.05))")
    assert here == child and here != episode_digest(3, 60)


def test_a_refused_reset_leaves_the_noise_generator(make_env: Callable[..., gym.Env]) -> None:
    env = make_env(observation_noise=0.1)
    env.reset(seed=2)
    core = env.unwrapped.core
    before = core.noise_state
    for bad in ({"seed": -1}, {"seed": 3, "options": {"bogus": 1}}, {"seed": 3, "options": {"scenario": {"x": 1}}}):
        with pytest.raises(InvalidParameterError):
            env.reset(**bad)
        assert core.noise_state == before
    for name, value in (("observation_noise", 2.0), ("controller_friction_scale", 0.1)):
        with pytest.raises(InvalidParameterError, match=name):
            make_env(**{name: value})


def test_pickle_mid_episode_continues_with_the_same_noise(make_env: Callable[..., gym.Env]) -> None:
    env = make_env(**snake_avoid.MODEL_ERROR)
    actions = random_actions(13, 40)
    env.reset(seed=6)
    for a in actions[:5]:
        env.step(a)
    clone = pickle.loads(pickle.dumps(env))
    for a in actions[5:]:
        x, y = env.step(a), clone.step(a)
        assert_identical(list(x), list(y))
        if x[2] or x[3]:
            assert_identical(list(env.reset()), list(clone.reset()))


def test_torque_saturation_reaches_the_info_and_the_stats(make_env: Callable[..., gym.Env]) -> None:
    """A tight torque limit clips: the step's flag, the episode's fraction in the info and in
    the stats (saturated over integrated RK4 steps); the default limit of 10 N m does not clip
    the nominal gait."""
    for kwargs, clips in (({"torque_limit": 1.0, "controller_mass_scale": 2.0}, True), ({}, False)):
        env = make_env(**kwargs)
        env.reset(seed=1)
        flagged = 0
        for a in random_actions(2, 8):
            *_, info = env.step(a)
            flagged += info["torque_saturated"]
        s = env.unwrapped.core.stats()
        assert s["integration_steps"] == 8 * 10 or info["terminated"]
        assert info["torque_saturation"] == s["torque_saturation"] == s["saturated_steps"] / s["integration_steps"]
        assert (flagged > 0) == clips and (0 < s["torque_saturation"] < 1) == clips, s
