"""Stable-Baselines3 `VecEnv` adapter over the native batched env (`SnakeAvoidVectorEnv`).

SB3 expects same-step autoreset with the last observation in `infos[i]["terminal_observation"]`
and `TimeLimit.truncated`; this adapter runs the native env in `AutoresetMode.SAME_STEP` through
`SnakeAvoidVectorEnv.step_sb3`, whose list of info dicts the core builds (in Python that took
~55 us of a 16-env step under PPO).

It follows SB3's `VecEnv` conventions: `render()` tiles the sub-envs' frames (`get_images()`)
with `render_mode="rgb_array"`, so `VecVideoRecorder` and `training_env.render()` work;
`get_attr`, `set_attr` and `env_method` act on the sub-envs `indices` selects (`SubEnv` views
of the batch); the infos carry Monitor's `episode` = {r, l} and TimeLimit's truncation, so
`env_is_wrapped(Monitor)` is true and `evaluate_policy` counts episodes as with a Monitor.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.wrappers import TimeLimit
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvStepReturn

from snake_avoid import _core
from snake_avoid.vector import SnakeAvoidVectorEnv

#: Methods of the batch that act on every sub-env at once: not methods of a sub-env.
BATCH_METHODS = frozenset({"step", "step_sb3", "step_async", "step_wait", "close", "get_images", "render"})


class SubEnv:
    """Sub-env i of a `SnakeAvoidVectorEnv`, as `NativeVecEnv`'s `get_attr`, `set_attr` and
    `env_method` see it: its own `scenario`, `render()`, `frame()`, `stats()` and `reset()`;
    `encode_action`/`decode_action` of the single env; attributes set with `set_attr` are its
    own; any other attribute is the batch's (shared by all its sub-envs: `render_mode`,
    `metadata`, `dt`, `max_episode_steps`, ...), and the batch's methods that step or close
    every sub-env are not a sub-env's (AttributeError)."""

    def __init__(self, venv: SnakeAvoidVectorEnv, index: int, shared: dict[str, Any] | None = None) -> None:
        self.venv = venv
        self.index = index
        #: What the batch's views share (the action encoder).
        self._shared = {} if shared is None else shared

    def __getattr__(self, name: str) -> Any:
        # Reached only for names that are not the view's own (nor, while it is being built or
        # unpickled, its own fields: those stay unknown).
        if name.startswith("__") or name in ("venv", "index", "_shared"):
            raise AttributeError(name)
        if name in BATCH_METHODS:
            raise AttributeError(f"{name!r} acts on every sub-env of the batch: call it on NativeVecEnv")
        if name == "observation_space":
            return self.venv.single_observation_space
        if name == "action_space":
            return self.venv.single_action_space
        return getattr(self.venv, name)

    @property
    def unwrapped(self) -> SubEnv:
        return self

    @property
    def scenario(self) -> Any:
        """The scenario of this sub-env's current episode."""
        return self.venv.scenarios[self.index]

    def stats(self) -> dict[str, Any]:
        """Totals of this sub-env's current (or just ended) episode."""
        return self.venv.episode_stats(self.index)

    def frame(self, view: str | float | None = None, size: tuple[int, int] | None = None) -> np.ndarray:
        return self.venv.frame(self.index, view, size)

    def render(self) -> np.ndarray | None:
        """This sub-env's frame in "rgb_array" mode (as the single env's `render`), else None."""
        return self.frame() if self.venv.render_mode == "rgb_array" else None

    def encode_action(self, w: float, L: float, at: float | None = None) -> np.ndarray:
        """The action that switches to (w, L) after fraction `at` of the interval (None: no switch)."""
        return np.array(self._encoder().encode_action(w, L, at), dtype=np.float32)

    def decode_action(self, action: Any) -> tuple[float, float, float | None]:
        """(w, L, at) of an action (`at` None: no switch)."""
        a = np.asarray(action, dtype=np.float64)
        return self._encoder().decode_action((float(a[0]), float(a[1]), float(a[2])))

    def _encoder(self) -> _core.Env:
        # The single env's encoding is the core Env's, which depends on the config only.
        if "encoder" not in self._shared:
            self._shared["encoder"] = _core.Env(self.venv._config, *self.scenario.core())
        encoder: _core.Env = self._shared["encoder"]
        return encoder

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Restart this sub-env alone (the batch's `reset` with a reset mask) and return its
        first observation and reset info; the others go on. (As with DummyVecEnv's
        `env_method("reset")`, the adapter's last observations are not updated.)"""
        n = self.venv.num_envs
        mask = np.zeros(n, dtype=bool)
        mask[self.index] = True
        seeds: list[int | None] = [None] * n
        seeds[self.index] = seed
        obs, info = self.venv.reset(seed=seeds, options={**(options or {}), "reset_mask": mask})
        return obs[self.index], {k: v[self.index] for k, v in info.items() if not k.startswith("_")}


class NativeVecEnv(VecEnv):
    """`NativeVecEnv(num_envs, seed=0, **env_kwargs)`: SnakeAvoid-v0 stepped in Rust for SB3
    (`env_kwargs` as `gymnasium.make_vec`'s: `render_mode="rgb_array"`, `render_view`, the core's
    arguments, ...)."""

    def __init__(self, num_envs: int, seed: int = 0, max_episode_steps: int = 200, **env_kwargs: Any) -> None:
        #: The arguments it was made with: what it pickles (see `__getstate__`).
        self._arguments = {"num_envs": num_envs, "seed": seed, "max_episode_steps": max_episode_steps, **env_kwargs}
        self.venv = SnakeAvoidVectorEnv(
            num_envs=num_envs, max_episode_steps=max_episode_steps, autoreset_mode=AutoresetMode.SAME_STEP, **env_kwargs
        )
        shared: dict[str, Any] = {}
        self.envs = [SubEnv(self.venv, i, shared) for i in range(num_envs)]
        super().__init__(num_envs, self.venv.single_observation_space, self.venv.single_action_space)
        # SB3 keeps only the render modes; VecVideoRecorder reads the frame rate here too.
        self.metadata = {**self.metadata, "render_fps": self.venv.metadata["render_fps"]}
        self._seed = seed
        self._actions = np.zeros((num_envs, 3))

    def __getstate__(self) -> dict[str, Any]:
        """Pickles as its arguments (a creator plus config), for worker processes: the copy is a
        new adapter made with them, which SB3 resets before use (episodes are not carried)."""
        return dict(self._arguments)

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(**state)  # type: ignore[misc]

    def reset(self) -> np.ndarray:
        obs, _ = self.venv.reset(seed=self._seed)
        self._seed += self.num_envs  # a later reset() draws fresh seeds, as DummyVecEnv does
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions  # float32 from SB3: the core widens it

    def step_wait(self) -> VecEnvStepReturn:
        # Built in the core: the infos, float32 rewards, and for ended episodes
        # terminal_observation, TimeLimit.truncated and episode = {r, l}.
        return self.venv.step_sb3(self._actions)

    def close(self) -> None:
        pass

    def seed(self, seed: int | None = None) -> Sequence[None | int]:
        self._seed = 0 if seed is None else seed
        return [self._seed + i for i in range(self.num_envs)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        """Every sub-env's frame (`render_view`, `render_size`); SB3's `render()` tiles them."""
        if self.render_mode != "rgb_array":
            raise _core.InvalidParameterError(
                f"get_images() needs render_mode='rgb_array' (got {self.render_mode!r}): NativeVecEnv(..., "
                "render_mode='rgb_array')"
            )
        return self.venv.get_images()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(env, attr_name) for env in self._chosen(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        for env in self._chosen(indices):
            setattr(env, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any) -> list[Any]:
        return [getattr(env, method_name)(*method_args, **method_kwargs) for env in self._chosen(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        """True for Monitor and TimeLimit (and their base classes): the infos carry Monitor's
        `episode` = {r, l} at every episode end and TimeLimit's truncation."""
        wrapped = issubclass(Monitor, wrapper_class) or issubclass(TimeLimit, wrapper_class)
        return [wrapped for _ in self._chosen(indices)]

    def _chosen(self, indices: Any) -> list[SubEnv]:
        return [self.envs[i] for i in self._get_indices(indices)]
