"""Smoke test of the decision-cost benchmark (figures finite and positive; no timing asserted)."""

from __future__ import annotations

import json
import math
from pathlib import Path

from train import benchmark_decisions


def test_decision_benchmark_reports_every_figure(tmp_path: Path) -> None:
    out = tmp_path / "decisions.json"
    benchmark_decisions.main(["--set", "narrow_val", "--episodes", "1", "--calls", "20", "--out", str(out)])
    figures = json.loads(out.read_text())
    for key in ("planner_us_per_decision", "policy_batch1_us_per_decision", "policy_batch64_us_per_decision"):
        assert math.isfinite(figures[key]) and figures[key] > 0, key
    assert figures["planner_over_batch64"] > figures["planner_over_batch1"] > 0
