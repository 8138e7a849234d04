"""Frames and videos: the follow camera shows the body and more than a body length of course
ahead, the wide view the whole course; the native vector env's frames are the single env's;
videos recorded through Gymnasium's RecordVideo (single and vector), SB3's VecVideoRecorder and
`training_env.render()`; frame timing (GIFs, the "human" window)."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from helpers import random_actions

from snake_avoid import InvalidParameterError
from snake_avoid.env import FOLLOW_SPAN, body_length
from snake_avoid.vector import SnakeAvoidVectorEnv

# The renderer's colours (rust/snake_core/src/render.rs): links, head link, links in contact;
# obstacles, an obstacle touched.
BODY = [(40, 110, 200), (20, 90, 60), (220, 30, 30)]
OBSTACLE = [(120, 110, 100), (200, 60, 50)]


def pixels_of(frame: np.ndarray, colours: list[tuple[int, int, int]], tol: int = 30) -> np.ndarray:
    """Bool image: the pixels within `tol` of one of `colours` in every channel."""
    f = frame.astype(int)
    return np.any([np.all(np.abs(f - np.array(c)) <= tol, axis=-1) for c in colours], axis=0)


def read_video(path: Path) -> tuple[int, tuple[int, ...], float]:
    """(frame count, frame shape, fps) of a video file."""
    import imageio.v2 as imageio

    reader = imageio.get_reader(path)
    try:
        frames = [f for f in reader]
        return len(frames), frames[0].shape, float(reader.get_meta_data()["fps"])
    finally:
        reader.close()


@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [("SnakeAvoid-v0", {}), ("SnakeAvoid-v1", {}), ("SnakeAvoid-v0", {"n": 6, "l": 0.3, "scenario_family": "open"})],
    ids=["v0", "v1", "short-robot"],
)
def test_follow_camera_shows_the_body_and_a_body_length_ahead(env_id: str, kwargs: dict[str, Any]) -> None:
    env = gym.make(env_id, render_mode="rgb_array", **kwargs)
    core = env.unwrapped
    length = body_length(core._config)
    env.reset(seed=2)
    frames = 0
    for a in random_actions(7, 60):
        frame = env.render()
        assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8
        rows = np.flatnonzero(pixels_of(frame, BODY, tol=20).any(axis=1))
        assert rows.size, "no body in the frame"
        px_per_m = 480 / (FOLLOW_SPAN * length)
        # Head at the top of the body (the robot crawls up the frame), tail inside the bottom edge.
        assert rows[0] >= length * px_per_m, (rows[0], length * px_per_m)
        assert rows[-1] <= 480 - 3, rows[-1]
        frames += 1
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    assert frames == 60


def test_scenario_view_shows_the_whole_course(make_env: Callable[..., gym.Env]) -> None:
    env = make_env(render_mode="rgb_array", render_view="scenario", scenario_family="slalom")
    core = env.unwrapped
    env.reset(seed=1)
    for step in range(40):
        frame = env.render()
        assert frame.shape == (480, 480, 3)
        far = max(o.y + o.half_extents()[1] for o in core.scenario.obstacles)
        span = far + 2.2 * body_length(core._config)
        px_per_m = 480 / span
        centre = 0.5 * far  # the still camera's centre: halfway along the course (+- the body's offset)
        obstacles = pixels_of(frame, OBSTACLE, tol=10)
        for o in core.scenario.obstacles:
            row = 240 - (o.y - centre) * px_per_m
            col = 240 + o.x * px_per_m
            window = obstacles[int(row) - 8 : int(row) + 9, int(col) - 3 : int(col) + 4]
            assert window.any(), (step, o)
        assert pixels_of(frame, BODY, tol=20).any()
        _, _, terminated, _, _ = env.step(np.array([0.0, 0.0, -1.0]))
        if terminated:
            break
    # The view and size can be changed per frame, and in any render mode.
    assert core.frame("scenario", (240, 720)).shape == (720, 240, 3)
    assert core.frame(30.0).shape == (480, 480, 3)


def test_vector_frames_are_the_single_envs_and_render_returns_them_all(make_vec: Callable[..., Any]) -> None:
    venv = make_vec(3, render_mode="rgb_array", render_size=(320, 240))
    singles = [gym.make("SnakeAvoid-v0", render_mode="rgb_array", render_size=(320, 240)) for _ in range(3)]
    venv.reset(seed=8)
    for i, env in enumerate(singles):
        env.reset(seed=8 + i)
    for a in random_actions(3, 5, (3, 3)):
        venv.step(a)
        for i, env in enumerate(singles):
            env.step(a[i])
    frames = venv.render()
    assert isinstance(frames, tuple) and len(frames) == 3  # as Gymnasium's vector envs: one per sub-env
    assert all(f.shape == (240, 320, 3) for f in frames)
    for i, env in enumerate(singles):
        np.testing.assert_array_equal(frames[i], env.render())
        for view in ("scenario", 25.0):
            np.testing.assert_array_equal(venv.frame(i, view), env.unwrapped.frame(view))
    assert [f.shape for f in venv.get_images([2])] == [(240, 320, 3)]
    assert make_vec(1).render() is None


def test_render_arguments_are_checked() -> None:
    for kwargs, name in [
        ({"render_view": "top"}, "render_view"),
        ({"render_view": 0.1}, "render_view"),
        ({"render_view": True}, "render_view"),
        ({"render_size": (480,)}, "render_size"),
        ({"render_size": (8, 480)}, "render_size"),
        ({"render_size": (480.0, 480)}, "render_size"),
    ]:
        with pytest.raises(InvalidParameterError, match=name):
            gym.make("SnakeAvoid-v0", **kwargs)
        with pytest.raises(InvalidParameterError, match=name):
            SnakeAvoidVectorEnv(num_envs=2, **kwargs)
    with pytest.raises(InvalidParameterError, match="render_view"):
        gym.make("SnakeAvoid-v0").unwrapped.frame("top")


def test_human_window_keeps_the_frame_rate(make_env: Callable[..., gym.Env]) -> None:
    env = make_env(render_mode="human")  # SDL's dummy video driver (conftest)
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(4):
        env.step(np.zeros(3))  # renders each step
    fps = env.metadata["render_fps"]
    assert time.perf_counter() - start >= 3 / fps * 0.9  # four frames are three intervals apart


def test_evaluation_gifs_have_the_frame_rate(tmp_path: Path) -> None:
    """imageio's GIF duration is in milliseconds: 1000 / render_fps a frame."""
    from PIL import Image

    from snake_avoid.evaluation import run_policy
    from snake_avoid.scenarios import draw_set

    run_policy("no_switch", draw_set("open", 1, 3), "SnakeAvoid-v0", {}, None, out=tmp_path, videos=1, use_cache=False)
    (gif,) = (tmp_path / "videos").glob("*.gif")
    with Image.open(gif) as im:
        durations = []
        for k in range(min(im.n_frames, 5)):
            im.seek(k)
            durations.append(im.info["duration"])
    assert durations == [1000 // gym.make("SnakeAvoid-v0").metadata["render_fps"]] * len(durations)


# ----------------------------------------------------------------------------- videos


def test_record_video_on_the_single_env(tmp_path: Path) -> None:
    pytest.importorskip("moviepy")
    env = gym.wrappers.RecordVideo(
        gym.make("SnakeAvoid-v0", render_mode="rgb_array"), str(tmp_path / "videos"), episode_trigger=lambda e: True
    )
    env.reset(seed=0)
    for _ in range(8):
        env.step(np.zeros(3))
    env.close()
    (video,) = (tmp_path / "videos").glob("*.mp4")
    count, shape, fps = read_video(video)
    assert count >= 8 and shape == (480, 480, 3) and fps == 20


def test_record_video_on_the_native_vector_env(tmp_path: Path, make_vec: Callable[..., Any]) -> None:
    pytest.importorskip("moviepy")
    from gymnasium.wrappers.vector import RecordVideo

    venv = RecordVideo(
        make_vec(4, render_mode="rgb_array", render_size=(160, 160)),
        str(tmp_path / "videos"),
        step_trigger=lambda s: s == 0,
        video_length=6,
    )
    venv.reset(seed=0)
    for a in random_actions(0, 8, (4, 3)):
        venv.step(a)
    venv.close()
    (video,) = (tmp_path / "videos").glob("*.mp4")
    count, shape, _ = read_video(video)
    assert count >= 6 and shape == (320, 320, 3)  # the four frames tiled 2 x 2


def test_sb3_vec_video_recorder_and_training_env_render(tmp_path: Path) -> None:
    pytest.importorskip("moviepy")
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecVideoRecorder

    from snake_avoid.sb3 import NativeVecEnv

    venv = VecVideoRecorder(
        NativeVecEnv(2, seed=0, render_mode="rgb_array", render_size=(160, 160)),
        str(tmp_path),
        record_video_trigger=lambda step: step == 0,
        video_length=6,
    )
    venv.reset()
    for a in random_actions(1, 8, (2, 3)):
        venv.step(a)
    venv.close()
    (video,) = tmp_path.glob("*.mp4")
    count, shape, fps = read_video(video)
    assert count >= 6 and shape == (320, 160, 3) and fps == 20  # SB3 tiles two frames one above the other

    class Frames(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.frames: list[Any] = []

        def _on_step(self) -> bool:
            self.frames.append(self.training_env.render())
            return True

    callback = Frames()
    model = PPO("MlpPolicy", NativeVecEnv(2, seed=0, render_mode="rgb_array"), n_steps=4, batch_size=8, device="cpu")
    model.learn(8, callback=callback)
    assert callback.frames and all(f.shape == (960, 480, 3) for f in callback.frames)
