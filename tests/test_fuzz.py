"""Property-based fuzzing (issue 22) of what a user can pass: actions, constructor arguments,
scenarios, reset options and the Simulator API, and long runs over random valid robot settings.

Every call either succeeds, with a finite observation inside its space and a reward inside the
env's documented range, or is refused with an InvalidParameterError (a numerical failure of the
Simulator with a NumericalError) and changes nothing, generator state included. Derandomized,
with a fixed number of examples per test: the same cases on every run, well under two minutes
in all."""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from snake_avoid import InvalidParameterError, NumericalError, Simulator
from snake_avoid.env import CORE_DEFAULTS, SnakeAvoidEnv
from snake_avoid.scenarios import FAMILIES, Scenario


def fuzz(examples: int) -> Any:
    """The suite's settings: derandomized (no example database), `examples` cases, no deadline."""
    return settings(
        derandomize=True,
        database=None,
        max_examples=examples,
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


#: What a caller may pass where a number is due: numbers of every size and kind, and other types.
JUNK = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**400), max_value=10**400),
    st.booleans(),
    st.none(),
    st.text(max_size=4),
    st.complex_numbers(max_magnitude=10),
    st.lists(st.floats(-2, 2), max_size=3),
    st.sampled_from([np.float32(0.5), np.int64(3), np.bool_(True), np.float64(np.nan), np.uint8(200)]),
)
#: Numbers near the ranges that matter, as ints, floats and numpy scalars.
NEAR = st.one_of(
    st.floats(-3, 3),
    st.integers(-3, 3),
    st.floats(-3, 3).map(np.float32),
    st.integers(-3, 3).map(np.int64),
)


def core_state(env: SnakeAvoidEnv) -> tuple[Any, ...]:
    """What a refused call must leave as it was: the robot, the episode and the generator."""
    core = env.core
    return (core.time, core.eta, core.head, tuple(core.stats().items()), str(env.np_random.bit_generator.state))


def check_result(env: SnakeAvoidEnv, result: tuple[Any, ...]) -> None:
    obs, reward, terminated, _, info = result
    lo, hi = env.reward_range
    assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
    assert math.isfinite(reward) and lo <= reward <= hi, (reward, lo, hi)
    assert not info["numerical_failure"] or terminated
    assert (env.core.stats()["error"] is not None) == env.core.stats()["numerical_failure"]


def step_or_refuse(env: SnakeAvoidEnv, action: Any) -> bool:
    """Step with `action`: a checked result, or a refusal that changed nothing. True if stepped."""
    before = core_state(env)
    try:
        result = env.step(action)
    except InvalidParameterError:
        assert core_state(env) == before
        return False
    check_result(env, result)
    if result[2]:
        env.reset()
    return True


# ----------------------------------------------------------------------------- actions

ACTION_ENV = SnakeAvoidEnv("dense", obstacle_slots=6, look_ahead=6.0)
ACTION_ENV.reset(seed=0)


@fuzz(1000)
@given(
    action=st.one_of(
        st.lists(st.one_of(NEAR, JUNK), min_size=0, max_size=4),
        st.tuples(NEAR, NEAR, NEAR),
        JUNK,
        st.sampled_from(
            [np.zeros(3, dtype=np.float32), np.ones(3, dtype=bool), np.ones(3, dtype=complex), np.zeros((3, 1))]
        ),
        st.lists(st.floats(-5, 5), min_size=3, max_size=3).map(lambda a: np.array(a, dtype=np.float16)),
        st.lists(st.integers(-(2**62), 2**62), min_size=3, max_size=3).map(np.array),
    )
)
def test_any_action_steps_or_is_refused_unchanged(action: Any) -> None:
    # Each example from the same state: the examples hypothesis draws do not depend on the order.
    ACTION_ENV.reset(seed=0)
    step_or_refuse(ACTION_ENV, action)


# ----------------------------------------------------------------------------- constructors

COUNTS = {"n": (-2, 48), "decision_steps": (-2, 40), "obstacle_slots": (-1, 10)}


def argument_value(name: str) -> st.SearchStrategy[Any]:
    if name in COUNTS:
        lo, hi = COUNTS[name]
        return st.one_of(st.integers(lo, hi), JUNK)
    if name == "terminate_on_contact":
        return st.one_of(st.booleans(), JUNK)
    if name not in CORE_DEFAULTS:
        return JUNK
    default = CORE_DEFAULTS[name]
    scale = abs(default) if isinstance(default, float) and default else 1.0
    return st.one_of(st.floats(-0.5 * scale, 4 * scale), st.floats(-1e3, 1e3), NEAR, JUNK)


ARGUMENTS = st.lists(st.sampled_from([*sorted(CORE_DEFAULTS), "bogus"]), max_size=4, unique=True).flatmap(
    lambda names: st.fixed_dictionaries({name: argument_value(name) for name in names})
)


