"""Frozen scenario sets: the ground that trace designers are compared on.

A set is frozen as (family, family parameters, seed, count) plus the sha256 of the JSON of the
scenarios it generates (`scenarios_json`), so anyone can rebuild it bit for bit and check that
it is the same set (a test does, for every set here). Test sets are for reporting only: nothing
is tuned or selected on them. Validation sets, drawn with other seeds from the same families,
are where policies and hyperparameters are chosen. Seeds of training (1-16 and their resets),
demonstrations (777000+), periodic evaluation (10000+) and tuning (123) are never used here.

    from snake_avoid.sets import SETS, build
    scenarios = build("dense")          # 1,000 scenarios of the default dense family
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

from snake_avoid._core import InvalidParameterError
from snake_avoid.scenarios import Scenario, draw_set

Role = Literal["test", "validation"]


@dataclass(frozen=True)
class FrozenSet:
    """One frozen set: `count` scenarios of `family` (with `kwargs`) from a generator seeded
    with `seed`, whose JSON has the digest `sha256`."""

    name: str
    role: Role
    family: str
    seed: int
    count: int
    sha256: str
    kwargs: dict[str, Any] = field(default_factory=dict)
    description: str = ""

    def spec(self) -> dict[str, Any]:
        """What report.json records of the set."""
        return {
            "name": self.name,
            "role": self.role,
            "family": self.family,
            "kwargs": self.kwargs,
            "seed": self.seed,
            "count": self.count,
            "sha256": self.sha256,
        }


def scenarios_json(scenarios: Sequence[Scenario]) -> str:
    """The canonical JSON of a scenario list (the digest is of this text)."""
    return json.dumps([s.to_dict() for s in scenarios], sort_keys=True, separators=(",", ":"))


def digest(scenarios: Sequence[Scenario]) -> str:
    return hashlib.sha256(scenarios_json(scenarios).encode()).hexdigest()


#: The harder kinds of scene, as parameters of the dense family.
DENSE_SLALOM = {"count": [4, 6], "spacing": [3.0, 4.5], "corridor_probability": 0.0}
CORRIDOR_MULTI = {"count": [2, 4], "spacing": [3.5, 7.0], "corridor_probability": 1.0}
LARGE = {"count": [1, 3], "corridor_probability": 0.0, "rect_probability": 1.0, "rect_width": [1.0, 1.6]}
NARROW = {"count": [1, 2], "corridor_probability": 1.0, "corridor_width": [2.8, 3.4]}

_KINDS: list[tuple[str, str, dict[str, Any], str]] = [
    ("mixed", "mixed", {}, "SnakeAvoid-v0's default family: one open, corridor or slalom scene"),
    ("dense", "dense", {}, "SnakeAvoid-v1's default family: 1-8 obstacles, with or without walls"),
    ("dense_slalom", "dense", DENSE_SLALOM, "4-6 obstacles 3-4.5 m apart in an open field"),
    ("corridor_multi", "dense", CORRIDOR_MULTI, "2-4 obstacles 3.5-7 m apart inside a corridor"),
    ("large", "dense", LARGE, "1-3 rectangles 1.0-1.6 m wide in an open field"),
    ("narrow", "dense", NARROW, "1-2 obstacles in a corridor 2.8-3.4 m wide"),
]

#: sha256 of each set's JSON, recorded when the set was frozen (2026-12-22).
_DIGESTS: dict[str, str] = {
    "mixed": "3f0996948b865a05517e5d1d367d65cf4befbc7d386d264eb812dddffa75763e",
    "mixed_val": "a38fe5578db4d2d863d6bef1c1156cdcb6a0b141fd28c2ce66b04779814ba976",
    "dense": "f149d781852288936706c7b1c6f0ad5188a32dfbee4bc7bebee117c44507c896",
    "dense_val": "f60a7de8f7aa234862ee39c1c206f0625c32d2516eb76783bdc417a8876da83b",
    "dense_slalom": "9d271eb7561885e1d1f4c3f32ab02e17affc4c3d4d13bc4e81355336dbc1e237",
    "dense_slalom_val": "119439d133b59dbad5cf9a052f7a181e6382c3cacec7a5fd5267ef1462f8b2c3",
    "corridor_multi": "6d0464f7d0c9097cdce3e95e4e7dc1c4cd100978447f3a8acc3d362a71f11e39",
    "corridor_multi_val": "63cb7954fa93f8bed733a5c357392f59302faa342f9fd7a356c5eb21d015e0e5",
    "large": "7c630ee6d34b773085bff15858c2fc35704d28674d5b4ebc5844547eb90e108f",
    "large_val": "fe5cdc79a1852136f6e03410bdda1061fd8629bc5880cfefd0c3719aef3962ec",
    "narrow": "ce0d6e66a2c14ed6d34fe2dea0dd507a05e8c34fff287fdfdd4b3aa8e75bed72",
    "narrow_val": "37c36aeff46b56b65a02b79a8be880e0feeb49bd531a401b0db932b9fc6e16e3",
    "main": "34bf3e6dd41a6bc1762939adad2611c51a0aeea841de09939bb47281a4c82872",
}

TEST_SEED_BASE, VALIDATION_SEED_BASE = 2026122210, 2026122220
TEST_COUNT, VALIDATION_COUNT = 1000, 300


def _frozen() -> dict[str, FrozenSet]:
    sets: dict[str, FrozenSet] = {}
    for i, (kind, family, kwargs, description) in enumerate(_KINDS):
        roles: tuple[tuple[Role, int, int, str], ...] = (
            ("test", TEST_SEED_BASE, TEST_COUNT, ""),
            ("validation", VALIDATION_SEED_BASE, VALIDATION_COUNT, "_val"),
        )
        for role, base, count, suffix in roles:
            name = kind + suffix
            sets[name] = FrozenSet(
                name,
                role,
                family,
                base + i,
                count,
                _DIGESTS.get(name, ""),
                dict(kwargs),
                description,
            )
    return sets


#: The main job's set (`python -m train.main`): 200 scenarios of SnakeAvoid-v0's default family.
MAIN = FrozenSet(
    "main", "test", "mixed", 2026122230, 200, _DIGESTS["main"], {}, "the main job's 200 scenarios of the mixed family"
)

#: Every frozen set by name: the test sets by kind (`dense`, ...), the validation sets
#: (`dense_val`, ...) and the main job's (`main`).
SETS: dict[str, FrozenSet] = {**_frozen(), MAIN.name: MAIN}


def build(name: str, check: bool = True) -> list[Scenario]:
    """The scenarios of frozen set `name`, checked against its digest."""
    if name not in SETS:
        raise InvalidParameterError(f"invalid set = {name!r}: allowed {sorted(SETS)}")
    s = SETS[name]
    scenarios = draw_set(s.family, s.count, s.seed, s.kwargs)
    if check and digest(scenarios) != s.sha256:
        raise RuntimeError(f"frozen set {name!r} rebuilt with another digest: the scenario draws have changed")
    return scenarios


__all__ = ["SETS", "FrozenSet", "build", "digest", "scenarios_json"]
