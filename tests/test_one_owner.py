"""One owner for every fact: the core's ranges, names and constants reach Python unchanged, and
nothing falls back to a copy of its own. Each test would have caught a drift seen before (the
obstacle radius limit, the corridor width check, the hand-tuned constants' silent fallback)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from snake_avoid import InvalidParameterError, _core
from snake_avoid.baselines import HANDTUNED_FILE, HandTuned
from snake_avoid.scenarios import FAMILIES, Scenario


def scenario(**obstacle: float | str) -> dict[str, object]:
    return {"obstacles": [{"shape": "circle", "x": 0.0, "y": 8.0, "radius": 0.3, **obstacle}]}


def test_scenario_ranges_are_the_cores() -> None:
    # Python once allowed radii up to 100 m where the core stops at 50 m.
    with pytest.raises(InvalidParameterError, match=r"obstacle.radius = 60: allowed \[0.001, 50\]"):
        Scenario.from_dict(scenario(radius=60.0))
    Scenario.from_dict(scenario(radius=50.0))
    # The binding once checked only > 0 while its message said [0.2, 1000].
    with pytest.raises(InvalidParameterError, match=r"corridor_width = 0.1: allowed \[0.2, 1000\]"):
        Scenario.from_dict({**scenario(), "corridor_width": 0.1})
    with pytest.raises(InvalidParameterError, match=r"phase = 2000000: allowed \[-1000000, 1000000\]"):
        Scenario.from_dict({**scenario(), "phase": 2e6})


def test_family_names_are_the_cores() -> None:
    names, dense = _core.scenario_families()
    assert FAMILIES == tuple(names) and "dense" in FAMILIES and "count" in dense


def test_the_hand_tuned_constants_have_one_source(tmp_path: Path) -> None:
    constants = json.loads(HANDTUNED_FILE.read_text())["constants"]
    rule = HandTuned.tuned()
    assert (rule.w, rule.L, rule.trigger) == (constants["w"], constants["L"], constants["trigger"])
    with pytest.raises(FileNotFoundError, match="tune_handtuned"):
        HandTuned.tuned(tmp_path / "missing.json")
    # From another working directory the evaluation finds the installed constants and policy.
    code = (
        "from snake_avoid.evaluation import make_policy\n"
        "r = make_policy('handtuned'); p = make_policy('ppo')\n"
        "print(r.w, r.L, r.trigger, p.card.env_id)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == [str(constants["w"]), str(constants["L"]), str(constants["trigger"]), "SnakeAvoid-v0"]