@fuzz(600)
@given(
    kwargs=ARGUMENTS,
    family=st.one_of(st.sampled_from(FAMILIES), JUNK),
    seed=st.integers(0, 2**16),
)
def test_any_constructor_arguments_build_a_sound_env_or_are_refused(
    kwargs: dict[str, Any], family: Any, seed: int
) -> None:
    try:
        env = SnakeAvoidEnv(family, **kwargs)
    except InvalidParameterError:
        return
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(3):
        assert step_or_refuse(env, rng.uniform(-1.2, 1.2, 3))


# ----------------------------------------------------------------------------- scenarios and resets

OBSTACLE = st.one_of(
    st.fixed_dictionaries({"shape": st.just("rect"), "x": NEAR, "y": st.floats(-5, 40), "width": NEAR, "depth": NEAR}),
    st.fixed_dictionaries({"shape": st.just("circle"), "x": NEAR, "y": st.floats(-5, 40), "radius": NEAR}),
    st.dictionaries(st.sampled_from(["shape", "x", "y", "width", "depth", "radius", "z"]), st.one_of(NEAR, JUNK)),
    JUNK,
)
SCENARIO = st.one_of(
    st.fixed_dictionaries(
        {"obstacles": st.lists(OBSTACLE, max_size=4)},
        optional={
            "phase": st.one_of(NEAR, st.floats(-1e7, 1e7), JUNK),
            "corridor_width": st.one_of(st.none(), st.floats(-1, 8), JUNK),
            "family": st.one_of(st.text(max_size=6), JUNK),
            "extra": JUNK,
        },
    ),
    JUNK,
)
RESET_ENV = SnakeAvoidEnv("dense", obstacle_slots=6, look_ahead=6.0)
RESET_ENV.reset(seed=1)


def reset_or_refuse(env: SnakeAvoidEnv, **kwargs: Any) -> None:
    before = core_state(env)
    try:
        obs, info = env.reset(**kwargs)
    except InvalidParameterError:
        assert core_state(env) == before
        return
    assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs) and math.isfinite(info["clearance"])
    step_or_refuse(env, env.action_space.sample())


@fuzz(600)
@given(scenario=SCENARIO)
def test_any_scenario_is_taken_or_refused_unchanged(scenario: Any) -> None:
    RESET_ENV.reset(seed=1)
    try:
        Scenario.from_dict(scenario)
    except InvalidParameterError:
        pass
    reset_or_refuse(RESET_ENV, options={"scenario": scenario})


@fuzz(500)
@given(
    seed=st.one_of(st.none(), st.integers(-5, 2**64), JUNK),
    options=st.one_of(
        st.none(),
        JUNK,
        st.dictionaries(st.one_of(st.sampled_from(["scenario", "bad"]), JUNK.filter(lambda x: x.__hash__)), SCENARIO),
    ),
)
def test_any_reset_options_reset_or_are_refused_unchanged(seed: Any, options: Any) -> None:
    RESET_ENV.reset(seed=1)
    reset_or_refuse(RESET_ENV, seed=seed, options=options)


# ----------------------------------------------------------------------------- the vector env

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from snake_avoid.vector import SnakeAvoidVectorEnv

    VECTOR_ENV = SnakeAvoidVectorEnv(num_envs=3, scenario_family="dense", num_threads=1, max_episode_steps=50)
VECTOR_ENV.reset(seed=0)
VECTOR_RANGE = SnakeAvoidEnv("dense").reward_range


def vector_state(venv: SnakeAvoidVectorEnv) -> tuple[Any, ...]:
    return tuple(tuple(venv.episode_stats(i).items()) for i in range(venv.num_envs)) + tuple(
        venv._core.source_state(i) for i in range(venv.num_envs)
    )


@fuzz(400)
@given(
    actions=st.one_of(
        st.lists(st.lists(st.one_of(NEAR, JUNK), max_size=4), max_size=4),
        JUNK,
        st.lists(st.floats(-3, 3), min_size=9, max_size=9).map(lambda a: np.array(a).reshape(3, 3)),
        st.sampled_from([np.zeros((3, 3), dtype=bool), np.zeros((3, 3), dtype=np.int32), np.zeros((2, 3))]),
    ),
    seed=st.one_of(st.none(), st.integers(-2, 2**40), st.lists(st.one_of(st.integers(0, 9), JUNK), max_size=4), JUNK),
    mask=st.one_of(st.none(), st.lists(st.one_of(st.booleans(), JUNK), max_size=4), JUNK),
)
def test_the_vector_env_steps_resets_or_refuses_unchanged(actions: Any, seed: Any, mask: Any) -> None:
    venv = VECTOR_ENV
    venv.reset(seed=0)
    before = vector_state(venv)
    try:
        obs, rewards, *_ = venv.step(actions)
    except InvalidParameterError:
        assert vector_state(venv) == before
    else:
        assert np.all(np.isfinite(obs)) and np.all((VECTOR_RANGE[0] <= rewards) & (rewards <= VECTOR_RANGE[1]))
    options = None if mask is None else {"reset_mask": mask}
    before = vector_state(venv)
    try:
        obs, _ = venv.reset(seed=seed, options=options)
    except InvalidParameterError:
        assert vector_state(venv) == before
    else:
        assert np.all(np.isfinite(obs))


# ----------------------------------------------------------------------------- the Simulator

