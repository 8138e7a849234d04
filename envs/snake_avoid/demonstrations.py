"""Demonstrations: episodes of a policy (usually the planner) recorded as arrays, for behaviour
cloning or offline RL.

    demos = collect(Planner(), draw_set("mixed", 500, seed=7), env_kwargs={"reward_axis_weight": 0.3})
    demos.save("demos.npz"); Demonstrations.load("demos.npz")

Every step is a row: the observation the policy saw, the action it took, the reward of the env
(with `env_kwargs`' weights), and the episode it belongs to. For DAgger, `collect` can instead
record what an expert would do in the states a learner reaches:

    relabelled = collect(learner, scenarios, env_kwargs, expert=Planner(), every=2)
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from snake_avoid.baselines import NO_SWITCH
from snake_avoid.scenarios import Scenario


@dataclass
class Demonstrations:
    obs: np.ndarray  #: (steps, the env's observation length) float32
    actions: np.ndarray  #: (steps, 3) float32
    rewards: np.ndarray  #: (steps,) float64
    episode: np.ndarray  #: (steps,) int64, index into `success`
    success: np.ndarray  #: (episodes,) bool

    def __len__(self) -> int:
        return len(self.actions)

    def discounted_returns(self, gamma: float) -> np.ndarray:
        """Return-to-go of every step within its episode (no bootstrap after the last step)."""
        out = np.empty_like(self.rewards)
        running, current = 0.0, -1
        for t in range(len(self.rewards) - 1, -1, -1):
            if self.episode[t] != current:
                running, current = 0.0, self.episode[t]
            running = self.rewards[t] + gamma * running
            out[t] = running
        return out

    def successful(self) -> Demonstrations:
        """The steps of successful episodes only (episodes renumbered)."""
        keep = self.success[self.episode]
        ids = np.cumsum(self.success) - 1
        return Demonstrations(
            self.obs[keep], self.actions[keep], self.rewards[keep], ids[self.episode[keep]], self.success[self.success]
        )

    @staticmethod
    def concatenate(parts: Sequence[Demonstrations]) -> Demonstrations:
        """The parts one after another (episodes renumbered)."""
        offsets = np.cumsum([0] + [len(p.success) for p in parts[:-1]])
        return Demonstrations(
            np.concatenate([p.obs for p in parts]),
            np.concatenate([p.actions for p in parts]),
            np.concatenate([p.rewards for p in parts]),
            np.concatenate([p.episode + o for p, o in zip(parts, offsets, strict=True)]),
            np.concatenate([p.success for p in parts]),
        )

    def save(self, path: str | Path) -> None:
        np.savez_compressed(path, **{f.name: getattr(self, f.name) for f in fields(self)})

    @staticmethod
    def load(path: str | Path) -> Demonstrations:
        with np.load(path) as data:
            return Demonstrations(**{f.name: data[f.name] for f in fields(Demonstrations)})


def collect(
    policy: Any,
    scenarios: Sequence[Scenario],
    env_kwargs: dict[str, Any] | None = None,
    expert: Any = None,
    every: int = 1,
    perturb: float = 0.0,
    seed: int = 0,
    env_id: str = "SnakeAvoid-v0",
) -> Demonstrations:
    """Run `policy` (reset(env) / act(obs)) on every scenario and record its steps.

    - `perturb` > 0, DART-style noise (Laskey et al., 2017): with that probability per step a
      uniformly random action is executed instead of the policy's, which is still the one
      recorded, and the policy is reset in the state reached (a Planner replans from there). The
      demonstrations then show how the planner recovers, with the labels of plans it carried out.
      Episode i draws its noise from (seed, i).
    - With an `expert` (a Planner: `plan(env)` from any state), DAgger's relabelling (Ross et al.,
      2011): `policy` still drives, but every `every`-th step is recorded with the action the
      expert would take from that state. The rows then skip the steps in between.

    The rewards are those of the steps executed."""
    if every < 1:
        raise ValueError(f"invalid every = {every}: allowed >= 1")
    if not 0.0 <= perturb <= 1.0:
        raise ValueError(f"invalid perturb = {perturb}: allowed [0, 1]")
    env = gym.make(env_id, **(env_kwargs or {}))
    obs_rows, action_rows, rewards, episode, success = [], [], [], [], []
    for i, scenario in enumerate(scenarios):
        rng = np.random.default_rng((seed, i))
        obs, _ = env.reset(options={"scenario": scenario.to_dict()})
        policy.reset(env.unwrapped)
        for t in itertools.count():
            action = np.asarray(policy.act(obs), dtype=np.float32)
            perturbed = perturb > 0 and rng.random() < perturb
            record = t % every == 0
            if record:
                obs_rows.append(obs)
                action_rows.append(action if expert is None else expert_action(expert, env.unwrapped))
            executed = rng.uniform(-1, 1, 3).astype(np.float32) if perturbed else action
            obs, reward, terminated, truncated, info = env.step(executed)
            if record:
                rewards.append(float(reward))
                episode.append(i)
            if terminated or truncated:
                break
            if perturbed:
                policy.reset(env.unwrapped)
        success.append(bool(info["is_success"]))
    env.close()
    return Demonstrations(
        np.array(obs_rows, dtype=np.float32).reshape(-1, env.observation_space.shape[0]),  # type: ignore[index]
        np.array(action_rows, dtype=np.float32).reshape(-1, 3),
        np.array(rewards),
        np.array(episode, dtype=np.int64),
        np.array(success, dtype=bool),
    )


def expert_action(expert: Any, env: Any) -> np.ndarray:
    """The first action of the expert's plan from env's current state (no switch if it has none)."""
    plan = expert.plan(env)
    return plan[0] if len(plan) else NO_SWITCH


__all__ = ["Demonstrations", "collect", "expert_action"]
