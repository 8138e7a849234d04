"""The shipped v0 policy and the rule baselines on the default evaluation set give the per-episode
records saved in `tests/fixtures/v0_default_set_episodes.json` before the code was reorganised
(binding split, one owner per fact, the policy folder read without unpickling): refactoring must
not change what SnakeAvoid-v0 does. (Records have gained fields since; the saved ones must hold.)"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import pytest

from snake_avoid.evaluation import make_policy, run_episode
from snake_avoid.scenarios import draw_set

FIXTURE = Path(__file__).parent / "fixtures" / "v0_default_set_episodes.json"


def same(a: Any, b: Any) -> bool:
    """Exact for flags and counts; floats to 1e-9 relative (the policy's matrix products may
    round differently on another CPU)."""
    if isinstance(a, float) and isinstance(b, float):
        return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)
    return bool(a == b)


@pytest.mark.parametrize("spec", ["ppo", "handtuned", "no_switch"])
def test_default_set_episodes_match_the_fixture(spec: str) -> None:
    fixture = json.loads(FIXTURE.read_text())
    drawn = fixture["set"]
    scenarios = draw_set(drawn["family"], drawn["count"], drawn["seed"])
    env = gym.make("SnakeAvoid-v0")
    policy = make_policy(spec)
    for i, (scenario, expected) in enumerate(zip(scenarios, fixture["policies"][spec], strict=True)):
        record = run_episode(env, policy, scenario, index=i).record()
        assert record.keys() >= expected.keys()
        diffs = {k: (record[k], expected[k]) for k in expected if not same(record[k], expected[k])}
        assert not diffs, f"{spec}, scenario {i}: {diffs}"
    env.close()
