"""Issue 22: no failure passes unflagged, no valid call raises, a refused call changes nothing.

Divergence is detected by the core's bounds and ends the episode with a bounded reward (the
issue's reproducers); one failing sub-env leaves the others alone; the narrowed ranges; numbers
checked for type and size; scenario files within their limits; Ctrl-C stops a long run."""

from __future__ import annotations

import json
import math
import re
import signal
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from snake_avoid import InvalidParameterError, NumericalError, Simulator, _core
from snake_avoid.env import SnakeAvoidEnv
from snake_avoid.scenarios import FILE_LIMITS, FileLimits, Scenario, load, save

InvalidParameterTypeError = _core.InvalidParameterTypeError


def make(env_id: str, **kwargs: Any) -> SnakeAvoidEnv:
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*is out of date", category=DeprecationWarning)
        return gym.make(env_id, **kwargs).unwrapped  # type: ignore[return-value]


def check_step(env: SnakeAvoidEnv, result: tuple[Any, ...]) -> None:
    """A step's observation is finite and in the space, its reward in the env's range."""
    obs, reward, _, _, info = result
    lo, hi = env.reward_range
    assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
    assert lo <= reward <= hi, (reward, lo, hi)
    assert reward == pytest.approx(sum(v for k, v in info.items() if k.startswith("reward_")), abs=1e-9)


# The reproducers: (env id, kwargs, reset seed, action seed, step of the failure). Before the
# bounds: rewards of -1.5e75 (flagged), -8.5e11 (unflagged), and an InvalidParameterError from the
# step after (an invalid at_eta of -8.6e18).
REPRODUCERS = [
    ("SnakeAvoid-v0", {"scenario_family": "open", "speed": 25.0}, 0, 0, 0),
    ("SnakeAvoid-v1", {"n": 20, "speed": 2.0, "dt": 0.1}, 13, 13, 5),
    ("SnakeAvoid-v1", {"n": 23, "m": 4.6, "speed": 1.91, "dt": 0.1}, 61, 61, 0),
]


@pytest.mark.parametrize(("env_id", "kwargs", "seed", "action_seed", "failing_step"), REPRODUCERS)
def test_a_divergence_ends_the_episode_where_it_happens_with_a_bounded_reward(
    env_id: str, kwargs: dict[str, Any], seed: int, action_seed: int, failing_step: int
) -> None:
    env = make(env_id, **kwargs)
    env.reset(seed=seed)
    rng = np.random.default_rng(action_seed)
    for step in range(failing_step + 1):
        result = env.step(rng.uniform(-1, 1, 3))
        check_step(env, result)
        assert result[4]["numerical_failure"] == (step == failing_step), step
    _, reward, terminated, _, info = result
    assert terminated and info["reward_failure"] == -10.0 and -10.5 < reward < 0.5
    assert "divergence" in env.core.stats()["error"]
    # A valid action never raises, also one that asks for a switch in the ended episode.
    for _ in range(3):
        _, reward, terminated, _, _ = env.step(rng.uniform(-1, 1, 3))
        assert terminated and reward == 0.0


def test_a_failing_sub_env_leaves_the_others_alone() -> None:
    """In a vector env of the n = 23 robot, sub-env 3 (seeded 61) diverges in its first step; every
    step succeeds (before: each step that asked a switch failed until a reset), and every sub-env
    steps as the single env of its seed does until its episode ends (by contact, success or a
    numerical failure of its own)."""
    kwargs = {"n": 23, "m": 4.6, "speed": 1.91, "dt": 0.1}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        venv = gym.make_vec("SnakeAvoid-v1", num_envs=4, **kwargs)
    venv.reset(seed=58)
    singles = [make("SnakeAvoid-v1", **kwargs) for _ in range(4)]
    for i, env in enumerate(singles):
        env.reset(seed=58 + i)
    rngs = [np.random.default_rng(58 + i) for i in range(4)]
    live = [True] * 4
    failed = [False] * 4
    for _ in range(12):
        actions = np.array([rng.uniform(-1, 1, 3) for rng in rngs])
        _, rewards, terminated, truncated, info = venv.step(actions)
        for i, env in enumerate(singles):
            if not live[i]:
                continue
            _, reward, ended, _, single_info = env.step(actions[i])
            assert rewards[i] == reward and terminated[i] == ended
            failed[i] |= bool(info["numerical_failure"][i])
            assert info["numerical_failure"][i] == single_info["numerical_failure"]
            live[i] = not (ended or truncated[i])
    assert failed[3] and not live[3]


