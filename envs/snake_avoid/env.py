"""SnakeAvoid-v0: design the serpenoid trace of a wheeled snake robot around obstacles."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from snake_avoid import _core
from snake_avoid._core import InvalidParameterError, InvalidParameterTypeError
from snake_avoid.scenarios import Scenario, number, sample, show

#: Constructor arguments passed to the Rust core, with their defaults (units in the docstring).
CORE_DEFAULTS: dict[str, Any] = _core.env_defaults()

Field = tuple[str, float, float, str]


def observation_fields(obstacle_slots: int = CORE_DEFAULTS["obstacle_slots"]) -> list[Field]:
    """(name, low, high, unit) of every observation entry with `obstacle_slots` slots (the core's)."""
    return [(str(n), float(lo), float(hi), str(u)) for n, lo, hi, u in _core.observation_fields(obstacle_slots)]


#: SnakeAvoid-v0's observation entries (3 obstacle slots).
OBSERVATION_FIELDS: list[Field] = observation_fields()
OBS_LOW = np.array([f[1] for f in OBSERVATION_FIELDS], dtype=np.float32)
OBS_HIGH = np.array([f[2] for f in OBSERVATION_FIELDS], dtype=np.float32)
ACTION_DIM = 3
RESET_OPTION_KEYS = ("scenario",)


def observation_space(fields: list[Field] = OBSERVATION_FIELDS) -> spaces.Box:
    low = np.array([f[1] for f in fields], dtype=np.float32)
    high = np.array([f[2] for f in fields], dtype=np.float32)
    return spaces.Box(low, high, dtype=np.float32)


def action_space() -> spaces.Box:
    return spaces.Box(-1.0, 1.0, (ACTION_DIM,), dtype=np.float32)


def core_config(kwargs: dict[str, Any]) -> dict[str, Any]:
    """The core's config dict: defaults overridden by `kwargs`; unknown names raise
    InvalidParameterTypeError (a TypeError, as Python's own for an unknown argument). The core
    checks every value's type and range."""
    unknown = [k for k in kwargs if k not in CORE_DEFAULTS]
    if unknown:
        raise InvalidParameterTypeError(
            f"SnakeAvoid-v0 got unknown arguments {show(unknown)}; allowed: {sorted(CORE_DEFAULTS)}"
        )
    return {**CORE_DEFAULTS, **kwargs}


#: The spawn key that sets the observation noise's generator apart from the scenarios' (b"noise").
NOISE_SPAWN_KEY = int.from_bytes(b"noise", "big")


def noise_state(entropy: int) -> tuple[int, int, bool, int]:
    """The PCG64 state (as `_core.Env.seed_noise` takes it) of the observation noise of an env
    seeded with `entropy` (the reset seed, or the entropy Gymnasium drew for an unseeded
    generator): numpy's `PCG64(SeedSequence(entropy, spawn_key=(NOISE_SPAWN_KEY,)))`, a child
    stream of the seed's, independent of the scenarios' (which it leaves untouched)."""
    state = np.random.PCG64(np.random.SeedSequence(entropy, spawn_key=(NOISE_SPAWN_KEY,))).state
    return state["state"]["state"], state["state"]["inc"], bool(state["has_uint32"]), state["uinteger"]


def body_length(config: dict[str, Any]) -> float:
    """The robot's length in metres (n links of length 2 l)."""
    return 2.0 * float(config["l"]) * int(config["n"])


def check_action(action: Any) -> tuple[float, float, float]:
    """A finite action of shape (3,) (values outside [-1, 1] are clipped by the core): a float or
    integer array, or a sequence of three real numbers (numpy scalars welcome). Anything else is
    refused with InvalidParameterError naming the action: InvalidParameterTypeError (also a
    TypeError) for booleans, strings, complex numbers and other types."""
    if isinstance(action, np.ndarray) and action.dtype.kind in "fiu":
        a = action.astype(np.float64, copy=False)
    elif isinstance(action, np.ndarray) and action.dtype.kind != "O":
        raise InvalidParameterTypeError(f"invalid action of dtype {action.dtype}: allowed real numbers")
    elif isinstance(action, (str, bytes, dict)) or not hasattr(action, "__len__"):
        raise InvalidParameterTypeError(f"invalid action = {show(action)}: allowed ({ACTION_DIM},) real numbers")
    else:
        items = list(action)
        if len(items) != ACTION_DIM:
            raise InvalidParameterError(f"invalid action shape ({len(items)},): allowed ({ACTION_DIM},)")
        a = np.array([number(f"action[{i}]", x) for i, x in enumerate(items)])
    if a.shape != (ACTION_DIM,):
        raise InvalidParameterError(f"invalid action shape {a.shape}: allowed ({ACTION_DIM},)")
    if not np.all(np.isfinite(a)):
        raise InvalidParameterError(f"invalid action = {a.tolist()}: allowed finite values (clipped to [-1, 1])")
    return float(a[0]), float(a[1]), float(a[2])


def check_actions(actions: Any) -> np.ndarray:
    """A vector env's actions as a float array (a float32 or float64 array as it is, an integer
    array widened; the core checks the shape and finiteness), or refused as `check_action`
    refuses: each entry of a nested sequence a real number."""
    if isinstance(actions, np.ndarray) and actions.dtype.kind in "fiu":
        return actions if actions.dtype in (np.float64, np.float32) else actions.astype(np.float64)
    if isinstance(actions, np.ndarray) and actions.dtype.kind != "O":
        raise InvalidParameterTypeError(f"invalid actions of dtype {actions.dtype}: allowed real numbers")
    try:
        if isinstance(actions, (str, bytes)) or any(isinstance(row, (str, bytes)) for row in actions):
            raise TypeError
        rows = [list(row) for row in actions]
    except TypeError:
        raise InvalidParameterTypeError(
            f"invalid actions = {show(actions)}: allowed (num_envs, {ACTION_DIM}) real numbers"
        ) from None
    if any(len(row) != ACTION_DIM for row in rows):
        shape = show([len(row) for row in rows])
        raise InvalidParameterError(f"invalid actions: rows of lengths {shape}, allowed (num_envs, {ACTION_DIM})")
    return np.array([[number(f"actions[{i}][{j}]", x) for j, x in enumerate(row)] for i, row in enumerate(rows)])


def check_seed(seed: Any) -> int | None:
    """A reset seed: None or a non-negative integer (numpy's too), as Gymnasium takes it."""
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise InvalidParameterTypeError(f"invalid seed = {show(seed)}: allowed None or an integer >= 0")
    if seed < 0:
        raise InvalidParameterError(f"invalid seed = {show(seed)}: allowed None or an integer >= 0")
    return int(seed)


def check_options(options: Any, allowed: tuple[str, ...]) -> dict[str, Any]:
    """Reset options: None or a dict with keys among `allowed`."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise InvalidParameterTypeError(f"invalid options = {show(options)}: allowed None or a dict")
    unknown = [k for k in options if k not in allowed]
    if unknown:
        raise InvalidParameterError(f"invalid reset options {show(unknown)}: allowed {list(allowed)}")
    return options


#: Constructor arguments of the frames (not the core's), with their defaults: the camera
#: (`render_view`: "follow", "scenario" or a frame height in metres) and the frame's
#: (width, height) in pixels (`render_size`). See `camera_frame`.
RENDER_DEFAULTS: dict[str, Any] = {"render_view": "follow", "render_size": (480, 480)}

#: The follow camera's frame spans FOLLOW_SPAN body lengths of course, its bottom edge
#: FOLLOW_BEHIND body lengths behind the body's middle: the tail just inside the bottom edge,
#: more than one body length of course ahead of the head (the body spans at most one length).
FOLLOW_SPAN, FOLLOW_BEHIND = 2.2, 0.6


def render_kwargs(kwargs: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """`kwargs` split into the checked frame arguments (`RENDER_DEFAULTS` filled in) and the rest."""
    given = {k: kwargs[k] for k in RENDER_DEFAULTS if k in kwargs}
    out = {**RENDER_DEFAULTS, **given}
    check_render_view(out["render_view"])
    size = out["render_size"]
    if not (
        isinstance(size, (tuple, list))
        and len(size) == 2
        and all(isinstance(v, int) and not isinstance(v, bool) and 16 <= v <= 1024 for v in size)
    ):
        raise _core.InvalidParameterError(
            f"invalid render_size = {size!r}: allowed (width, height), each in [16, 1024]"
        )
    out["render_size"] = (int(size[0]), int(size[1]))
    return out, {k: v for k, v in kwargs.items() if k not in RENDER_DEFAULTS}


def check_render_view(view: Any) -> None:
    if view in ("follow", "scenario"):
        return
    if isinstance(view, bool) or not isinstance(view, (int, float)) or not 1.0 <= view <= 1000.0:
        raise _core.InvalidParameterError(
            f"invalid render_view = {view!r}: allowed 'follow', 'scenario' or a frame height in [1, 1000] m"
        )


def camera_frame(
    render: Callable[[int, int, float], np.ndarray],
    body_length: float,
    view: str | float = "follow",
    size: tuple[int, int] = (480, 480),
    course: tuple[Scenario, float, float] | None = None,
) -> np.ndarray:
    """An RGB frame (height x width x 3, uint8) of the course from the core's `render(width,
    height, view)`, which centres its frame on the body's middle (the mean y of the link end
    points) and draws `view` metres of course vertically at the course line's x = 0.

    - `view="follow"`: the follow camera, FOLLOW_SPAN body lengths high, the tail at the
      bottom (FOLLOW_BEHIND body lengths behind the middle), the rest ahead;
    - a number: the same camera, that many metres high (a view under 2 FOLLOW_BEHIND body
      lengths centres on the body's middle);
    - `view="scenario"`: a still camera on the whole course, from a body length behind the
      start to a body length past the last obstacle (or the head, if further); it needs
      `course` = (the scenario, the y of the body's rearmost point, the head wheel's y), and
      takes the body's middle to lie halfway between them (a few tenths of a metre off, which
      the body length of margin at either end absorbs).

    The core's frame is taller by twice the camera's shift (same scale), then cut."""
    width, height = size
    if view == "scenario":
        if course is None:
            raise ValueError("render_view='scenario' needs the course (scenario, tail y, head y)")
        scenario, tail_y, head_y = course
        far = max((o.y + o.half_extents()[1] for o in scenario.obstacles), default=0.0)
        low, high = -1.1 * body_length, max(far, head_y) + 1.1 * body_length
        span, shift = high - low, 0.5 * (low + high) - 0.5 * (tail_y + head_y)
    else:
        span = FOLLOW_SPAN * body_length if view == "follow" else float(view)
        shift = max(0.0, 0.5 * span - FOLLOW_BEHIND * body_length)
    # The frame's centre `shift` metres ahead of the body's middle, to the pixel.
    offset = round(shift * height / span)
    tall = height + 2 * abs(offset)
    frame = render(width, tall, span * tall / height)
    top = abs(offset) - offset
    return np.ascontiguousarray(frame[top : top + height])


class SnakeAvoidEnv(gym.Env[np.ndarray, np.ndarray]):
    r"""
    ## Description
    An n-link snake robot with a passive, non-slipping wheel at the middle of every link crawls
    along +y in a serpenoid gait. Its head is held on the designed trace by the analytic
    "zeroing" controller of *Obstacle Avoidance of Snake Robot by Switching Control Constraint*,
    which computes the joint torques; the body follows the head's trace like a train on its track.
    Ahead lie obstacles, optionally inside a corridor (a pipe or duct). The agent designs the
    trace: it chooses the post-switch amplitude w and quarter-cycle length L and when to switch.
    Every switch keeps the desired head angle continuous (paper eq. 12, Case 2, corrected), so the
    agent re-phases and reshapes the trace to put the obstacle in a bay of the curve.

    ## Action Space
    `Box(-1, 1, (3,), float32)`; finite values outside [-1, 1] are clipped, non-finite ones raise
    `InvalidParameterError` (a `ValueError`), and anything but real numbers (bools, strings,
    complex numbers) `InvalidParameterTypeError` (also a `TypeError`); a refused step changes
    nothing.

    | Num | Action | Maps to | Default range | Unit |
    |-----|--------|---------|---------------|------|
    | 0 | post-switch amplitude | w = w_min + (a+1)/2 (w_max - w_min) | [0.35, 1.1] | rad |
    | 1 | post-switch quarter-cycle length | L = L_min + (a+1)/2 (L_max - L_min) | [1.0, 4.0] | m |
    | 2 | switch timing | a <= 0: no switch; a > 0: switch after a fraction a of the step's trace length | (0, 1] | 1 |

    A switch to the gait already in force is a no-op. A continuous switch needs the current desired
    angle within the new amplitude (|theta_sw| <= w); otherwise it is **deferred** to the first
    point where |theta_d| falls to w (at most half a cycle later; `info["switch_deferred"]`). A new
    request replaces a pending one. `env.unwrapped.encode_action(w, L, at)` gives the action for a
    gait.

    ## Observation Space
    SnakeAvoid-v1: `Box(float32)` of 71 entries (`env.unwrapped.observation_fields` lists name,
    low, high, unit), 11 entries and then `obstacle_slots` = 6 slots of 10. A slot describes an
    obstacle that any link can still reach: its far edge not yet passed by the tail, and its near
    edge at most `look_ahead` = 6 m ahead of the head. Within the body length plus the look-ahead
    the slots hold every such obstacle, nearest first (all zeros if absent); when more are in
    sight than there are slots, the farthest along the course are left out until a slot frees.
    Walls are seen through the wall gaps (entries 8, 9). "Trace" is the designed trace continued
    in the current gait. SnakeAvoid-v0 has 3 slots (41 entries) and no look-ahead limit.

    | Index | Meaning | Min | Max | Unit |
    |-------|---------|-----|-----|------|
    | 0, 1 | sin, cos of the gait phase k eta + psi at the head | -1 | 1 | 1 |
    | 2 | current amplitude w | 0 | 1.5 | rad |
    | 3 | current quarter-cycle length L | 0 | 50 | m |
    | 4 | trace axis' lateral offset from the course line | -10 | 10 | m |
    | 5 | the axis if the nominal gait were resumed now | -10 | 10 | m |
    | 6 | head's lateral position | -10 | 10 | m |
    | 7 | body clearance (gap to the nearest obstacle or wall) | -1 | 5 | m |
    | 8, 9 | body gap to the left / right wall (5 without walls) | -1 | 5 | m |
    | 10 | a switch is pending | 0 | 1 | 1 |
    | 11 + 10 s | obstacle s (0-5) present | 0 | 1 | 1 |
    | 12 + 10 s, 13 + 10 s | obstacle centre minus head position (x, y) | -20 | 20 | m |
    | 14 + 10 s | obstacle centre y minus tail y | -20 | 20 | m |
    | 15 + 10 s, 16 + 10 s | half width, half depth (radius for a circle) | 0 | 5 | m |
    | 17 + 10 s | is a circle | 0 | 1 | 1 |
    | 18..20 + 10 s | trace x minus obstacle x at the obstacle's near edge, middle, far edge | -10 | 10 | m |

    ## Rewards
    The reward is the sum of the terms in `info` (`reward_*`), with weights as arguments:
    - `reward_progress` = `reward_progress_weight` x the head's progress along +y (m);
    - `reward_contact` = -`reward_contact_weight` in a step with any contact of a link (a capsule
      of radius `half_width`) with an obstacle or a wall, checked halfway through and at the end
      of every RK4 step;
    - `reward_axis` = -`reward_axis_weight` x |axis offset| (m) x trace length travelled (m);
    - `reward_path` = -`reward_path_weight` x extra path (m): trace length beyond what the
      nominal gait needs for the same progress, max(0, 1 - J0(w)/J0(w0)) per metre; never negative,
      so flattening the gait is not rewarded;
    - `reward_energy` = -`reward_energy_weight` x joint work sum |u_i phidot_i| dt (J);
    - `reward_success` = `reward_success_weight` once, when the whole body has passed the last
      obstacle;
    - `reward_clearance` = -`reward_clearance_weight` x max(0, `clearance_margin` - the step's
      smallest body clearance) (m): a near-miss penalty, 0 by default (training shapes with it);
    - `reward_axis_peak` = -`reward_axis_peak_weight` x the growth this step of the episode's
      largest |axis offset| (m): the peak detour, charged when it happens, 0 by default;
    - `reward_failure` = -`reward_failure_weight` (default 10) in the step that ends the episode
      with a numerical failure (see Episode End).
    Joint torques are limited to `torque_limit` and a near-singular input matrix ends the episode,
    so crawling nearly straight past everything is not a way out.

    Every step's reward, a failing one's included, lies in `env.unwrapped.reward_range` =
    (r_min, r_max), for every accepted setting (docs/model.md §9). With the divergence bounds'
    head speed S = 10 `speed`, joint power P, lateral bound X = 1e4 m, a step of
    T = `decision_steps` x `dt` s, D = X + S `dt` + (2 `n` + 1) `l` + `half_width` (the deepest
    a body point can lie inside a wall or obstacle) and the weights w:

        r_max = (w_progress + w_axis X + w_path) S T + w_success
        r_min = -(w_progress + w_axis X + w_path) S T - w_contact - w_energy P T
                - w_clearance (clearance_margin + D) - w_axis_peak X - w_failure

    (each widened by 1e-9 of itself for round-off). At the defaults: [-1.0e4, 1.0e4].

    ## Starting State
    A scenario is drawn from `scenario_family` (with `scenario_kwargs`; SnakeAvoid-v1: `dense`,
    v0: `mixed`) with the reset seed (see `snake_avoid.scenarios`),
    or pinned with `reset(options={"scenario": {...}})`. The body lies along the nominal trace
    (w = pi/4, 4L = 10 m, the paper's Fig. 6b) in its steady gait at the scenario's phase, head
    wheel at y = 0, axis on the course line, moving at `speed`: F1 = F2 = 0.

    ## Episode End
    - Termination: success (the whole body is past the last obstacle), contact (if
      `terminate_on_contact`), or a numerical failure (`info["numerical_failure"]`).
    - A numerical failure is a near-singular input matrix (a nearly straight body), a non-finite
      state, or a divergence: a state beyond the bounds derived from the robot's parameters
      (docs/model.md §9), checked at every RK4 stage and step end: head speed
      |v| <= S = 10 `speed`, head link rate |omega| <= S x 1.5 x pi / (2 x 0.1 m) (the sharpest
      gait's curvature), kinetic energy <= n/2 (m S^2 + J omega_max^2), joint power
      sum |u phidot| <= that energy x (omega_max + alpha + sqrt(beta) + vartheta + sqrt(xi)) + the
      links' friction at those speeds, and the head and the trace's axis within X = 1e4 m of the
      course line (`env.unwrapped.core.bounds` lists them). It is detected in the RK4 step where it
      happens and ends the episode there: the state and the observation are those of the last
      good step (finite, within the observation's bounds), the step's reward terms are those up
      to it plus the failure penalty, and `core.stats()["error"]` says what failed. A valid
      (finite) action never raises, also when the diverging state could not take its switch.
    - Truncation: `max_episode_steps` of the registration (v1: 400 steps = 200 s; v0: 200).

    ## Arguments
    `gymnasium.make("SnakeAvoid-v1", scenario_family="dense", render_mode=None, scenario_kwargs=None,
    **kwargs)` with kwargs among `CORE_DEFAULTS`: robot `n`, `l` (m), `m` (kg), `c_t`, `c_r`, `half_width` (m);
    controller `alpha`, `beta`, `vartheta`, `xi`, `speed` (m/s), `torque_limit` (N m or None),
    `min_singular_value`; `dt` (s, RK4 step); `decision_steps` (RK4 steps per env step);
    `nominal_w` (rad), `nominal_L` (m); action ranges `w_min`, `w_max`, `L_min`, `L_max`; reward
    weights `reward_*_weight`; `terminate_on_contact`; the observation's `obstacle_slots` and
    `look_ahead` (m, or None); model error (below). Bad values raise `InvalidParameterError` (a
    `ValueError`) naming the argument and its range, and change nothing. The frames'
    `render_view` ("follow": the camera follows the body, tail at the bottom, over a body length
    of course ahead; "scenario": the whole course; or a frame height in metres) and
    `render_size` ((width, height) px, default (480, 480)); `env.unwrapped.frame(view, size)`
    draws one in any render mode.

    Model error (docs/model.md §3; the defaults leave the env as it was, bit for bit;
    `snake_avoid.MODEL_ERROR` is issue 20's condition: 2, 0.5, 0.05, 5):

    | Argument | Meaning | Default | Allowed | Unit |
    |----------|---------|---------|---------|------|
    | controller_mass_scale | the controller's link masses and inertias over the plant's | 1.0 | [0.5, 2] | 1 |
    | controller_friction_scale | the controller's c_t and c_r over the plant's | 1.0 | [0.5, 2] | 1 |
    | observation_noise | std of the Gaussian noise on each measured length of the observation | 0.0 | [0, 1] | m |
    | torque_limit | each joint torque clipped to +-this (None: no limit) | 10.0 | (0, 1e9] or None | N m |

    The controller computes its torques with its own masses and frictions; the plant moves with
    the true ones. The noise falls on the axis offsets, head x, clearance, wall gaps and each
    present slot's position, size and trace entries (the phase: k x an arc-length error; w, L,
    the flags and empty slots exact), drawn anew at every reset and step from the env's own
    generator, a child of the reset seed (`noise_state`; never seeded: seed 0's), so the same
    seed gives the same noise, also in the vector env. `info["torque_saturated"]`: some RK4
    step of this step clipped a torque; `info["torque_saturation"]` and
    `core.stats()["torque_saturation"]`: the fraction of the episode's RK4 steps that did.

    ## Version History
    - v1: six obstacle slots shown from 6 m ahead (71 entries), the dense scenes by default (1-8
      obstacles, with or without walls), 400 steps. Dynamics, rewards and actions as in v0.
    - v0: initial version (three slots, the `mixed` family, 200 steps); kept bit-identical.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 20}

    def __init__(
        self,
        scenario_family: str = "mixed",
        render_mode: str | None = None,
        scenario_kwargs: dict[str, Any] | None = None,
        **kwargs: Any,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise (InvalidParameterError if isinstance(render_mode, str) else InvalidParameterTypeError)(
                f"invalid render_mode = {show(render_mode)}: allowed {self.metadata['render_modes']} or None"
            )
        if not isinstance(scenario_family, str):
            raise InvalidParameterTypeError(f"invalid scenario_family = {show(scenario_family)}: allowed a string")
        if scenario_kwargs is not None and not isinstance(scenario_kwargs, dict):
            raise InvalidParameterTypeError(f"invalid scenario_kwargs = {show(scenario_kwargs)}: allowed a dict")
        self._kwargs = dict(kwargs)
        self.scenario_family = scenario_family
        self.scenario_kwargs = dict(scenario_kwargs or {})
        self.render_mode = render_mode
        frames, kwargs = render_kwargs(kwargs)
        #: The camera and the frame's (width, height) of `render` (may be changed between frames).
        self.render_view: str | float = frames["render_view"]
        self.render_size: tuple[int, int] = frames["render_size"]
        self._config = core_config(kwargs)
        # The core checks the family and its parameters as it draws.
        first = sample(self.scenario_family, np.random.default_rng(0), self.scenario_kwargs)
        self._observation_fields = observation_fields(self._config["obstacle_slots"])
        self.observation_space = observation_space(self._observation_fields)
        self.action_space = action_space()
        self._core = _core.Env(self._config, *first.core())
        #: The noise generator's state where the episode's reset drew (for pickling).
        self._noise_start = self._core.noise_state
        self.scenario: Scenario = first
        self._actions: list[tuple[float, float, float]] = []
        self._window: Any = None
        self._clock: Any = None

    @property
    def dt(self) -> float:
        """Simulated seconds per env step."""
        return float(self._core.dt)

    @property
    def observation_fields(self) -> list[tuple[str, float, float, str]]:
        """(name, low, high, unit) of every observation entry, in order."""
        return self._observation_fields

    @property
    def core(self) -> Any:
        """The Rust environment (body points, trace curve, stats)."""
        return self._core

    @property
    def reward_range(self) -> tuple[float, float]:
        """(r_min, r_max): every step's reward lies in this range, numerical failures included
        (from the divergence bounds and the weights; see Rewards in the class docstring)."""
        lo, hi = self._core.reward_range
        return float(lo), float(hi)

    def encode_action(self, w: float, L: float, at: float | None = None) -> np.ndarray:
        """The action that switches to (w, L) after fraction `at` of the interval (None: no switch)."""
        return np.array(self._core.encode_action(w, L, at), dtype=np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        # Everything is checked before the generator is reseeded: a refused reset changes nothing.
        seed = check_seed(seed)
        options = check_options(options, RESET_OPTION_KEYS)
        pinned = Scenario.from_dict(options["scenario"]) if "scenario" in options else None
        super().reset(seed=seed)
        if seed is not None:
            self._core.seed_noise(noise_state(seed))
        scenario = pinned if pinned is not None else sample(self.scenario_family, self.np_random, self.scenario_kwargs)
        self._noise_start = self._core.noise_state
        obs = self._core.reset(*scenario.core())
        self.scenario = scenario
        self._actions = []
        return obs, {"clearance": float(self._core.stats()["min_clearance"])}

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        a = check_action(action)
        obs, reward, terminated, info = self._core.step(a)  # info has the episode totals too
        self._actions.append(a)
        if self.render_mode == "human":
            self.render()
        return obs, float(reward), bool(terminated), False, info

    def render(self) -> np.ndarray | None:
        """The current frame (`camera_frame` with `render_view` and `render_size`): returned in
        "rgb_array" mode, shown in a window at `metadata["render_fps"]` in "human" mode."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'.")
            return None
        frame = self.frame()
        if self.render_mode == "rgb_array":
            return frame
        self._show(frame)
        return None

    def frame(self, view: str | float | None = None, size: tuple[int, int] | None = None) -> np.ndarray:
        """The current frame whatever the render mode: the camera `view` (default `render_view`;
        "follow", "scenario" for the whole course, or a frame height in metres) at `size`
        (width, height; default `render_size`). See `camera_frame`."""
        frames, _ = render_kwargs(
            {"render_view": self.render_view if view is None else view, "render_size": size or self.render_size}
        )
        course = None
        if frames["render_view"] == "scenario":
            course = (self.scenario, float(self._core.tail_y), float(self._core.stats()["progress"]))
        return camera_frame(
            self._core.render, body_length(self._config), frames["render_view"], frames["render_size"], course
        )

    def _show(self, frame: np.ndarray) -> None:
        try:
            import pygame
        except ImportError as e:  # pragma: no cover - depends on the machine
            raise gym.error.DependencyNotInstalled("render_mode='human' needs pygame: pip install pygame") from e
        if self._window is None:
            pygame.init()
            self._window = pygame.display.set_mode(frame.shape[1::-1])
            pygame.display.set_caption("SnakeAvoid")
            self._clock = pygame.time.Clock()
        pygame.event.pump()
        self._window.blit(pygame.surfarray.make_surface(frame.swapaxes(0, 1)), (0, 0))
        pygame.display.flip()
        self._clock.tick(self.metadata["render_fps"])  # frames at the declared rate, not as fast as possible

    def close(self) -> None:
        if self._window is not None:
            import pygame

            pygame.display.quit()
            self._window = None

    # Pickling rebuilds the env and replays the episode's actions: the copy is bit-identical.
    def __getstate__(self) -> dict[str, Any]:
        return {
            "scenario_family": self.scenario_family,
            "scenario_kwargs": self.scenario_kwargs,
            "render_mode": self.render_mode,
            "kwargs": self._kwargs,
            "scenario": self.scenario.to_dict(),
            "actions": list(self._actions),
            "rng_state": self.np_random.bit_generator.state,
            "noise_state": self._noise_start,
        }

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(  # type: ignore[misc]
            state["scenario_family"], state["render_mode"], state.get("scenario_kwargs"), **state["kwargs"]
        )
        if "noise_state" in state:
            self._core.seed_noise(state["noise_state"])
        self.reset(options={"scenario": state["scenario"]})
        self.np_random.bit_generator.state = state["rng_state"]
        for a in state["actions"]:
            self._core.step(a)
        self._actions = list(state["actions"])
