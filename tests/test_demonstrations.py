"""Demonstrations of the planner and their behaviour cloning into a PPO model (train/bc.py)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from snake_avoid import OBS_DIM
from snake_avoid.baselines import NO_SWITCH, NoSwitch, Planner, PlannerBudget
from snake_avoid.demonstrations import Demonstrations, collect, expert_action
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


def test_relabelling_records_the_experts_action_in_the_learners_states() -> None:
    scenarios = draw_set("slalom", 2, 8)
    driven = collect(NoSwitch(), scenarios)  # every step of the learner's own episodes
    relabelled = collect(NoSwitch(), scenarios, expert=Planner(SMALL), every=3)
    assert list(relabelled.success) == list(driven.success)
    env = gym.make("SnakeAvoid-v0")
    for i, scenario in enumerate(scenarios):
        steps = np.flatnonzero(driven.episode == i)
        rows = np.flatnonzero(relabelled.episode == i)
        assert len(rows) == -(-len(steps) // 3)
        np.testing.assert_array_equal(relabelled.obs[rows], driven.obs[steps[::3]])
        np.testing.assert_array_equal(relabelled.rewards[rows], driven.rewards[steps[::3]])
        # The label of step 3 is what the planner would do after three steps of the nominal gait.
        env.reset(options={"scenario": scenario.to_dict()})
        for _ in range(3):
            env.step(NO_SWITCH)
        np.testing.assert_array_equal(relabelled.actions[rows[1]], expert_action(Planner(SMALL), env.unwrapped))
    assert (relabelled.actions[:, 2] > 0).any()  # the planner switches somewhere
    with pytest.raises(ValueError, match="every"):
        collect(NoSwitch(), scenarios, expert=Planner(SMALL), every=0)


def test_perturbed_demonstrations_show_the_planner_recovering() -> None:
    scenarios = draw_set("mixed", 6, 44)
    clean = collect(Planner(SMALL), scenarios)
    noisy = collect(Planner(SMALL), scenarios, perturb=0.2, seed=3)
    again = collect(Planner(SMALL), scenarios, perturb=0.2, seed=3)
    for name in ("obs", "actions", "rewards", "episode", "success"):
        np.testing.assert_array_equal(getattr(noisy, name), getattr(again, name))
    # Random actions moved the episodes off the planner's own path, and it still passes most.
    assert not np.array_equal(noisy.obs[: len(clean)], clean.obs[: len(noisy)])
    assert noisy.success.mean() >= 0.5
    with pytest.raises(ValueError, match="perturb"):
        collect(Planner(SMALL), scenarios, perturb=1.5)


def test_planner_replans_from_the_middle_of_its_own_episode(demos: Demonstrations) -> None:
    """Half-way through a demonstration that passed, a fresh plan from that state passes too, and
    leaves out the obstacles the tail has passed."""
    env = gym.make("SnakeAvoid-v0", reward_axis_weight=0.45)
    i = int(np.flatnonzero(demos.success)[0])
    scenario = draw_set("mixed", 4, 31)[i]
    rows = np.flatnonzero(demos.episode == i)
    env.reset(options={"scenario": scenario.to_dict()})
    for t in rows[: len(rows) // 2]:
        env.step(demos.actions[t])
    plan = Planner(SMALL).plan(env.unwrapped)
    for a in plan:
        _, _, terminated, truncated, info = env.step(a)
        if terminated or truncated:
            break
    assert info["is_success"]


def test_planner_returns_to_the_nominal_gait_once_every_obstacle_is_passed(pass_scenario: dict) -> None:
    env = gym.make("SnakeAvoid-v0")
    env.reset(options={"scenario": pass_scenario})
    flat = env.unwrapped.encode_action(0.5, 2.5, 1e-6)
    _, _, terminated, _, info = env.step(flat)
    while not terminated:
        _, _, terminated, _, info = env.step(NO_SWITCH)
    assert info["is_success"] and env.unwrapped.core.gait[0] == pytest.approx(0.5)
    cfg = env.unwrapped._config
    np.testing.assert_array_equal(
        Planner(SMALL).plan(env.unwrapped), [env.unwrapped.encode_action(cfg["nominal_w"], cfg["nominal_L"], 1e-6)]
    )


def test_discounted_returns_restart_at_every_episode() -> None:
    d = Demonstrations(
        np.zeros((5, OBS_DIM), np.float32),
        np.zeros((5, 3), np.float32),
        np.array([1.0, 2.0, 3.0, 4.0, 5.0]),
        np.array([0, 0, 0, 1, 1]),
        np.array([True, False]),
    )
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

    actions = np.array(
        [[0.3, -0.2, 0.5], [0.0, 0.0, -1.0], [0.0, 0.0, -1.0], [0.0, 0.0, -1.0], [0.1, 0.1, 1e-6]], np.float32
    )
    targets, weights = action_targets(actions, balance=1.0)
    assert list(targets[:, 2]) == pytest.approx([0.5, -1, -1, -1, MIN_SWITCH_TARGET])
    assert list(weights[:, 0]) == [1, 0, 0, 0, 1]
    assert list(weights[:, 2]) == [1.5, 1, 1, 1, 1.5]  # 3 steps without a switch / 2 with
    assert action_targets(actions, balance=0.0)[1][:, 2].tolist() == [1, 1, 1, 1, 1]


def fresh_model() -> Any:
    """An untrained PPO model on 2 native envs of one family, with the default hyperparameters."""
    import torch

    from train import ppo

    torch.manual_seed(0)
    args = ppo.parse_args(["--n-envs", "2"])
    params = ppo.load_hyperparams(args)
    params["training_families"] = None
    return ppo.build_model(args, params)


def test_cloning_fits_the_demonstrated_actions_and_returns(demos: Demonstrations) -> None:
    from train import bc

    model = fresh_model()
    config = bc.CloneConfig(epochs=60, batch_size=64, log_std=-1.3)
    untrained = bc.clone(model, demos, bc.CloneConfig(epochs=0))
    fitted = bc.clone(model, demos, config)
    assert fitted["action_mse"] < 0.5 * untrained["action_mse"]
    assert fitted["value_mse"] < 0.5 * untrained["value_mse"]
    assert fitted["switch_decision_agreement"] > 0.9
    assert float(model.policy.log_std.detach().mean()) == pytest.approx(-1.3)
    venv = model.get_vec_normalize_env()
    np.testing.assert_allclose(venv.obs_rms.mean, demos.obs.mean(axis=0), rtol=1e-6, atol=1e-6)


def test_cloning_with_relabelled_states_fits_their_actions_but_not_their_returns(demos: Demonstrations) -> None:
    import torch

    from train import bc

    model = fresh_model()
    # States the demonstrations never show, labelled "switch to the flattest gait now": the clone
    # must follow the labels, and its value fit must be over the demonstrations' returns alone.
    rng = np.random.default_rng(0)
    extra = Demonstrations(
        demos.obs[:40] + rng.normal(0, 3, (40, OBS_DIM)).astype(np.float32),
        np.tile(np.float32([-1.0, -1.0, 0.8]), (40, 1)),
        np.zeros(40),
        np.zeros(40, np.int64),
        np.array([True]),
    )
    fitted = bc.clone(model, demos, bc.CloneConfig(epochs=60, batch_size=64), relabelled=extra)
    venv = model.get_vec_normalize_env()
    with torch.no_grad():
        values = model.policy.predict_values(torch.as_tensor(venv.normalize_obs(demos.obs))).squeeze(-1).numpy()
    returns = demos.discounted_returns(model.gamma)
    assert fitted["value_mse"] == pytest.approx(np.mean((values - returns) ** 2), rel=1e-4)
    action, _ = model.predict(venv.normalize_obs(extra.obs), deterministic=True)
    assert np.mean(action[:, 2] > 0) > 0.9 and np.mean(action[:, 0] < -0.5) > 0.9
    both = np.concatenate([demos.obs, extra.obs])
    np.testing.assert_allclose(venv.obs_rms.mean, both.mean(axis=0), rtol=1e-5, atol=1e-5)


def test_concatenated_demonstrations_renumber_the_episodes(demos: Demonstrations) -> None:
    both = Demonstrations.concatenate([demos, demos])
    assert len(both) == 2 * len(demos) and len(both.success) == 2 * len(demos.success)
    np.testing.assert_array_equal(both.episode[len(demos) :], demos.episode + len(demos.success))
