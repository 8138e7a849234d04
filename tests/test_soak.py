"""Smoke test of the soak benchmark (train/soak.py): a few seconds of it run and report; the
figures are not checked (a benchmark, run for minutes to hours by hand)."""

from __future__ import annotations

import json
from pathlib import Path

from train import soak


def test_the_soak_benchmark_runs_every_part_and_reports_memory(tmp_path: Path) -> None:
    out = tmp_path / "soak.json"
    assert (
        soak.main(["--seconds", "3", "--every", "1", "--vector-envs", "2", "--vector-steps", "5", "--out", str(out)])
        == 0
    )
    lines = json.loads(out.read_text())["lines"]
    assert len(lines) >= 3 and lines[-1]["elapsed"] >= 3.0
    last = lines[-1]
    assert last["rounds"] >= 1 and last["steps"] > 0 and last["vector_steps"] > 0 and last["renders"] > 0
    assert last["makes"] == 2 * last["rounds"] and last["refusals"] == 3 * last["rounds"]
    assert all(line["rss_mib"] > 0 for line in lines)
