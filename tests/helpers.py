"""Plain helpers shared by the tests and by the subprocesses they start.

Kept free of pytest so that a child process can `import helpers` (with this folder on sys.path)
and compute exactly the same digests as the parent.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

TESTS_DIR = Path(__file__).resolve().parent

#: Action of the nominal gait: a[2] <= 0 means "no switch".
NOMINAL = np.array([0.0, 0.0, -1.0], dtype=np.float32)

#: A wide wall straight across the course at y = 7: the nominal gait runs into it.
COLLIDE_SCENARIO: dict[str, Any] = {
    "family": "custom",
    "phase": 0.0,
    "corridor_width": None,
    "obstacles": [{"shape": "rect", "x": 0.0, "y": 7.0, "width": 3.0, "depth": 0.5}],
}

#: A small obstacle far to the side: the nominal gait passes it.
PASS_SCENARIO: dict[str, Any] = {
    "family": "custom",
    "phase": 0.0,
    "corridor_width": None,
    "obstacles": [{"shape": "rect", "x": 3.5, "y": 7.0, "width": 0.5, "depth": 0.5}],
}

#: So far ahead (and to the side) that no episode reaches it: only the time limit ends it.
ENDLESS_SCENARIO: dict[str, Any] = {
    "obstacles": [{"shape": "circle", "x": 50.0, "y": 500.0, "radius": 0.5}],
}

#: Array-valued properties of snake_avoid.Simulator.
SIM_ARRAYS = (
    "wheel_positions",
    "joint_positions",
    "body_points",
    "link_angles",
    "joint_angles",
    "trace_gaps",
    "work",
    "nu",
)


# ----------------------------------------------------------------------------- hashing


def _feed(h: hashlib._Hash, value: Any) -> None:
    """Feed `value` into `h` exactly: arrays by dtype, shape and bytes, floats by hex."""
    if isinstance(value, np.ndarray):
        h.update(f"nd{value.dtype.str}{value.shape}".encode())
        h.update(np.ascontiguousarray(value).tobytes())
    elif isinstance(value, (bool, np.bool_)):
        h.update(b"T" if value else b"F")
    elif isinstance(value, (float, np.floating)):
        h.update(float(value).hex().encode())
    elif isinstance(value, (int, np.integer)):
        h.update(f"i{int(value)}".encode())
    elif isinstance(value, str):
        h.update(f"s{value}".encode())
    elif value is None:
        h.update(b"None")
    elif isinstance(value, dict):
        h.update(b"{")
        for k in sorted(value):
            _feed(h, k)
            _feed(h, value[k])
        h.update(b"}")
    elif isinstance(value, (list, tuple)):
        h.update(b"[")
        for v in value:
            _feed(h, v)
        h.update(b"]")
    else:
        raise TypeError(f"cannot digest {type(value)}")


def digest(values: Iterable[Any]) -> str:
    h = hashlib.sha256()
    for v in values:
        _feed(h, v)
    return h.hexdigest()


def assert_identical(a: Any, b: Any, where: str = "") -> None:
    """Bit-identical comparison of nested arrays / floats / dicts / lists."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        assert a.dtype == b.dtype and a.shape == b.shape, f"{where}: {a.dtype}{a.shape} != {b.dtype}{b.shape}"
        assert a.tobytes() == b.tobytes(), f"{where}: arrays differ\n{a}\n{b}"
    elif isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), f"{where}: keys {sorted(a)} != {sorted(b)}"
        for k in a:
            assert_identical(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, (list, tuple)):
        assert isinstance(b, (list, tuple)) and len(a) == len(b), f"{where}: lengths differ"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_identical(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and isinstance(b, float):
        assert a.hex() == b.hex(), f"{where}: {a!r} != {b!r}"
    else:
        assert type(a) is type(b) and a == b, f"{where}: {a!r} != {b!r}"


# ----------------------------------------------------------------------------- simulator


def sim_snapshot(sim: Any) -> dict[str, Any]:
    """Everything observable about a Simulator's state."""
    snap: dict[str, Any] = {name: np.array(getattr(sim, name), copy=True) for name in SIM_ARRAYS}
    snap["time"] = sim.time
    snap["eta"] = sim.eta
    snap["gait"] = sim.gait
    snap["pending_switch"] = sim.pending_switch
    snap["segments"] = sim.segments
    snap["trace_curve"] = sim.trace_curve(sim.eta - 3.0, sim.eta + 3.0, 0.1)
    return snap


def simulator_run() -> list[dict[str, Any]]:
    """A fixed run with continuous, deferred and naive switches; snapshots along the way."""
    from snake_avoid import Simulator

    sim = Simulator(n=8, l=0.4, phase=0.7, speed=0.8, torque_limit=25.0)
    snaps = [sim_snapshot(sim)]
    sim.step(150)
    snaps.append(sim_snapshot(sim))
    sim.switch(0.5, 1.8)  # deferred: |theta_d| > 0.5 most of the time
    sim.step(300)
    snaps.append(sim_snapshot(sim))
    sim.switch(1.0, 3.0, at_eta=sim.eta + 0.7)
    sim.step(400)
    snaps.append(sim_snapshot(sim))
    sim.switch(0.7, 2.2, rule="naive")
    sim.run(1.5)
    snaps.append(sim_snapshot(sim))
    d = sim.diagnostics()
    snaps.append({k: (np.array(v) if isinstance(v, np.ndarray) else v) for k, v in d.items()})
    return snaps


def simulator_digest() -> str:
    return digest(simulator_run())


# ----------------------------------------------------------------------------- env


def random_actions(seed: int, count: int, shape: tuple[int, ...] = (3,)) -> np.ndarray:
    """Actions uniform in [-1, 1] (about half of them request a switch)."""
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (count, *shape)).astype(np.float32)


