"""The recipes in examples/ run: each for a few steps, in a process of its own, from a folder
outside the repository (RLlib's, examples/rllib_ppo.py, runs in .ci/rllib_example.sh). And the
package as a user installs it: its version (one source, Cargo's), and a built wheel installed in
a fresh virtualenv runs the usage recipe (`SNAKE_AVOID_WHEEL`: the wheel or its folder)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import zipfile
from importlib import metadata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"

# (script, its arguments for a short run, files it must write under the working folder)
RUNS = {
    "cleanrl_ppo": (["--total-timesteps", "64", "--num-envs", "4", "--num-steps", "16"], []),
    "sb3_ppo": (
        ["--total-timesteps", "32", "--num-envs", "2", "--video-length", "4", "--out", "out"],
        ["out/ppo_snake_avoid.zip", "out/videos/ppo-step-0-to-step-4.mp4"],
    ),
    "sb3_sac": (
        ["--total-timesteps", "32", "--num-envs", "2", "--video-length", "4", "--out", "out"],
        ["out/sac_snake_avoid.zip", "out/videos/sac-step-0-to-step-4.mp4"],
    ),
    "subprocess_workers": (["--steps", "8"], []),
}


def test_every_recipe_is_run_here() -> None:
    assert {p.stem for p in EXAMPLES.glob("*.py")} - {"rllib_ppo"} == set(RUNS)


@pytest.mark.parametrize("name", sorted(RUNS))
def test_example_runs_a_few_steps(name: str, tmp_path: Path) -> None:
    if name.startswith("sb3"):
        pytest.importorskip("moviepy")
    args, outputs = RUNS[name]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    done = subprocess.run(
        [sys.executable, str(EXAMPLES / f"{name}.py"), *args],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    for out in outputs:
        assert (tmp_path / out).is_file() and (tmp_path / out).stat().st_size > 0, out
    if name == "subprocess_workers":
        assert "AsyncVectorEnv: 8 steps" in done.stdout and "SubprocVecEnv: PPO trained" in done.stdout
    if name == "cleanrl_ppo":
        assert "iteration 1: 64 steps" in done.stdout
    if name == "sb3_ppo":
        assert "evaluation: return" in done.stdout and "Monitor" not in done.stderr


# ----------------------------------------------------------------------------- the installed package


def cargo_version() -> str:
    text = (ROOT / "Cargo.toml").read_text()
    match = re.search(r'^\[workspace\.package\][^\[]*?^version = "([^"]+)"', text, re.M | re.S)
    assert match, "Cargo.toml has no [workspace.package] version"
    return match.group(1)


def test_version_has_one_source() -> None:
    import snake_avoid

    assert snake_avoid.__version__ == metadata.version("snake_avoid") == cargo_version()
    assert 'version = "' not in (ROOT / "pyproject.toml").read_text().split("[project]")[1].split("\n[")[0]


# What a user runs after `pip install snake_avoid` (the README's usage, both envs, both vector
# paths), from outside the repository.
USAGE = """
import importlib.metadata, importlib.resources, json, sys
import gymnasium as gym
import numpy as np
import snake_avoid
assert "site-packages" in snake_avoid.__file__, snake_avoid.__file__
assert snake_avoid.__version__ == importlib.metadata.version("snake_avoid")
shipped = importlib.resources.files("snake_avoid") / "shipped"
assert json.loads((shipped / "handtuned.json").read_text()) and (shipped / "ppo_v0" / "policy.json").is_file()
assert (shipped / "ppo_v1" / "MODEL_CARD.md").is_file() and (shipped / "ppo_v1" / "failure_wall.png").is_file()
assert (importlib.resources.files("snake_avoid") / "py.typed").is_file()
for env_id in ("SnakeAvoid-v0", "SnakeAvoid-v1"):
    env = gym.make(env_id, render_mode="rgb_array")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs) and env.render().shape == (480, 480, 3)
    venv = gym.make_vec(env_id, num_envs=4)
    venv.reset(seed=0)
    assert venv.step(np.zeros((4, 3)))[0].shape == (4, env.observation_space.shape[0])
env = gym.make("snake_avoid:SnakeAvoid-v0")
print("usage ok", snake_avoid.__version__)
"""


def test_built_wheel_installs_in_a_fresh_venv_and_runs(tmp_path: Path) -> None:
    """`maturin build --release` gives one abi3 wheel for every CPython >= 3.10 that holds the
    shipped policy, the hand-tuned constants, py.typed, the stub and the licence; pip installs it
    in a virtualenv without Rust and the usage recipe runs. SNAKE_AVOID_WHEEL names a wheel (or its
    folder) built already; without it the test builds one."""
    given = os.environ.get("SNAKE_AVOID_WHEEL")
    if not given:
        out = tmp_path / "wheel"
        # maturin's script beside this interpreter (the test extra installs it), else on PATH.
        maturin = shutil.which("maturin", path=str(Path(sys.executable).parent)) or shutil.which("maturin")
        assert maturin is not None, "maturin is not installed (the test extra has it)"
        built = subprocess.run(
            [maturin, "build", "--release", "--out", str(out)],
            cwd=Path(__file__).resolve().parents[1], capture_output=True, text=True, timeout=1200,
        )  # fmt: skip
        assert built.returncode == 0, built.stderr[-3000:]
        given = str(out)
    path = Path(given)
    wheels = sorted(path.glob("snake_avoid-*.whl")) if path.is_dir() else [path]
    assert len(wheels) == 1, wheels
    wheel = wheels[0]
    assert re.search(r"-cp310-abi3-[^-]+\.whl$", wheel.name), wheel.name
    names = set(zipfile.ZipFile(wheel).namelist())
    for needed in (
        "snake_avoid/_core.pyi",
        "snake_avoid/py.typed",
        "snake_avoid/shipped/handtuned.json",
        "snake_avoid/shipped/ppo_v0/policy.json",
        "snake_avoid/shipped/ppo_v0/weights.pt",
        "snake_avoid/shipped/ppo_v0/normalization.npz",
    ):
        assert needed in names, needed
    assert any(n.endswith(".abi3.so") or n.endswith(".pyd") for n in names)
    assert any(re.search(r"\.dist-info/(licenses/)?LICENSE$", n) for n in names), "no LICENSE in the wheel"
    assert f"snake_avoid-{cargo_version()}-" in wheel.name
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    python = venv / "bin" / "python"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    subprocess.run([str(python), "-m", "pip", "install", "--quiet", str(wheel)], check=True, env=env, timeout=900)
    done = subprocess.run(
        [str(python), "-c", USAGE], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert f"usage ok {cargo_version()}" in done.stdout
