"""Stable-Baselines3 PPO on SnakeAvoid's native vector env, recording videos while it trains.

    python examples/sb3_ppo.py --total-timesteps 100000 --out sb3_ppo_out

`NativeVecEnv` is an SB3 `VecEnv` whose sub-envs all step in Rust; `VecVideoRecorder` records
the tiled frames of the sub-envs (`render_mode="rgb_array"`) to mp4 every `--video-every` steps.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from stable_baselines3 import PPO
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecVideoRecorder

from snake_avoid.sb3 import NativeVecEnv


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--total-timesteps", type=int, default=100_000)
    p.add_argument("--num-envs", type=int, default=8)
    p.add_argument("--video-every", type=int, default=5_000, help="vector steps between recordings")
    p.add_argument("--video-length", type=int, default=100, help="frames per video")
    p.add_argument("--out", type=Path, default=Path("sb3_ppo_out"), help="folder of the videos and the model")
    args = p.parse_args(argv)

    venv = NativeVecEnv(args.num_envs, seed=0, render_mode="rgb_array", render_size=(240, 240))
    venv = VecVideoRecorder(
        venv,
        str(args.out / "videos"),
        record_video_trigger=lambda step: step % args.video_every == 0,
        video_length=args.video_length,
        name_prefix="ppo",
    )
    n_steps = min(256, max(8, args.total_timesteps // args.num_envs))
    batch_size = min(64, n_steps * args.num_envs)
    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=batch_size, seed=0, verbose=1)
    model.learn(args.total_timesteps)
    model.save(args.out / "ppo_snake_avoid")
    venv.close()  # writes the video being recorded

    # The adapter counts as Monitor-wrapped (its infos carry `episode`): no warning here.
    mean, std = evaluate_policy(model, NativeVecEnv(4, seed=1000), n_eval_episodes=4)
    print(f"evaluation: return {mean:.2f} +- {std:.2f}; videos in {args.out / 'videos'}")


if __name__ == "__main__":
    main()
