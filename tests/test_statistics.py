"""The statistics of the evaluation against closed forms and published values."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from snake_avoid.statistics import bootstrap_interval, iqm, mcnemar_exact, paired, wilson


def test_wilson_matches_the_published_intervals() -> None:
    # 95% against 97% on 200 and 1,000 scenarios (docs/model.md section 8).
    assert wilson(190, 200) == pytest.approx((0.910, 0.973), abs=6e-4)  # published to three decimals
    assert wilson(194, 200) == pytest.approx((0.936, 0.986), abs=6e-4)  # published to three decimals
    assert wilson(950, 1000) == pytest.approx((0.935, 0.962), abs=6e-4)  # published to three decimals
    assert wilson(970, 1000) == pytest.approx((0.958, 0.979), abs=6e-4)  # published to three decimals
    assert wilson(0, 0) == (0.0, 1.0)


def test_mcnemar_exact_is_a_binomial_test_on_the_discordant_counts() -> None:
    # 9 against 24 discordant scenarios: p = 0.014 (the example).
    assert mcnemar_exact(9, 24) == pytest.approx(0.0135, abs=1e-4)
    assert mcnemar_exact(24, 9) == mcnemar_exact(9, 24)
    assert mcnemar_exact(0, 0) == 1.0
    assert mcnemar_exact(5, 5) == 1.0
    # All of 6 discordant one way: 2 / 2^6.
    assert mcnemar_exact(0, 6) == pytest.approx(2 / 64)
    with pytest.raises(ValueError, match="discordant"):
        mcnemar_exact(-1, 3)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.integers(0, 60), st.integers(0, 60))
def test_mcnemar_p_is_a_probability_and_shrinks_with_imbalance(a: int, b: int) -> None:
    p = mcnemar_exact(a, b)
    assert 0.0 < p <= 1.0
    if a < b:
        assert mcnemar_exact(a, b + 1) <= p


def test_paired_counts_every_scenario_once() -> None:
    a = [True, True, False, False, True]
    b = [True, False, True, False, False]
    r = paired("a", a, "b", b)
    assert (r.both_succeed, r.only_a, r.only_b, r.both_fail) == (1, 2, 1, 1)
    assert r.mcnemar_p == pytest.approx(mcnemar_exact(2, 1))
    with pytest.raises(ValueError, match="2 against 3"):
        paired("a", [True, False], "b", [True, False, True])


def test_iqm_is_the_mean_of_the_middle_half() -> None:
    assert iqm([1, 2, 3, 4]) == 2.5
    assert iqm([0, 1, 2, 3, 1000]) == pytest.approx((0.75 * 1 + 2 + 0.75 * 3) / 2.5)
    assert iqm([7.0]) == 7.0
    lo, hi = bootstrap_interval([0.9, 0.92, 0.91, 0.95, 0.93])
    assert 0.9 <= lo <= hi <= 0.95 and not math.isnan(lo)
