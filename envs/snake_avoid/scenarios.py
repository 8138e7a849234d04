"""Scenarios of SnakeAvoid-v0: where the walls and obstacles are, and the gait phase at the start.

The robot starts with its head wheel at y = 0, the axis of its nominal trace on the course line
x = 0, and goes along +y. A scenario converts to and from a plain dict (JSON-ready), so
evaluation sets can be saved and shared::

    {"family": "corridor", "phase": 1.3, "corridor_width": 3.6,
     "obstacles": [{"shape": "rect", "x": 0.9, "y": 7.5, "width": 0.6, "depth": 0.8},
                   {"shape": "circle", "x": -0.4, "y": 12.0, "radius": 0.3}]}

Families and the ranges they are drawn from (uniform unless stated):

=========  ==========================================================================
open       one obstacle in an open field: y in [6, 9] m, x in [-1.4, 1.4] m;
           a rectangle (p = 0.6; width [0.3, 1.0] m, depth [0.3, 1.2] m) or a circle
           (radius [0.15, 0.5] m)
corridor   walls at x = +-W/2, W in [3.4, 4.2] m, and one obstacle as in `open` with
           x restricted so that it lies inside the corridor
slalom     three obstacles as in `open`, the first at y in [6, 8] m, then spaced
           [4.5, 6.5] m apart along y
mixed      one of the three families above, chosen uniformly (SnakeAvoid-v0's default)
dense      the scenes users build (SnakeAvoid-v1's default): `count` obstacles, the first
           at y in `first_y`, then `spacing` apart; walls with probability
           `corridor_probability`, W in `corridor_width`; rectangles with probability
           `rect_probability` (width `rect_width`, depth `rect_depth`), else circles
           (radius `circle_radius`); in an open field x in `lateral`; in a corridor inside
           the walls, touching one with probability `wall_probability`, and capped in size
           so that a gap of `min_gap` stays open beside each. Defaults in DENSE_DEFAULTS
=========  ==========================================================================

The gait phase at the head is drawn from [0, 2 pi) in every family. Only `dense` takes
parameters (`kwargs`: a number, or [lo, hi] for a range), e.g. four obstacles 3.5-4.5 m apart in
an open field: ``draw_set("dense", 100, seed, {"count": [4, 4], "spacing": [3.5, 4.5],
"corridor_probability": 0})``. The dense family's defaults and bounds (checked in the core, which
names the parameter it refuses):

====================  ===========  ======================
parameter             default      allowed
====================  ===========  ======================
count                 [1, 8]       [lo, hi] in [1, 64]
first_y               [6, 8]       [lo, hi] in [1, 1000]
spacing               [3, 6.5]     [lo, hi] in [0.5, 100]
corridor_probability  0.5          [0, 1]
corridor_width        [2.8, 5]     [lo, hi] in [1, 100]
rect_probability      0.6          [0, 1]
rect_width            [0.3, 1.6]   [lo, hi] in [0.01, 20]
rect_depth            [0.3, 1.2]   [lo, hi] in [0.01, 20]
circle_radius         [0.15, 0.8]  [lo, hi] in [0.01, 10]
lateral               [-1.4, 1.4]  [lo, hi] in [-50, 50]
wall_probability      0.25         [0, 1]
min_gap               1            [0, 10]
====================  ===========  ======================

The draws are made in the Rust core (`snake_core::scenarios`, where the ranges are defined), bit
for bit what the Generator's own `uniform` and `integers` calls would draw, so the batched env,
which draws each sub-env's next episode inside its parallel step, gives the same scenarios as
single envs.

`Scenario.from_dict` refuses anything else than the format above with an InvalidParameterError
naming the key (InvalidParameterTypeError, also a TypeError, for a value of the wrong type; every
number a finite real, numpy scalars welcome), and the core checks the ranges
(`_core.check_scenario`, which names the value it refuses and its range; at most MAX_OBSTACLES
obstacles). `load` reads a file within `FileLimits` (its size, its scenarios, the obstacles of
each and how deep its JSON nests; FILE_LIMITS by default, `load(path, FileLimits(max_bytes=...))`
for others): a file beyond a limit is refused before it is parsed or built, naming the file and
the limit.
"""

from __future__ import annotations

import json
import math
import numbers
import re
import reprlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from snake_avoid import _core
from snake_avoid._core import InvalidParameterError, InvalidParameterTypeError

