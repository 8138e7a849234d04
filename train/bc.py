"""Behaviour cloning of planner demonstrations into an SB3 PPO model, before PPO fine-tunes it.

The planner (snake_avoid.baselines.Planner) searches every scenario with the simulator; its
actions are a good starting policy that PPO alone takes millions of steps to approach. Cloning
sets three things of the model, in place:
- the observation normalisation (VecNormalize's running mean and variance) to the demonstrations';
- the policy's action mean, by regression on the demonstrated actions (the amplitude and length
  only where the planner switched: elsewhere they have no effect);
- the value function, by regression on the demonstrations' discounted returns, so that the
  first PPO updates see meaningful advantages.

DAgger (Ross, Gordon and Bagnell, 2011) then repeats: the clone drives fresh training episodes,
the planner labels the states it reaches with what it would do from there, and the clone is fit
again on the demonstrations and every relabelled state so far (`train.ppo`'s `pretrain.dagger`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from snake_avoid.demonstrations import Demonstrations

#: Demonstrated switch fractions are raised to at least this for cloning: the timing's sign is the
#: switch decision, and a regression target just above 0 (the planner's "return to nominal now")
#: would be flipped by any error. 0.15 of an interval is ~7 cm of trace.
MIN_SWITCH_TARGET = 0.15


@dataclass
class CloneConfig:
    epochs: int = 40
    batch_size: int = 256
    learning_rate: float = 1e-3
    log_std: float = -1.0  # exploration noise PPO starts from (the clone's mean is already good)
    balance: float = 1.0  # class balance of the switch decision (0: none, 1: full)


def action_targets(actions: np.ndarray, balance: float) -> tuple[np.ndarray, np.ndarray]:
    """Regression targets and per-entry weights of demonstrated actions. Switches are rare (~5%
    of the steps); the timing entry of a switch step weighs (steps without / steps with a switch)
    ** `balance` so that the clone does not learn to never switch."""
    switch = actions[:, 2] > 0
    targets = actions.astype(np.float32).copy()
    targets[switch, 2] = np.maximum(targets[switch, 2], MIN_SWITCH_TARGET)
    targets[~switch, 2] = -1.0
    weights = np.ones_like(targets)
    weights[~switch, :2] = 0.0
    weights[switch, 2] = (np.count_nonzero(~switch) / max(np.count_nonzero(switch), 1)) ** balance
    return targets, weights


def clone(
    model: Any, demos: Demonstrations, config: CloneConfig, seed: int = 0, relabelled: Demonstrations | None = None
) -> dict[str, float]:
    """Fit `model` (PPO on a VecNormalize env) to `demos`, and to DAgger's `relabelled` states
    if given (their actions only: their returns are the learner's, not the expert's); returns
    the final losses. The fit starts from the model's current weights."""
    import torch

    obs_np, actions = demos.obs, demos.actions
    has_return = np.ones(len(demos), dtype=bool)
    returns_np = demos.discounted_returns(model.gamma).astype(np.float32)
    if relabelled is not None and len(relabelled):
        obs_np = np.concatenate([obs_np, relabelled.obs])
        actions = np.concatenate([actions, relabelled.actions])
        has_return = np.concatenate([has_return, np.zeros(len(relabelled), dtype=bool)])
        returns_np = np.concatenate([returns_np, np.zeros(len(relabelled), dtype=np.float32)])
    venv = model.get_vec_normalize_env()
    if venv is not None and venv.norm_obs:
        venv.obs_rms.mean = obs_np.mean(axis=0).astype(np.float64)
        venv.obs_rms.var = obs_np.var(axis=0).astype(np.float64)
        venv.obs_rms.count = float(len(obs_np))
        obs_np = venv.normalize_obs(obs_np)
    targets, weights = action_targets(actions, config.balance)
    policy = model.policy
    policy.set_training_mode(True)
    tensors = [
        torch.as_tensor(a, device=policy.device)
        for a in (obs_np.astype(np.float32), targets, weights, returns_np, has_return)
    ]
    optimizer = torch.optim.Adam(policy.parameters(), lr=config.learning_rate)
    generator = torch.Generator().manual_seed(seed)
    n = len(obs_np)

    def losses(o: Any, t: Any, w: Any, r: Any, m: Any) -> tuple[Any, Any, Any]:
        """(weighted action MSE, value MSE over the rows with a return, the action means)."""
        mean = policy.get_distribution(o).distribution.mean
        value_error = (policy.predict_values(o).squeeze(-1)[m] - r[m]) ** 2
        return (w * (mean - t) ** 2).sum() / w.sum(), value_error.mean() if m.any() else value_error.sum(), mean

    for _ in range(config.epochs):
        for idx in torch.randperm(n, generator=generator).split(config.batch_size):
            action_loss, value_loss, _ = losses(*(x[idx] for x in tensors))
            optimizer.zero_grad()
            (action_loss + 0.5 * value_loss).backward()
            optimizer.step()
    with torch.no_grad():
        policy.log_std.fill_(config.log_std)
        action_loss, value_loss, mean = losses(*tensors)
        agreement = ((mean[:, 2] > 0) == (tensors[1][:, 2] > 0)).float().mean()
    policy.set_training_mode(False)
    return {
        "action_mse": float(action_loss),
        "value_mse": float(value_loss),
        "switch_decision_agreement": float(agreement),
    }
