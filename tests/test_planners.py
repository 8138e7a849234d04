"""The search baselines: the greedy Planner and the BeamPlanner built on its search."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from snake_avoid import _core
from snake_avoid.baselines import BeamBudget, BeamPlanner, Planner, PlannerBudget, make
from snake_avoid.sets import build

SMALL = {"random": 24, "refine": 16, "keep": 4}


@pytest.fixture(scope="module")
def dense_env() -> gym.Env:
    return gym.make("SnakeAvoid-v1")


def test_a_beam_of_one_is_the_greedy_planner(dense_env: gym.Env) -> None:
    for scenario in build("dense_val")[:3]:
        dense_env.reset(options={"scenario": scenario.to_dict()})
        greedy = Planner(PlannerBudget(**SMALL)).plan(dense_env.unwrapped)
        beam = BeamPlanner(BeamBudget(**SMALL, beam=1, branch=1)).plan(dense_env.unwrapped)
        assert greedy.shape == beam.shape and np.array_equal(greedy, beam)


def test_the_beam_plan_is_deterministic_and_a_valid_action_sequence(dense_env: gym.Env) -> None:
    scenario = next(s for s in build("dense_val") if len(s.obstacles) >= 3)
    dense_env.reset(options={"scenario": scenario.to_dict()})
    plans = [BeamPlanner(BeamBudget(**SMALL)).plan(dense_env.unwrapped) for _ in range(2)]
    assert np.array_equal(plans[0], plans[1])
    assert plans[0].shape[1] == 3 and np.all(np.abs(plans[0]) <= 1)


def test_baselines_by_name() -> None:
    assert isinstance(make("beam"), BeamPlanner) and make("beam").name == "beam"
    assert type(make("planner")) is Planner
    with pytest.raises(_core.InvalidParameterError, match="allowed no_switch, handtuned, planner, beam"):
        make("astar")


def test_the_beam_passes_a_dense_scene_where_the_greedy_planner_hits_an_obstacle(dense_env: gym.Env) -> None:
    from snake_avoid.evaluation import run_episode

    scenario = build("dense_val")[3]  # six obstacles; found by running both on dense_val[:40]
    greedy, beam = (run_episode(dense_env, p, scenario, index=3) for p in (Planner(), BeamPlanner()))
    assert not greedy.success and greedy.failure == "contact"
    assert beam.success