_NAMES, _DENSE = _core.scenario_families()
#: Every family's name, as the core knows them.
FAMILIES: tuple[str, ...] = tuple(_NAMES)
Family = Literal["open", "corridor", "slalom", "mixed", "dense"]
#: The dense family's parameters: {name: (default, low, high, is a range)} (the core's values).
DENSE_PARAMETERS: dict[str, tuple[list[float], float, float, bool]] = {
    k: (list(v[0]), v[1], v[2], v[3]) for k, v in _DENSE.items()
}
DENSE_DEFAULTS: dict[str, Any] = {k: v[0] if v[3] else v[0][0] for k, v in DENSE_PARAMETERS.items()}

# Ranges of the families (documented in the module docstring), as the core defines them.
_RANGES = _core.scenario_ranges()
OBSTACLE_Y: tuple[float, float] = _RANGES["obstacle_y"]
OBSTACLE_X: tuple[float, float] = _RANGES["obstacle_x"]
RECT_PROBABILITY: float = _RANGES["rect_probability"]
RECT_WIDTH: tuple[float, float] = _RANGES["rect_width"]
RECT_DEPTH: tuple[float, float] = _RANGES["rect_depth"]
CIRCLE_RADIUS: tuple[float, float] = _RANGES["circle_radius"]
CORRIDOR_WIDTH: tuple[float, float] = _RANGES["corridor_width"]
SLALOM_COUNT: int = _RANGES["slalom_count"]
SLALOM_FIRST_Y: tuple[float, float] = _RANGES["slalom_first_y"]
SLALOM_SPACING: tuple[float, float] = _RANGES["slalom_spacing"]
#: The most obstacles a scenario can have (the core's limit).
MAX_OBSTACLES: int = _RANGES["max_obstacles"]


_REPR = reprlib.Repr()
_REPR.maxstring = _REPR.maxother = 60
_REPR.maxlist = _REPR.maxtuple = _REPR.maxdict = 4
_REPR.maxlong = 40


def show(value: Any) -> str:
    """`value` as an error message shows it: a short repr (long strings, lists and numbers cut)."""
    return _REPR.repr(value)