def test_every_step_of_a_diverging_64_env_batch_succeeds() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        venv = gym.make_vec("SnakeAvoid-v1", num_envs=64, n=23, m=4.6, speed=1.91, dt=0.1)
    lo, hi = make("SnakeAvoid-v1", n=23, m=4.6, speed=1.91, dt=0.1).reward_range
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    failures = 0
    for _ in range(30):
        obs, rewards, _, _, info = venv.step(rng.uniform(-1, 1, (64, 3)))
        assert np.all(np.isfinite(obs)) and np.all((lo <= rewards) & (rewards <= hi))
        failures += int(np.count_nonzero(info["numerical_failure"]))
    assert failures > 0


def test_the_reward_range_follows_its_documented_formula() -> None:
    env = make("SnakeAvoid-v1")
    s, t, x, dt = 10.0 * 1.0, 0.5, 1e4, 0.05
    depth = x + s * dt + 21 * 0.5 + 0.1
    moving = (1.0 + 0.2 * x + 2.0) * s * t
    r_max = moving + 10.0
    r_min = -moving - 10.0 - 0.0 - 0.0 * (0.3 + depth) - 0.0 - 10.0
    assert env.reward_range == pytest.approx((r_min * (1 + 1e-9), r_max * (1 + 1e-9)), rel=1e-12)
    wide = make("SnakeAvoid-v1", reward_energy_weight=1e6, reward_clearance_weight=1e6, torque_limit=None)
    assert all(math.isfinite(r) for r in wide.reward_range)
    assert env.core.bounds == {
        "speed": 10.0,
        "rate": pytest.approx(10.0 * 1.5 * math.pi / 0.2),
        "kinetic_energy": pytest.approx(env.core.bounds["kinetic_energy"]),
        "power": pytest.approx(env.core.bounds["power"]),
        "lateral": 1e4,
    }
    assert Simulator().bounds["lateral"] == math.inf


# ----------------------------------------------------------------------------- narrowed ranges


def test_the_narrowed_ranges_name_their_parameter_and_keep_the_documented_ones() -> None:
    with pytest.raises(InvalidParameterError, match=r"invalid speed = 1e-100: allowed \[0\.000001, 100\]"):
        Simulator(speed=1e-100)
    with pytest.raises(InvalidParameterError, match=r"invalid l = 1e-300: allowed \[0\.001, 100\]"):
        make("SnakeAvoid-v1", l=1e-300)
    Simulator(l=1e-3, half_width=1e-3)
    sim = Simulator(speed=1e-6)
    sim.step(100)
    assert sim.eta == pytest.approx(1e-6 * sim.time, rel=1e-6)
    # The designer's robot ranges and the defaults stay accepted and run.
    for n, half_length, speed in [(6, 0.3, 0.5), (16, 0.7, 1.5), (6, 0.7, 1.5), (16, 0.3, 0.5)]:
        env = make("SnakeAvoid-v1", n=n, l=half_length, speed=speed)
        env.reset(seed=n)
        for _ in range(5):
            check_step(env, env.step(env.action_space.sample()))


# ----------------------------------------------------------------------------- refused calls


def test_a_refused_reset_changes_nothing_not_even_the_generator() -> None:
    env, fresh = make("SnakeAvoid-v1"), make("SnakeAvoid-v1")
    env.reset(seed=5)
    fresh.reset(seed=5)
    for options, seed in [({"bad": 1}, 5), (5, 5), ({"scenario": {"obstacles": []}}, 5), (None, -1), (None, "a")]:
        with pytest.raises(InvalidParameterError):
            env.reset(seed=seed, options=options)  # type: ignore[arg-type]
    assert env.reset()[0].tobytes() == fresh.reset()[0].tobytes()
    assert env.unwrapped.scenario == fresh.unwrapped.scenario


