"""Stable-Baselines3 SAC on SnakeAvoid's native vector env, recording videos while it trains.

    python examples/sb3_sac.py --total-timesteps 50000 --out sb3_sac_out

SAC learns off-policy from a replay buffer, one gradient step per vector step by default;
`VecVideoRecorder` records the tiled frames of the sub-envs every `--video-every` steps.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from stable_baselines3 import SAC
from stable_baselines3.common.vec_env import VecVideoRecorder

from snake_avoid.sb3 import NativeVecEnv


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--total-timesteps", type=int, default=50_000)
    p.add_argument("--num-envs", type=int, default=4)
    p.add_argument("--video-every", type=int, default=5_000, help="vector steps between recordings")
    p.add_argument("--video-length", type=int, default=100, help="frames per video")
    p.add_argument("--out", type=Path, default=Path("sb3_sac_out"), help="folder of the videos and the model")
    args = p.parse_args(argv)

    venv = VecVideoRecorder(
        NativeVecEnv(args.num_envs, seed=0, render_mode="rgb_array", render_size=(240, 240)),
        str(args.out / "videos"),
        record_video_trigger=lambda step: step % args.video_every == 0,
        video_length=args.video_length,
        name_prefix="sac",
    )
    model = SAC("MlpPolicy", venv, learning_starts=min(1_000, args.total_timesteps // 2), seed=0, verbose=1)
    model.learn(args.total_timesteps)
    model.save(args.out / "sac_snake_avoid")
    venv.close()
    print(f"videos in {args.out / 'videos'}")


if __name__ == "__main__":
    main()
