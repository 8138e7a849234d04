"""Stable-Baselines3 `VecEnv` adapter over the native batched env (`SnakeAvoidVectorEnv`).

SB3 expects same-step autoreset with the last observation in `infos[i]["terminal_observation"]`
and `TimeLimit.truncated`; this adapter runs the native env in `AutoresetMode.SAME_STEP` through
`SnakeAvoidVectorEnv.step_sb3`, whose list of info dicts the core builds (in Python that took
~55 us of a 16-env step under PPO).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvStepReturn

from snake_avoid.vector import SnakeAvoidVectorEnv


class NativeVecEnv(VecEnv):
    """`NativeVecEnv(num_envs, seed=0, **env_kwargs)`: SnakeAvoid-v0 stepped in Rust for SB3."""

    def __init__(self, num_envs: int, seed: int = 0, max_episode_steps: int = 200, **env_kwargs: Any) -> None:
        self.venv = SnakeAvoidVectorEnv(
            num_envs=num_envs, max_episode_steps=max_episode_steps, autoreset_mode=AutoresetMode.SAME_STEP, **env_kwargs
        )
        super().__init__(num_envs, self.venv.single_observation_space, self.venv.single_action_space)
        self._seed = seed
        self._actions = np.zeros((num_envs, 3))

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

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self.venv, attr_name) for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any) -> list[Any]:
        return [getattr(self.venv, method_name)(*method_args, **method_kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def _indices(self, indices: Any) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)
