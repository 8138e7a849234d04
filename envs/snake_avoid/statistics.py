"""Statistics that settle whether one trace designer beats another (docs/model.md, "Judging one
designer against another").

- `wilson`: the 95% Wilson score interval of one success rate.
- `mcnemar_exact`: the exact McNemar test of two designers run on the same scenarios. Only the
  discordant scenarios (one succeeds, the other fails) carry information; under the null
  hypothesis each is equally likely to go either way, so the p-value is a two-sided binomial
  test with p = 1/2 on those counts.
- `iqm` and `bootstrap_interval`: the interquartile mean over training seeds and a percentile
  bootstrap interval of it, for spreads over seeds.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import numpy as np

#: The 97.5% quantile of the standard normal distribution (two-sided 95% intervals).
Z95 = 1.959963984540054


def wilson(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """95% Wilson score interval of a binomial proportion (0, 1 when n = 0)."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def mcnemar_exact(only_a: int, only_b: int) -> float:
    """Two-sided exact McNemar p-value from the discordant counts: 2 P(X <= min) for X ~
    Binomial(only_a + only_b, 1/2), capped at 1 (1 when there is no discordant scenario)."""
    if only_a < 0 or only_b < 0:
        raise ValueError(f"invalid discordant counts ({only_a}, {only_b}): allowed counts >= 0")
    n = only_a + only_b
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(min(only_a, only_b) + 1))
    return min(1.0, 2 * tail / 2**n)


@dataclass(frozen=True)
class Paired:
    """Two designers on the same scenarios: how often both, only one or neither succeeded, and
    the exact McNemar p-value of the discordant counts."""

    a: str
    b: str
    both_succeed: int
    only_a: int
    only_b: int
    both_fail: int
    mcnemar_p: float

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


def paired(a: str, successes_a: Sequence[bool], b: str, successes_b: Sequence[bool]) -> Paired:
    """The paired comparison of `a` and `b`, scenario by scenario."""
    if len(successes_a) != len(successes_b):
        raise ValueError(f"paired comparison of {a} and {b}: {len(successes_a)} against {len(successes_b)} episodes")
    pairs = list(zip(successes_a, successes_b, strict=True))
    only_a = sum(x and not y for x, y in pairs)
    only_b = sum(y and not x for x, y in pairs)
    return Paired(
        a=a,
        b=b,
        both_succeed=sum(x and y for x, y in pairs),
        only_a=only_a,
        only_b=only_b,
        both_fail=sum(not x and not y for x, y in pairs),
        mcnemar_p=mcnemar_exact(only_a, only_b),
    )


def iqm(values: Sequence[float]) -> float:
    """Interquartile mean: the mean of the middle half (the values between the 25% and 75%
    points, fractional weights at the cuts), robust to one lucky or unlucky seed."""
    x = np.sort(np.asarray(values, dtype=np.float64))
    n = len(x)
    if n == 0:
        raise ValueError("iqm of no values")
    lo, hi = 0.25 * n, 0.75 * n
    weights = np.clip(np.minimum(np.arange(1, n + 1), hi) - np.maximum(np.arange(n), lo), 0.0, 1.0)
    return float(np.dot(weights, x) / weights.sum())


def bootstrap_interval(
    values: Sequence[float], statistic: Callable[[Sequence[float]], float] = iqm, samples: int = 2000, seed: int = 0
) -> tuple[float, float]:
    """95% percentile bootstrap interval of `statistic` over resamples of `values`."""
    x = np.asarray(values, dtype=np.float64)
    rng = np.random.default_rng(seed)
    stats = [statistic(x[rng.integers(0, len(x), len(x))].tolist()) for _ in range(samples)]
    lo, hi = np.quantile(stats, [0.025, 0.975])
    return float(lo), float(hi)


__all__ = ["Paired", "bootstrap_interval", "iqm", "mcnemar_exact", "paired", "wilson"]
