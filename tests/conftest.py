"""Fixtures of the SnakeAvoid test suite (plain helpers live in helpers.py)."""

from __future__ import annotations

import copy
import os
import shutil
import subprocess
import sys
import tempfile
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import pytest

# Gymnasium's env checker renders every mode in metadata, "human" included, which opens a pygame
# window. Headless, with the video driver SDL picks by default, a later `import triton` (done by
# torch in the SB3 tests) then segfaults the whole pytest process; SDL's dummy drivers avoid it.
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

from helpers import COLLIDE_SCENARIO, ENDLESS_SCENARIO, PASS_SCENARIO

import snake_avoid  # noqa: E402,F401  (registers SnakeAvoid-v0)


@pytest.fixture(autouse=True, scope="session")
def sb3_log_folder(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """SB3 models built in the tests outside train.ppo make their (empty) log folders here, not
    in the system's temporary folder."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SB3_LOGDIR", str(tmp_path_factory.mktemp("sb3_logs")))
        yield


@pytest.fixture
def make_env() -> Iterator[Callable[..., gym.Env]]:
    """Factory for gym.make("SnakeAvoid-v0", **kwargs); every env made is closed afterwards."""
    made: list[gym.Env] = []

    def factory(**kwargs: Any) -> gym.Env:
        env = gym.make("SnakeAvoid-v0", **kwargs)
        made.append(env)
        return env

    yield factory
    for env in made:
        env.close()


@pytest.fixture
def env(make_env: Callable[..., gym.Env]) -> gym.Env:
    """A default SnakeAvoid-v0 (with Gymnasium's wrappers: TimeLimit at 200 steps)."""
    return make_env()


@pytest.fixture
def make_vec() -> Iterator[Callable[..., Any]]:
    """Factory for gymnasium.make_vec("SnakeAvoid-v0", num_envs, **kwargs), closed afterwards."""
    made: list[Any] = []

    def factory(num_envs: int, **kwargs: Any) -> Any:
        venv = gym.make_vec("SnakeAvoid-v0", num_envs=num_envs, **kwargs)
        made.append(venv)
        return venv

    yield factory
    for venv in made:
        venv.close()


@pytest.fixture
def collide_scenario() -> dict[str, Any]:
    return copy.deepcopy(COLLIDE_SCENARIO)


@pytest.fixture
def pass_scenario() -> dict[str, Any]:
    return copy.deepcopy(PASS_SCENARIO)


@pytest.fixture
def endless_scenario() -> dict[str, Any]:
    return copy.deepcopy(ENDLESS_SCENARIO)


@pytest.fixture
def no_warnings() -> Iterator[None]:
    """Turn every warning into an error inside the test."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        yield


# ----------------------------------------------------------------------------- mypy stubtest
# stubtest costs ~10 s of CPU; when its test is selected it starts in the background at
# collection time, so it runs on the second core while the other tests run.

STUBTEST_TEST = "test_stub_matches_runtime"
_stubtest: dict[str, Any] = {}


def _start_stubtest() -> None:
    workdir = Path(tempfile.mkdtemp(prefix="snake_stubtest_"))
    out = open(workdir / "output.txt", "w+")
    env = {**os.environ, "MYPY_CACHE_DIR": str(workdir / "mypy_cache")}
    proc = subprocess.Popen(
        [sys.executable, "-m", "mypy.stubtest", "snake_avoid._core"],
        stdout=out,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
        cwd=workdir,
    )
    _stubtest.update(proc=proc, out=out, workdir=workdir)


@pytest.hookimpl(trylast=True)  # after -k / -m deselection
def pytest_collection_modifyitems(session: pytest.Session, config: pytest.Config, items: list[pytest.Item]) -> None:
    if any(item.name == STUBTEST_TEST for item in items):
        _start_stubtest()


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    proc = _stubtest.get("proc")
    if proc is not None:
        if proc.poll() is None:
            proc.kill()  # only the stubtest process this session started
            proc.wait()
        _stubtest["out"].close()
        shutil.rmtree(_stubtest["workdir"], ignore_errors=True)


@pytest.fixture
def stubtest_result() -> tuple[int, str]:
    """(return code, output) of `python -m mypy.stubtest snake_avoid._core`."""
    if "proc" not in _stubtest:
        _start_stubtest()
    proc, out = _stubtest["proc"], _stubtest["out"]
    code = proc.wait(timeout=600)
    out.seek(0)
    return code, out.read()