def env_rollout(env: Any, seed: int, actions: np.ndarray, same_step: bool = False) -> list[dict[str, Any]]:
    """Reset `env` with `seed`, then apply `actions`; after an episode ends call reset() without a
    seed. With same_step=False (Gymnasium's next-step convention) the step after an episode end is
    the reset (its action is unused, reward 0); with same_step=True the reset happens in the same
    step and the record holds the terminal observation as `final_obs`."""
    obs, _ = env.reset(seed=seed)
    records: list[dict[str, Any]] = [{"obs": obs, "reset": True}]
    needs_reset = False
    for a in actions:
        if needs_reset and not same_step:
            obs, _ = env.reset()
            records.append({"obs": obs, "reward": 0.0, "terminated": False, "truncated": False, "reset": True})
            needs_reset = False
            continue
        obs, reward, terminated, truncated, info = env.step(a)
        rec = {
            "obs": obs,
            "reward": float(reward),
            "terminated": bool(terminated),
            "truncated": bool(truncated),
            "info": info,
            "reset": False,
        }
        if terminated or truncated:
            if same_step:
                rec["final_obs"] = obs
                rec["obs"], _ = env.reset()
            else:
                needs_reset = True
        records.append(rec)
    return records


def episode_digest(seed: int, steps: int, **env_kwargs: Any) -> str:
    """Digest of a seeded random-action run of SnakeAvoid-v0 (autoreset without seed)."""
    import gymnasium as gym

    import snake_avoid  # noqa: F401  (registers the env)

    env = gym.make("SnakeAvoid-v0", **env_kwargs)
    records = env_rollout(env, seed, random_actions(seed + 1000, steps))
    scenario = env.unwrapped.scenario.to_dict()
    env.close()
    return digest([records, scenario])


def run_python(code: str, timeout: float = 120.0) -> str:
    """Run `code` in a fresh interpreter (with this folder importable); return its last stdout line."""
    env = {
        **os.environ,
        "PYTHONHASHSEED": "12345",
        "PYTHONPATH": os.pathsep.join([str(TESTS_DIR), os.environ.get("PYTHONPATH", "")]),
    }
    res = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout, env=env, cwd=TESTS_DIR
    )
    assert res.returncode == 0, f"subprocess failed ({res.returncode}):\n{res.stdout}\n{res.stderr}"
    lines = res.stdout.strip().splitlines()
    assert lines, f"subprocess printed nothing; stderr:\n{res.stderr}"
    return lines[-1]