def number(name: str, value: Any) -> float:
    """`value` as a float if it is a finite real number: ints (of any size) and numpy scalars
    welcome; booleans, strings, complex numbers and other types refused with
    InvalidParameterTypeError (an InvalidParameterError and a TypeError), non-finite values (an
    int too large for a float included) with InvalidParameterError."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InvalidParameterTypeError(
            f"invalid {name} = {show(value)} (a {type(value).__name__}): allowed a finite number"
        )
    try:
        x = float(value)
    except OverflowError:
        x = math.inf
    if not math.isfinite(x):
        raise InvalidParameterError(f"invalid {name} = {show(value)}: allowed a finite number")
    return x


@dataclass(frozen=True)
class Obstacle:
    """An axis-aligned rectangle (width across the course, depth along it) or a circle, m."""

    shape: Literal["rect", "circle"]
    x: float
    y: float
    width: float = 0.0
    depth: float = 0.0
    radius: float = 0.0

    def half_extents(self) -> tuple[float, float]:
        if self.shape == "rect":
            return 0.5 * self.width, 0.5 * self.depth
        return self.radius, self.radius

    def to_dict(self) -> dict[str, Any]:
        keys = ("shape", "x", "y", "width", "depth") if self.shape == "rect" else ("shape", "x", "y", "radius")
        return {k: getattr(self, k) for k in keys}

    @staticmethod
    def from_dict(d: dict[str, Any]) -> Obstacle:
        if not isinstance(d, dict):
            raise InvalidParameterTypeError(f"invalid obstacle = {show(d)}: allowed a dict")
        shape = d.get("shape")
        required = {"rect": ("x", "y", "width", "depth"), "circle": ("x", "y", "radius")}
        if not isinstance(shape, str):
            raise InvalidParameterTypeError(f"invalid obstacle.shape = {show(shape)}: allowed 'rect' or 'circle'")
        if shape not in required:
            raise InvalidParameterError(f"invalid obstacle.shape = {show(shape)}: allowed 'rect' or 'circle'")
        allowed = {"shape", *required[shape]}
        unknown = [k for k in d if k not in allowed]
        if unknown:
            raise InvalidParameterError(f"invalid obstacle keys {show(unknown)}: allowed {sorted(allowed)}")
        values = {}
        for k in required[shape]:
            if k not in d:
                raise InvalidParameterError(f"missing obstacle.{k} for a {shape}")
            values[k] = number(f"obstacle.{k}", d[k])
        return Obstacle(shape="rect" if shape == "rect" else "circle", **values)

    def core(self) -> tuple[str, float, float, float, float]:
        """The tuple the Rust core takes: (kind, x, y, width or radius, depth)."""
        if self.shape == "rect":
            return ("rect", self.x, self.y, self.width, self.depth)
        return ("circle", self.x, self.y, self.radius, 0.0)


@dataclass(frozen=True)
class Scenario:
    """Walls, obstacles and the starting gait phase of one episode."""

    obstacles: tuple[Obstacle, ...]
    corridor_width: float | None = None
    phase: float = 0.0
    family: str = "custom"

    KEYS = ("family", "phase", "corridor_width", "obstacles")

    def to_dict(self) -> dict[str, Any]:
        return {
            "family": self.family,
            "phase": self.phase,
            "corridor_width": self.corridor_width,
            "obstacles": [o.to_dict() for o in self.obstacles],
        }

    @staticmethod
    def from_dict(d: dict[str, Any], max_obstacles: int | None = None) -> Scenario:
        """Validate and convert a dict (see the module docstring); raises InvalidParameterError
        (InvalidParameterTypeError, also a TypeError, for a value of the wrong type). At most
        `max_obstacles` obstacles (default and upper limit: the core's, MAX_OBSTACLES)."""
        if isinstance(d, Scenario):
            return d
        if not isinstance(d, dict):
            raise InvalidParameterTypeError(f"invalid scenario = {show(d)}: allowed a dict")
        unknown = [k for k in d if k not in Scenario.KEYS]
        if unknown:
            raise InvalidParameterError(f"invalid scenario keys {show(unknown)}: allowed {list(Scenario.KEYS)}")
        if "obstacles" not in d:
            raise InvalidParameterError("missing scenario key 'obstacles' (a list of obstacle dicts)")
        obstacles = d["obstacles"]
        if not isinstance(obstacles, (list, tuple)):
            raise InvalidParameterTypeError(
                f"invalid scenario.obstacles = {show(obstacles)}: allowed a non-empty list of obstacle dicts"
            )
        limit = MAX_OBSTACLES if max_obstacles is None else min(max_obstacles, MAX_OBSTACLES)
        if not 1 <= len(obstacles) <= limit:
            raise InvalidParameterError(f"invalid scenario.obstacles: {len(obstacles)} obstacles, allowed 1 to {limit}")
        width = d.get("corridor_width")
        family = d.get("family", "custom")
        if not isinstance(family, str):
            raise InvalidParameterTypeError(f"invalid family = {show(family)}: allowed a string")
        scenario = Scenario(
            obstacles=tuple(Obstacle.from_dict(o) for o in obstacles),
            corridor_width=None if width is None else number("corridor_width", width),
            phase=number("phase", d.get("phase", 0.0)),
            family=family,
        )
        # The ranges are the core's to check (it names the value it refuses).
        _core.check_scenario(*scenario.core())
        return scenario

    def core(self) -> tuple[float | None, list[tuple[str, float, float, float, float]], float]:
        return self.corridor_width, [o.core() for o in self.obstacles], self.phase

    @staticmethod
    def from_drawn(drawn: tuple[str, float, float | None, list[tuple[str, float, float, float, float]]]) -> Scenario:
        """The scenario of a draw in the core: (family, phase, corridor_width, obstacle tuples of
        `Obstacle.core`)."""
        family, phase, width, obstacles = drawn
        return Scenario(
            obstacles=tuple(
                Obstacle("rect", x, y, width=a, depth=b) if kind == "rect" else Obstacle("circle", x, y, radius=a)
                for kind, x, y, a, b in obstacles
            ),
            corridor_width=width,
            phase=phase,
            family=family,
        )


def sample(family: str, rng: np.random.Generator, kwargs: dict[str, Any] | None = None) -> Scenario:
    """Draw a scenario of `family` (with the parameters `kwargs`) with `rng` (the env's np_random)."""
    if not isinstance(rng, np.random.Generator):
        raise InvalidParameterError(f"invalid rng = {rng!r:.80}: allowed a numpy Generator")
    # The core checks the family and its parameters, and draws through the bit generator's C
    # functions, holding its lock.
    return Scenario.from_drawn(_core.sample_scenario(family, rng.bit_generator, kwargs))


def draw_set(family: str, count: int, seed: int, kwargs: dict[str, Any] | None = None) -> list[Scenario]:
    """`count` scenarios of `family` (with `kwargs`) from one seeded generator (an evaluation set)."""
    rng = np.random.default_rng(seed)
    return [sample(family, rng, kwargs) for _ in range(count)]


def save(scenarios: Sequence[Scenario], path: str | Path) -> None:
    Path(path).write_text(json.dumps([s.to_dict() for s in scenarios], indent=1))


@dataclass(frozen=True)
class FileLimits:
    """What `load` accepts from a scenario file. A file beyond a limit is refused with an
    InvalidParameterError that names the file and the limit, before it is parsed (size, nesting)
    or before its scenarios are built (count, obstacles)."""

    #: The file's size, bytes (at most this much is read: an endless file is refused too).
    max_bytes: int = 64 * 2**20
    #: Scenarios in the file.
    max_scenarios: int = 100_000
    #: Obstacles in one scenario (at most the core's MAX_OBSTACLES).
    max_obstacles: int = 64
    #: Nesting of JSON arrays and objects (a scenario file needs 4: the list, a scenario, its
    #: obstacle list, an obstacle).
    max_depth: int = 8


#: The limits `load` applies unless given others.
FILE_LIMITS = FileLimits()


def _nesting(text: str) -> int:
    """The deepest nesting of JSON arrays and objects in `text`, brackets inside strings not
    counted (linear in the text, with no recursion)."""
    bare = _JSON_STRING.sub("", text).encode()
    steps = np.frombuffer(bare, dtype=np.uint8)
    depth = np.cumsum(np.isin(steps, _OPEN).astype(np.int64) - np.isin(steps, _CLOSE))
    return int(depth.max()) if depth.size else 0


_JSON_STRING = re.compile(r'"(?:[^"\\]|\\.)*"')
_OPEN = np.frombuffer(b"[{", dtype=np.uint8)
_CLOSE = np.frombuffer(b"]}", dtype=np.uint8)


def load(path: str | Path, limits: FileLimits = FILE_LIMITS) -> list[Scenario]:
    """The scenarios of a file `save` wrote (a JSON list of scenario dicts), within `limits`.
    Every refusal is an InvalidParameterError naming the file (and the limit, if one is hit)."""
    path = Path(path)

    def refuse(why: str) -> InvalidParameterError:
        return InvalidParameterError(f"invalid scenario file {show(str(path))}: {why}")

    try:
        with path.open("rb") as f:
            raw = f.read(limits.max_bytes + 1)
    except OSError as e:
        raise refuse(f"cannot be read ({e.strerror or e})") from None
    if len(raw) > limits.max_bytes:
        raise refuse(f"more than max_bytes = {limits.max_bytes} bytes (FileLimits)")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise refuse(f"not UTF-8 text (byte {e.start})") from None
    depth = _nesting(text)
    if depth > limits.max_depth:
        raise refuse(f"nested {depth} deep, more than max_depth = {limits.max_depth} (FileLimits)")
    try:
        # Every number a float (a scenario holds no integers): no limit on an integer's digits.
        data = json.loads(text, parse_int=float)
    except (ValueError, RecursionError) as e:
        raise refuse(f"not JSON ({show(str(e))})") from None
    if not isinstance(data, list):
        raise refuse("allowed a JSON list of scenario dicts")
    if len(data) > limits.max_scenarios:
        raise refuse(f"{len(data)} scenarios, more than max_scenarios = {limits.max_scenarios} (FileLimits)")
    scenarios = []
    for i, d in enumerate(data):
        obstacles = d.get("obstacles") if isinstance(d, dict) else None
        if isinstance(obstacles, list) and len(obstacles) > limits.max_obstacles:
            raise refuse(
                f"scenario {i} has {len(obstacles)} obstacles, more than max_obstacles = "
                f"{limits.max_obstacles} (FileLimits)"
            )
        try:
            scenarios.append(Scenario.from_dict(d, limits.max_obstacles))
        except InvalidParameterError as e:
            raise type(e)(f"invalid scenario file {show(str(path))}: scenario {i}: {e}") from None
    return scenarios


__all__ = [
    "DENSE_DEFAULTS",
    "DENSE_PARAMETERS",
    "FAMILIES",
    "FILE_LIMITS",
    "MAX_OBSTACLES",
    "FileLimits",
    "Obstacle",
    "Scenario",
    "draw_set",
    "load",
    "number",
    "sample",
    "save",
]