def type_error_cases() -> list[tuple[str, Any]]:
    env = make("SnakeAvoid-v1")
    env.reset(seed=0)
    rect = {"shape": "rect", "x": 0.9, "y": 7.5, "width": 0.6, "depth": 0.8}
    return [
        ("action[0]", lambda: env.step(["a", 0, 0])),
        ("action[0]", lambda: env.step([1j, 0, 0])),
        ("action[1]", lambda: env.step([0, True, 0])),
        ("n", lambda: Simulator(n=True)),
        ("l", lambda: Simulator(l="0.5")),
        ("speed", lambda: Simulator(speed=1 + 0j)),
        ("steps", lambda: Simulator().step(1.5)),
        ("duration", lambda: Simulator().run(True)),
        ("rule", lambda: Simulator().switch(0.5, 2.0, rule=3)),
        ("Simulator argument", lambda: Simulator(bogus=1)),
        ("decision_steps", lambda: make("SnakeAvoid-v1", decision_steps=True)),
        ("speed", lambda: make("SnakeAvoid-v1", speed="1")),
        ("terminate_on_contact", lambda: make("SnakeAvoid-v1", terminate_on_contact=1)),
        ("obstacle.shape", lambda: env.reset(options={"scenario": {"obstacles": [{**rect, "shape": ["rect"]}]}})),
        ("obstacle.x", lambda: env.reset(options={"scenario": {"obstacles": [{**rect, "x": "1"}]}})),
        ("options", lambda: env.reset(options=5)),  # type: ignore[arg-type]
        ("seed", lambda: env.reset(seed=True)),
        ("count", lambda: make("SnakeAvoid-v1", scenario_kwargs={"count": "many"})),
        ("scenario_family", lambda: make("SnakeAvoid-v1", scenario_family=3)),
    ]


@pytest.mark.parametrize("case", range(len(type_error_cases())))
def test_a_wrong_type_is_an_invalid_parameter_and_a_type_error_naming_it(case: int) -> None:
    name, call = type_error_cases()[case]
    with pytest.raises(InvalidParameterTypeError) as raised:
        call()
    assert isinstance(raised.value, InvalidParameterError) and isinstance(raised.value, TypeError)
    assert name in str(raised.value) and len(str(raised.value)) < 400


def test_huge_numbers_are_out_of_range_not_an_overflow() -> None:
    env = make("SnakeAvoid-v1")
    env.reset(seed=0)
    rect = {"shape": "rect", "x": 10**400, "y": 7.5, "width": 0.6, "depth": 0.8}
    for name, call in [
        ("action[0]", lambda: env.step([10**400, 0, 0])),
        ("obstacle.x", lambda: env.reset(options={"scenario": {"obstacles": [rect]}})),
        ("n", lambda: Simulator(n=2**64)),
        ("steps", lambda: Simulator().step(2**63)),
        ("speed", lambda: make("SnakeAvoid-v1", speed=10**400)),
        ("decision_steps", lambda: make("SnakeAvoid-v1", decision_steps=-(2**70))),
        ("w", lambda: env.unwrapped.encode_action(float("nan"), 2.0)),
    ]:
        with pytest.raises(InvalidParameterError, match=re.escape(name)) as raised:
            call()
        assert not isinstance(raised.value, (OverflowError, TypeError)) and len(str(raised.value)) < 200


def test_numpy_scalars_are_numbers() -> None:
    sim = Simulator(n=np.int64(8), l=np.float32(0.5), speed=np.float64(0.7), head=(np.int32(1), 0))
    sim.switch(np.float32(0.6), np.int16(2), at_eta=np.float64(1.0))
    sim.step(np.uint8(3))
    env = make("SnakeAvoid-v1", n=np.int64(12), speed=np.float32(1.25), scenario_kwargs={"count": [np.int64(2), 3]})
    obstacle = {"shape": "circle", "x": np.float32(0.5), "y": np.int64(7), "radius": np.float16(0.25)}
    env.reset(seed=np.int64(3), options={"scenario": {"phase": np.float64(1.0), "obstacles": [obstacle]}})
    check_step(env, env.step(np.array([0.1, -0.2, 0.3], dtype=np.float32)))
    check_step(env, env.step([np.float64(0.1), np.int8(0), np.float32(-1)]))


def test_error_messages_are_short() -> None:
    env = make("SnakeAvoid-v1")
    circle = {"shape": "circle", "x": 0.0, "y": 7.0, "radius": 0.3}
    for options in [
        {"scenario": {"obstacles": [circle] * 10**6}},
        {"scenario": {"obstacles": [circle], "family": ["x" * 10**6]}},
        {"scenario": {"obstacles": [{**circle, "x" * 10**6: 1}]}},
        {"x" * 10**6: 1},
    ]:
        with pytest.raises(InvalidParameterError) as raised:
            env.reset(options=options)
        assert len(str(raised.value)) < 300
    with pytest.raises(InvalidParameterError) as raised:
        make("SnakeAvoid-v1", scenario_kwargs={"y" * 10**6: 1})
    assert len(str(raised.value)) < 400  # the key, clipped, and the dense family's parameters


