"""train.ab_batch: its interval of the median, its alternation of the builds, and one measurement
of each kind in a subprocess (tiny sizes: a smoke run, not a measurement)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from train import ab_batch

ROOT = Path(__file__).resolve().parents[1]


def test_order_interval_is_the_binomial_one() -> None:
    xs = [float(i) for i in range(1, 21)]
    # n = 20: the 6th and 15th order statistics, coverage 1 - 2 P(Bin(20, 1/2) <= 5).
    lo, hi, coverage = ab_batch.order_interval(xs[::-1])
    assert (lo, hi) == (6.0, 15.0) and coverage == pytest.approx(0.9586, abs=1e-4)
    # n = 5 has no 95% interval: [min, max] with 1 - 2 / 32; n = 10: the 2nd and 9th.
    assert ab_batch.order_interval(xs[:5]) == (1.0, 5.0, pytest.approx(0.9375))
    assert ab_batch.order_interval(xs[:10])[:2] == (2.0, 9.0)


def test_ab_alternates_the_builds_and_writes_the_ratios(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[tuple[str, str]] = []
    cores = {}
    for name, marker in (("a", b"rayon-core"), ("b", b"snake-batch-")):
        cores[name] = tmp_path / name / "_core.so"
        cores[name].parent.mkdir()
        cores[name].write_bytes(marker)

    def child(python: Path, part: str, args: ab_batch.Args) -> dict[str, Any]:
        name = python.name
        calls.append((part, name))
        info = {"python": str(python), "prefix": str(tmp_path / name), "snake_avoid": str(cores[name])}
        value = 2.0 if name == "b" else 1.0
        metrics = {m: value for m in ab_batch.METRICS[part]}
        return {"build": {**info, "core": str(cores[name])}, **metrics}

    monkeypatch.setattr(ab_batch, "run_child", child)
    out = tmp_path / "ab.json"
    ab_batch.main(["--a", str(tmp_path / "a"), "--b", str(tmp_path / "b"), "--pairs", "3", "--out", str(out)])
    order = [name for part, name in calls if part == "vector"]
    assert order == ["a", "b", "b", "a", "a", "b"]
    record = json.loads(out.read_text())
    assert {k: v["batch_threads"] for k, v in record["builds"].items()} == {"a": "rayon", "b": "workers"}
    for key in ("vector.median_step_us", "ppo.env_share", "ppo.env_us_per_timestep"):
        assert record["results"][key]["ratios_b_over_a"] == [2.0, 2.0, 2.0]
        assert record["results"][key]["median_ratio"] == 2.0


@pytest.mark.parametrize("part", ["vector", "ppo"])
def test_a_measurement_runs_in_a_subprocess(part: str) -> None:
    cmd = [sys.executable, "-m", "train.ab_batch", "--measure", part, "--warmup", "2", "--steps", "5"]
    done = subprocess.run(cmd + ["--ppo-steps", "64"], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    (line,) = [x for x in done.stdout.splitlines() if x.startswith(ab_batch.RESULT)]
    result = json.loads(line[len(ab_batch.RESULT) :])
    assert Path(result["build"]["core"]).is_file()
    for metric in ab_batch.METRICS[part]:
        assert result[metric] > 0
    if part == "ppo":
        assert 0 < result["env_share"] < 1
