"""SnakeAvoid for Ray RLlib: an env creator that Ray's worker processes can call.

    from ray.rllib.algorithms.ppo import PPOConfig
    from snake_avoid.ray import register_rllib_env

    register_rllib_env()  # "SnakeAvoid-v0" in Ray's registry, creator: env_creator
    config = (
        PPOConfig()
        .environment("SnakeAvoid-v0", env_config={"scenario_family": "mixed"})
        .env_runners(num_env_runners=1, num_envs_per_env_runner=8, gym_env_vectorize_mode="vector_entry_point")
    )
    algo = config.build_algo()
    algo.train()

An RLlib env runner is a Ray worker process that never ran the driver's `import snake_avoid`, so
`gym.make("SnakeAvoid-v0")` there fails with `NameNotFound: Environment SnakeAvoid doesn't exist`
(and the driver shows only an `IndexError`). `env_creator` imports the package itself, which
registers the envs in the worker. Elsewhere (any other worker process: Tune trials, a
multiprocessing pool, SB3's SubprocVecEnv) use the namespaced id `"snake_avoid:SnakeAvoid-v0"`,
with which Gymnasium imports the package before it looks the id up.

With `gym_env_vectorize_mode="vector_entry_point"` each env runner steps one native vector env
(`snake_avoid.vector.SnakeAvoidVectorEnv`: all its sub-envs in Rust) instead of RLlib's
Python loop over single envs; `num_threads` in the env config sets its Rust threads (default 1,
the env runner's one CPU; raise it with `num_cpus_per_env_runner`).
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from typing import Any

__all__ = ["ENV_ID", "NAMESPACED_ID", "env_creator", "register_rllib_env"]

#: The Gymnasium id the creator makes by default, and its namespaced form for other workers.
ENV_ID = "SnakeAvoid-v0"
NAMESPACED_ID = "snake_avoid:SnakeAvoid-v0"


def env_creator(config: Mapping[str, Any] | None = None) -> Any:
    """The env of an RLlib env config: `env_id` (default SnakeAvoid-v0) made with the config's
    other keys as env arguments; a native vector env of `num_envs` sub-envs when RLlib passes
    `num_envs` (its vector entry point), else one env. Imports snake_avoid here, in the worker,
    so that the ids are registered wherever the creator runs."""
    import gymnasium as gym

    import snake_avoid

    snake_avoid.register_envs()
    kwargs = dict(config or {})  # an EnvContext is a dict: its worker_index etc. are attributes
    env_id = str(kwargs.pop("env_id", ENV_ID))
    num_envs = kwargs.pop("num_envs", None)
    if num_envs is None:
        kwargs.pop("num_threads", None)
        return gym.make(env_id, **kwargs)
    kwargs.setdefault("num_threads", 1)
    return gym.make_vec(env_id, num_envs=int(num_envs), vectorization_mode="vector_entry_point", **kwargs)


def register_rllib_env(name: str = ENV_ID) -> str:
    """Register `env_creator` in Ray's registry as `name` (for `config.environment(name)`);
    returns `name`. Needs Ray (`pip install ".[ray]"`) and RLlib for training."""
    try:
        registry = importlib.import_module("ray.tune.registry")
    except ImportError:
        raise ImportError('snake_avoid.ray needs Ray: pip install ".[ray]"') from None
    registry.register_env(name, env_creator)
    return name
