"""Demonstrations of the planner and their behaviour cloning into a PPO model (train/bc.py)."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from snake_avoid import OBS_DIM
from snake_avoid.baselines import Planner, PlannerBudget
from snake_avoid.demonstrations import Demonstrations, collect
from snake_avoid.scenarios import draw_set

SMALL = PlannerBudget(random=32, refine=16, keep=4)


@pytest.fixture(scope="module")
def demos() -> Demonstrations:
    return collect(Planner(SMALL), draw_set("mixed", 4, 31), {"reward_axis_weight": 0.45})


def test_demonstrations_replay_to_the_recorded_observations(demos: Demonstrations) -> None:
    assert demos.obs.shape == (len(demos), OBS_DIM) and demos.actions.shape == (len(demos), 3)
    assert list(np.unique(demos.episode)) == [0, 1, 2, 3] and demos.success.shape == (4,)
    env = gym.make("SnakeAvoid-v0", reward_axis_weight=0.45)
    for i, scenario in enumerate(draw_set("mixed", 4, 31)):
        rows = np.flatnonzero(demos.episode == i)
        obs, _ = env.reset(options={"scenario": scenario.to_dict()})
        for t in rows:
            np.testing.assert_array_equal(obs, demos.obs[t])
            obs, reward, terminated, truncated, info = env.step(demos.actions[t])
            assert reward == demos.rewards[t]
        assert terminated or truncated
        assert bool(info["is_success"]) == demos.success[i]


def test_discounted_returns_restart_at_every_episode() -> None:
    d = Demonstrations(np.zeros((5, OBS_DIM), np.float32), np.zeros((5, 3), np.float32),
                       np.array([1.0, 2.0, 3.0, 4.0, 5.0]), np.array([0, 0, 0, 1, 1]), np.array([True, False]))
    np.testing.assert_allclose(d.discounted_returns(0.5), [1 + 0.5 * 2 + 0.25 * 3, 2 + 0.5 * 3, 3, 4 + 0.5 * 5, 5])
    kept = d.successful()
    assert len(kept) == 3 and list(kept.episode) == [0, 0, 0] and list(kept.success) == [True]


def test_demonstrations_round_trip_through_a_file(demos: Demonstrations, tmp_path: Path) -> None:
    demos.save(tmp_path / "d.npz")
    back = Demonstrations.load(tmp_path / "d.npz")
    for name in ("obs", "actions", "rewards", "episode", "success"):
        np.testing.assert_array_equal(getattr(back, name), getattr(demos, name))


def test_action_targets_mask_unused_entries_and_balance_switches() -> None:
    from train.bc import MIN_SWITCH_TARGET, action_targets

    actions = np.array([[0.3, -0.2, 0.5], [0.0, 0.0, -1.0], [0.0, 0.0, -1.0], [0.0, 0.0, -1.0], [0.1, 0.1, 1e-6]], np.float32)
    targets, weights = action_targets(actions, balance=1.0)
    assert list(targets[:, 2]) == pytest.approx([0.5, -1, -1, -1, MIN_SWITCH_TARGET])
    assert list(weights[:, 0]) == [1, 0, 0, 0, 1]
    assert list(weights[:, 2]) == [1.5, 1, 1, 1, 1.5]  # 3 steps without a switch / 2 with
    assert action_targets(actions, balance=0.0)[1][:, 2].tolist() == [1, 1, 1, 1, 1]


def test_cloning_fits_the_demonstrated_actions_and_returns(demos: Demonstrations) -> None:
    import torch

    from train import bc, ppo

    torch.manual_seed(0)
    args = ppo.parse_args(["--n-envs", "2"])
    params = ppo.load_hyperparams(args)
    params["training_families"] = None
    model = ppo.build_model(args, params)
    config = bc.CloneConfig(epochs=60, batch_size=64, log_std=-1.3)
    untrained = bc.clone(model, demos, bc.CloneConfig(epochs=0))
    fitted = bc.clone(model, demos, config)
    assert fitted["action_mse"] < 0.5 * untrained["action_mse"]
    assert fitted["value_mse"] < 0.5 * untrained["value_mse"]
    assert fitted["switch_decision_agreement"] > 0.9
    assert float(model.policy.log_std.detach().mean()) == pytest.approx(-1.3)
    venv = model.get_vec_normalize_env()
    np.testing.assert_allclose(venv.obs_rms.mean, demos.obs.mean(axis=0), rtol=1e-6, atol=1e-6)