SIM_ARGS = ["n", "l", "m", "c_t", "speed", "torque_limit", "dt", "w", "L", "phase", "alpha", "bogus"]
SIM_VALUES = {"n": st.integers(-1, 24), "dt": st.floats(1e-7, 0.2), "speed": st.floats(-1, 30)}
SIM_KWARGS = st.lists(st.sampled_from(SIM_ARGS), max_size=4, unique=True).flatmap(
    lambda names: st.fixed_dictionaries(
        {name: st.one_of(SIM_VALUES.get(name, st.floats(-1, 5)), NEAR, JUNK) for name in names}
    )
)
CALL = st.one_of(
    st.tuples(
        st.just("switch"),
        st.one_of(st.floats(0.01, 1.6), JUNK),
        st.one_of(st.floats(0.05, 6), JUNK),
        st.one_of(st.none(), st.floats(-1, 10), JUNK),
        st.sampled_from(["continuous", "slope_reversed", "naive", "other", 3]),
        st.sampled_from(["defer", "raise", "other", None]),
    ),
    st.tuples(st.just("step"), st.one_of(st.integers(-2, 60), JUNK)),
    st.tuples(st.just("run"), st.one_of(st.floats(-0.1, 0.3), JUNK)),
    st.tuples(st.just("theta_d"), st.one_of(st.floats(-5, 5), JUNK)),
    st.tuples(st.just("trace_curve"), st.floats(-3, 3), st.floats(-3, 6), st.one_of(st.floats(1e-5, 1), JUNK)),
    st.tuples(st.just("cancel_switch")),
)


def sim_state(sim: Simulator) -> tuple[Any, ...]:
    return (sim.time, sim.body_points.tobytes(), sim.pending_switch, len(sim.segments))


@fuzz(600)
@given(kwargs=SIM_KWARGS, calls=st.lists(CALL, max_size=6))
def test_any_simulator_use_succeeds_or_is_refused_unchanged(
    kwargs: dict[str, Any], calls: list[tuple[Any, ...]]
) -> None:
    try:
        sim = Simulator(**kwargs)
    except InvalidParameterError:
        return
    for name, *args in calls:
        before = sim_state(sim)
        try:
            getattr(sim, name)(*args)
        except (InvalidParameterError, NumericalError):
            assert sim_state(sim) == before, name
        assert np.all(np.isfinite(sim.body_points))


# ----------------------------------------------------------------------------- long runs

DESIGNER = st.fixed_dictionaries(
    {"n": st.integers(6, 16), "l": st.floats(0.3, 0.7), "speed": st.floats(0.5, 1.5)},
    optional={
        "m": st.floats(0.2, 5.0),
        "dt": st.sampled_from([0.02, 0.05, 0.1]),
        "decision_steps": st.integers(1, 20),
        "torque_limit": st.sampled_from([None, 1.0, 10.0, 100.0]),
        "terminate_on_contact": st.booleans(),
        "reward_energy_weight": st.floats(0, 10),
        "reward_clearance_weight": st.floats(0, 10),
        "reward_axis_peak_weight": st.floats(0, 10),
        "nominal_w": st.floats(0.3, 1.2),
        "nominal_L": st.floats(1.0, 4.0),
    },
)
#: Any accepted setting, the extremes included (long steps, fast or heavy robots, stiff gains):
#: where the integration diverges it must be flagged, with a bounded reward.
ACCEPTED = st.fixed_dictionaries(
    {
        "n": st.integers(3, 40),
        "l": st.floats(0.05, 5.0),
        "speed": st.floats(1e-3, 100.0),
        "dt": st.floats(1e-3, 0.1),
        "decision_steps": st.integers(1, 10),
    },
    optional={
        "m": st.floats(1e-3, 1e4),
        "c_t": st.floats(0, 100),
        "alpha": st.floats(0.01, 1e4),
        "beta": st.floats(0.01, 1e4),
        "xi": st.floats(0.01, 100),
        "torque_limit": st.sampled_from([None, 0.1, 10.0, 1e6]),
        "reward_energy_weight": st.floats(0, 1e6),
        "reward_progress_weight": st.floats(0, 1e6),
    },
)


def long_run(kwargs: dict[str, Any], family: str, seed: int, steps: int) -> None:
    kwargs = {**kwargs, "half_width": min(0.1, kwargs["l"])}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = SnakeAvoidEnv(family, **kwargs)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        result = env.step(rng.uniform(-1, 1, 3))
        check_result(env, result)
        if result[2]:
            break


@fuzz(200)
@given(kwargs=DESIGNER, family=st.sampled_from(FAMILIES), seed=st.integers(0, 2**16))
def test_long_runs_of_the_designers_robots_stay_bounded_and_flagged(
    kwargs: dict[str, Any], family: str, seed: int
) -> None:
    long_run(kwargs, family, seed, 120)


@fuzz(300)
@given(kwargs=ACCEPTED, family=st.sampled_from(FAMILIES), seed=st.integers(0, 2**16))
def test_long_runs_of_any_accepted_setting_stay_bounded_and_flagged(
    kwargs: dict[str, Any], family: str, seed: int
) -> None:
    long_run(kwargs, family, seed, 40)