# ----------------------------------------------------------------------------- scenario files


def test_scenario_files_are_read_within_documented_limits(tmp_path: Path) -> None:
    circle = {"shape": "circle", "x": 0.0, "y": 7.0, "radius": 0.3}
    good = tmp_path / "good.json"
    save([Scenario.from_dict({"obstacles": [circle]})] * 3, good)
    assert len(load(good)) == 3

    def refused(text: str, match: str, limits: FileLimits = FILE_LIMITS) -> None:
        path = tmp_path / "bad.json"
        path.write_text(text)
        with pytest.raises(InvalidParameterError, match=match) as raised:
            load(path, limits)
        assert "bad.json" in str(raised.value) and len(str(raised.value)) < 300

    refused("[" * 100_000 + "]" * 100_000, r"nested 100000 deep, more than max_depth = 8")
    refused(good.read_text(), r"more than max_bytes = 100 bytes", FileLimits(max_bytes=100))
    refused(good.read_text(), r"3 scenarios, more than max_scenarios = 2", FileLimits(max_scenarios=2))
    refused(json.dumps([{"obstacles": [circle] * 65}]), r"65 obstacles, more than max_obstacles = 64")
    refused(json.dumps([{"obstacles": [circle] * 5}]), r"more than max_obstacles = 4", FileLimits(max_obstacles=4))
    refused('[{"obstacles": [{"shape": "circle", "x": 1' + "0" * 5000 + ', "y": 7, "radius": 0.3}]}]', r"obstacle\.x")
    refused('[{"obstacles": [}', r"not JSON")
    refused('{"obstacles": []}', r"a JSON list")
    (tmp_path / "binary.json").write_bytes(b"\xff\xfe[]")
    with pytest.raises(InvalidParameterError, match="not UTF-8"):
        load(tmp_path / "binary.json")
    with pytest.raises(InvalidParameterError, match="cannot be read"):
        load(tmp_path / "missing.json")
    # An endless file is read no further than its limit.
    if Path("/dev/zero").exists():
        with pytest.raises(InvalidParameterError, match="max_bytes = 1000"):
            load("/dev/zero", FileLimits(max_bytes=1000))


# ----------------------------------------------------------------------------- Ctrl-C

INTERRUPTED_RUN = textwrap.dedent(
    """
    import sys, time
    from snake_avoid import Simulator

    sim = Simulator(n=12, dt=0.005)
    print("ready", flush=True)
    try:
        sim.run(1e7)  # about an hour here
        print("finished", flush=True)
    except KeyboardInterrupt:
        print("interrupted", time.monotonic(), flush=True)
    # A whole step: the same as a fresh simulator after as many steps, bit for bit, and so after
    # more steps too.
    steps = round(sim.time / sim.dt)
    fresh = Simulator(n=12, dt=0.005)
    fresh.step(steps)
    same = lambda: fresh.body_points.tobytes() == sim.body_points.tobytes() and fresh.time == sim.time
    ok = same()
    sim.run(0.5)
    fresh.step(100)
    print("steps", steps, "identical", ok and same(), flush=True)
    """
)


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT to a subprocess")
def test_ctrl_c_stops_a_long_run_on_a_whole_step_within_a_second() -> None:
    child = subprocess.Popen(
        [sys.executable, "-c", INTERRUPTED_RUN], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert child.stdout is not None
    assert child.stdout.readline().strip() == "ready"
    time.sleep(1.0)
    sent = time.monotonic()
    child.send_signal(signal.SIGINT)
    out, err = child.communicate(timeout=60)
    lines = out.split("\n")
    assert lines[0].startswith("interrupted"), (out, err)
    assert float(lines[0].split()[1]) - sent < 1.0, "KeyboardInterrupt within a second"
    words = lines[1].split()
    assert int(words[1]) > 0 and words[3] == "True", out


def test_a_numerical_failure_of_a_run_leaves_the_last_good_step() -> None:
    sim = Simulator(alpha=100.0, beta=100.0, speed=1.0, dt=0.1, phase=0.3)
    sim.switch(0.5, 1.5, at_eta=0.5)
    with pytest.raises(NumericalError, match="divergence"):
        sim.run(10.0)
    before = (sim.time, sim.body_points.tobytes())
    with pytest.raises(NumericalError, match="divergence"):
        sim.step()
    assert (sim.time, sim.body_points.tobytes()) == before
