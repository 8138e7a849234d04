"""The paper's switching argument (snake_avoid.paper): the naive switch (Fig. 7), Case 1 (angle
continuous, slope reversed, Fig. 8) and Case 2 (eq. 12, Figs. 8-9), as measured by the head's
deviation from the post-switch trace and by the joint torques across the switch."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from snake_avoid import InfeasibleSwitchError, InvalidParameterError, Simulator, paper


@pytest.fixture(scope="module")
def runs() -> dict[str, paper.SwitchRun]:
    # 6 s after the switch hold every rule's torque peak (Case 2's comes 1.7 s after it) and the
    # deviations' order (the naive offset is 0.28 m by then).
    return {rule: paper.switch_run(rule, after=6.0) for rule in paper.RULES}


def test_every_rule_switches_at_the_same_point(runs: dict[str, paper.SwitchRun]) -> None:
    for run in runs.values():
        assert run.t_switch == pytest.approx(paper.ETA_SWITCH / 0.5, abs=0.01)
        assert run.sim.segments[-1]["eta_start"] == pytest.approx(paper.ETA_SWITCH, abs=1e-9)
    before = {round(run.peak_before(), 12) for run in runs.values()}
    assert len(before) == 1, "the runs are the same until the switch"


def test_case_1_has_the_torque_peak_the_paper_warns_of_and_case_2_none(runs: dict[str, paper.SwitchRun]) -> None:
    """Paper Fig. 8: Case 1's corner "causes rapid variations of input torques"; Case 2 does not.
    Measured: Case 1 peaks at ~1.8x the steady peak before the switch, Case 2 stays below it
    (its torque still steps, by ~0.3 N m, since the slope's magnitude changes), and the naive
    jump of the angle is worst of all."""
    peak = {rule: run.peak_after() for rule, run in runs.items()}
    jump = {rule: run.jump() for rule, run in runs.items()}
    steady = runs["continuous"].peak_before()
    assert peak["naive"] > 2.0 * peak["slope_reversed"] > 2.0 * 1.5 * steady
    assert peak["slope_reversed"] > 1.5 * peak["continuous"]
    assert peak["continuous"] <= steady
    assert jump["naive"] > 2.0 * jump["slope_reversed"] > 2.0 * 3.0 * jump["continuous"]


def test_the_head_follows_the_case_2_trace_best(runs: dict[str, paper.SwitchRun]) -> None:
    deviation = {rule: run.deviation for rule, run in runs.items()}
    assert deviation["naive"] > 0.2
    assert deviation["naive"] > 3.0 * deviation["slope_reversed"] > 3.0 * 2.0 * deviation["continuous"]
    assert deviation["continuous"] < 0.02


@pytest.mark.parametrize("eta_sw", [3.0, 6.0, 8.7])
def test_slope_reversed_keeps_the_angle_and_flips_the_slope(eta_sw: float) -> None:
    slopes = {}
    for rule in ("continuous", "slope_reversed"):
        sim = Simulator(w=math.pi / 4, L=2.5)
        old = sim.theta_d(eta_sw)
        assert sim.switch(math.pi / 4, 1.5, at_eta=eta_sw, rule=rule, infeasible="raise") == eta_sw
        sim.run(eta_sw / 0.5 + 0.1)
        new = sim.theta_d(eta_sw)
        assert new[0] == pytest.approx(old[0], abs=1e-12)
        slopes[rule] = (old[1], new[1])
    assert slopes["continuous"][0] * slopes["continuous"][1] > 0
    assert slopes["slope_reversed"][0] * slopes["slope_reversed"][1] < 0


def test_slope_reversed_is_refused_or_deferred_where_infeasible() -> None:
    crest = 2.5  # theta_d = pi/4 > 0.3 there
    with pytest.raises(InfeasibleSwitchError):
        Simulator().switch(0.3, 2.0, at_eta=crest, rule="slope_reversed", infeasible="raise")
    assert Simulator().switch(0.3, 2.0, at_eta=crest, rule="slope_reversed") > crest
    with pytest.raises(InvalidParameterError, match="'continuous', 'slope_reversed' or 'naive'"):
        Simulator().switch(0.3, 2.0, rule="case1")


def test_paper_writes_its_figures_and_results(tmp_path: Path) -> None:
    paper.main(["--out", str(tmp_path)])
    for name in ("fig6.png", "switch.png", "torque.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    results = json.loads((tmp_path / "results.json").read_text())
    assert set(results["switch"]) == set(paper.RULES)
    for summary in results["switch"].values():
        assert summary["peak_torque_after"] > 0 and summary["peak_torque_before"] > 0
