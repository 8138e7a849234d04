"""Stable-Baselines3 `VecEnv` adapter over the native batched env (`SnakeAvoidVectorEnv`).

SB3 expects same-step autoreset with the last observation in `infos[i]["terminal_observation"]`
and `TimeLimit.truncated`; this adapter runs the native env in `AutoresetMode.SAME_STEP` and
converts its dict-of-arrays info into SB3's list of dicts.
"""

from __future__ import annotations

import inspect
from typing import Any, Sequence

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvStepReturn

from snake_avoid.vector import SnakeAvoidVectorEnv


def _env_info(is_success: bool, contact: bool, min_clearance: float, switches: int, energy: float,
              numerical_failure: bool) -> dict[str, Any]:
    """One sub-env's SB3 info dict (a dict display: twice as fast per env as a comprehension)."""
    return {"is_success": is_success, "contact": contact, "min_clearance": min_clearance, "switches": switches,
            "energy": energy, "numerical_failure": numerical_failure}


#: Info entries copied into SB3's per-env dicts.
INFO_KEYS = tuple(inspect.signature(_env_info).parameters)


class NativeVecEnv(VecEnv):
    """`NativeVecEnv(num_envs, seed=0, **env_kwargs)`: SnakeAvoid-v0 stepped in Rust for SB3."""

    def __init__(self, num_envs: int, seed: int = 0, max_episode_steps: int = 200, **env_kwargs: Any) -> None:
        self.venv = SnakeAvoidVectorEnv(
            num_envs=num_envs, max_episode_steps=max_episode_steps, autoreset_mode=AutoresetMode.SAME_STEP, **env_kwargs
        )
        super().__init__(num_envs, self.venv.single_observation_space, self.venv.single_action_space)
        self._seed = seed
        self._actions = np.zeros((num_envs, 3))
        self._episode_returns = np.zeros(num_envs)
        self._episode_lengths = np.zeros(num_envs, dtype=np.int64)

    def reset(self) -> np.ndarray:
        obs, _ = self.venv.reset(seed=self._seed)
        self._seed += self.num_envs  # a later reset() draws fresh seeds, as DummyVecEnv does
        self._episode_returns[:] = 0.0
        self._episode_lengths[:] = 0
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float64)

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
        self._episode_returns += rewards
        self._episode_lengths += 1
        dones = terminated | truncated
        # Columns as Python lists once, not one numpy scalar per entry and env. (The info of a
        # sub-env that ended is its final step's: final_info holds the same arrays.)
        infos: list[dict[str, Any]] = list(map(_env_info, *(info[k].tolist() for k in INFO_KEYS)))
        for i in np.flatnonzero(dones).tolist():
            d = infos[i]
            d["terminal_observation"] = info["final_obs"][i]
            d["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            d["episode"] = {"r": float(self._episode_returns[i]), "l": int(self._episode_lengths[i])}
            self._episode_returns[i] = 0.0
            self._episode_lengths[i] = 0
        return obs, rewards.astype(np.float32), dones, infos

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
