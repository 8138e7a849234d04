"""The envs travel to other processes: made in a worker from a creator plus its config (the
namespaced id, `snake_avoid.ray.env_creator`, SB3's SubprocVecEnv) under the fork, spawn and
forkserver start methods, stepping as they do here, bit for bit; and pickled whole.

The parent steps a threaded native vector env before it starts the workers, so a forked child
starts with the core's worker threads running in its parent."""

from __future__ import annotations

import multiprocessing
import pickle
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from snake_avoid.ray import NAMESPACED_ID, env_creator

START_METHODS = ["fork", "spawn", "forkserver"]
STEPS = 6


def actions(num_envs: int | None) -> list[np.ndarray]:
    rng = np.random.default_rng(5)
    shape = (3,) if num_envs is None else (num_envs, 3)
    return [rng.uniform(-1, 1, shape) for _ in range(STEPS)]


def roll(env: Any, num_envs: int | None) -> np.ndarray:
    """The observations of a seeded reset and STEPS fixed actions, stacked."""
    obs, _ = env.reset(seed=3)
    seen = [np.asarray(obs, dtype=np.float64)]
    for a in actions(num_envs):
        obs = env.step(a)[0]
        seen.append(np.asarray(obs, dtype=np.float64))
    env.close()
    return np.stack(seen)


def roll_sb3(venv: Any) -> np.ndarray:
    """The same through SB3's VecEnv interface (seeded by venv.seed)."""
    venv.seed(3)
    seen = [venv.reset()]
    for a in actions(venv.num_envs):
        seen.append(venv.step(a.astype(np.float32))[0])
    venv.close()
    return np.stack(seen).astype(np.float64)


def make_native_sb3() -> Any:
    from snake_avoid.sb3 import NativeVecEnv

    return NativeVecEnv(3, num_threads=2)


#: name -> (creator, config, num_envs or None for a single env, SB3 interface)
CREATORS: dict[str, tuple[Callable[..., Any], dict[str, Any], int | None, bool]] = {
    "gym.make(namespaced id)": (lambda **kw: gym.make(NAMESPACED_ID, **kw), {"scenario_family": "slalom"}, None, False),
    "gym.make_vec(namespaced id)": (
        lambda **kw: gym.make_vec(NAMESPACED_ID, vectorization_mode="vector_entry_point", **kw),
        {"num_envs": 3, "num_threads": 2},
        3,
        False,
    ),
    "env_creator(config)": (lambda **kw: env_creator(kw), {"n": 8}, None, False),
    "env_creator(config with num_envs)": (lambda **kw: env_creator(kw), {"num_envs": 3, "num_threads": 2}, 3, False),
    "NativeVecEnv": (lambda **kw: make_native_sb3(), {}, 3, True),
}


def run_creator(name: str) -> np.ndarray:
    creator, config, num_envs, sb3 = CREATORS[name]
    env = creator(**config)
    return roll_sb3(env) if sb3 else roll(env, num_envs)


def worker(names: list[str]) -> dict[str, np.ndarray]:
    """In the child: make every env from its creator and config, and step it."""
    return {name: run_creator(name) for name in names}


@pytest.fixture(scope="module")
def here() -> dict[str, np.ndarray]:
    # A threaded vector env stepped first: the core's threads exist when the children start.
    venv = gym.make_vec("SnakeAvoid-v0", num_envs=4, num_threads=2)
    roll(venv, 4)
    return worker(list(CREATORS))


@pytest.mark.parametrize("method", START_METHODS)
def test_a_worker_process_makes_and_steps_every_env_as_here(method: str, here: dict[str, np.ndarray]) -> None:
    ctx = multiprocessing.get_context(method)
    with ctx.Pool(1) as pool:
        there = pool.apply_async(worker, (list(CREATORS),)).get(timeout=240)
    assert set(there) == set(here)
    for name in CREATORS:
        assert np.array_equal(there[name], here[name]), f"{name} under {method}"


def make_single() -> gym.Env[Any, Any]:
    return gym.make(NAMESPACED_ID)


@pytest.mark.parametrize("method", START_METHODS)
def test_sb3_subproc_vec_env_runs_the_creator_in_its_workers(method: str) -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    there = roll_sb3(SubprocVecEnv([make_single, make_single], start_method=method))
    assert np.array_equal(there, roll_sb3(DummyVecEnv([make_single, make_single])))


def test_the_single_env_pickles_and_steps_on() -> None:
    env = gym.make("SnakeAvoid-v0")
    expected = roll(env, None)
    copy = pickle.loads(pickle.dumps(gym.make("SnakeAvoid-v0")))
    assert np.array_equal(roll(copy, None), expected)


# The native vector env and the SB3 adapter pickle as their arguments (a creator plus config):
# the copy is a new env made with them, which steps as the original does after a reset.


def test_the_native_vector_env_pickles_and_steps_on() -> None:
    expected = roll(gym.make_vec("SnakeAvoid-v0", num_envs=3, num_threads=2), 3)
    copy = pickle.loads(pickle.dumps(gym.make_vec("SnakeAvoid-v0", num_envs=3, num_threads=2)))
    assert np.array_equal(roll(copy, 3), expected)


def test_the_sb3_adapter_pickles_and_steps_on() -> None:
    expected = roll_sb3(make_native_sb3())
    copy = pickle.loads(pickle.dumps(make_native_sb3()))
    assert np.array_equal(roll_sb3(copy), expected)
