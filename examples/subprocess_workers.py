"""SnakeAvoid in worker processes, with the package imported only through the env id.

    python examples/subprocess_workers.py --steps 200

`"snake_avoid:SnakeAvoid-v0"` makes Gymnasium import `snake_avoid` (which registers the envs)
wherever the env is made, so worker processes started with "spawn" need no import of their own:
Gymnasium's AsyncVectorEnv of single envs, then Stable-Baselines3's SubprocVecEnv training PPO.
(The native vector env, `gym.make_vec("SnakeAvoid-v0", num_envs=N)`, steps N sub-envs in one
process on threads and is usually faster; processes suit envs wrapped in Python.)
"""

from __future__ import annotations

import argparse

import gymnasium as gym

ENV_ID = "snake_avoid:SnakeAvoid-v0"


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=200, help="vector steps of each part")
    p.add_argument("--num-envs", type=int, default=2)
    args = p.parse_args(argv)

    # Gymnasium: an AsyncVectorEnv of single envs, one process each.
    envs = gym.make_vec(ENV_ID, num_envs=args.num_envs, vectorization_mode="async", vector_kwargs={"context": "spawn"})
    envs.reset(seed=0)
    envs.action_space.seed(0)
    ended = 0
    for _ in range(args.steps):
        _, _, terminated, truncated, _ = envs.step(envs.action_space.sample())
        ended += int((terminated | truncated).sum())
    envs.close()
    print(f"AsyncVectorEnv: {args.steps} steps of {args.num_envs} workers, {ended} episodes ended")

    # Stable-Baselines3: PPO on a SubprocVecEnv of single envs.
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    venv = make_vec_env(
        ENV_ID, n_envs=args.num_envs, seed=0, vec_env_cls=SubprocVecEnv, vec_env_kwargs={"start_method": "spawn"}
    )
    model = PPO("MlpPolicy", venv, n_steps=max(8, min(256, args.steps)), batch_size=8, seed=0)
    model.learn(args.steps * args.num_envs)
    venv.close()
    print(f"SubprocVecEnv: PPO trained {model.num_timesteps} steps")


if __name__ == "__main__":
    main()
