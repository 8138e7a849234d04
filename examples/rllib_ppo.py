"""One iteration of RLlib's PPO on SnakeAvoid-v0, each env runner stepping a native vector env.

    python examples/rllib_ppo.py                     # a local Ray of 2 CPUs
    python examples/rllib_ppo.py --address HOST:6379 # an existing cluster (`ray start --head`)

RLlib pins an older gymnasium than the project's tests use: `.ci/rllib_example.sh` runs this
script in a virtualenv of its own. The env reaches RLlib's worker processes through
`snake_avoid.ray.env_creator`, which imports snake_avoid in the worker (registering the envs);
see docs/distributed.md.
"""

from __future__ import annotations

import argparse
import time

import ray
from ray.rllib.algorithms.ppo import PPOConfig

from snake_avoid.ray import register_rllib_env


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--address", default=None, help="a Ray cluster's address (default: a local Ray)")
    p.add_argument("--iterations", type=int, default=1, help="training iterations")
    p.add_argument("--num-envs", type=int, default=4, help="sub-envs of each env runner's native vector env")
    p.add_argument("--batch", type=int, default=400, help="env steps per training iteration")
    args = p.parse_args(argv)

    ray.init(address=args.address, num_cpus=2 if args.address is None else None, include_dashboard=False)
    name = register_rllib_env()
    config = (
        PPOConfig()
        .environment(name, env_config={"scenario_family": "mixed"})
        .env_runners(
            num_env_runners=1,
            num_envs_per_env_runner=args.num_envs,
            gym_env_vectorize_mode="vector_entry_point",  # the creator returns the native vector env
            rollout_fragment_length=args.batch // args.num_envs,
        )
        .training(train_batch_size_per_learner=args.batch, minibatch_size=args.batch // 4, num_epochs=1, lr=3e-4)
        .rl_module(model_config={"fcnet_hiddens": [64, 64]})
        .debugging(seed=0)
    )
    algo = config.build_algo()
    try:
        # Each remote env runner steps SnakeAvoid's native vector env, made by the creator there.
        kinds = algo.env_runner_group.foreach_env_runner(
            lambda runner: type(runner.env.unwrapped).__name__, local_env_runner=False
        )
        print(f"rllib_ppo: env runners step {kinds}", flush=True)
        if kinds != ["SnakeAvoidVectorEnv"]:
            raise SystemExit(f"rllib_ppo: expected one env runner with SnakeAvoidVectorEnv, got {kinds}")
        for i in range(args.iterations):
            start = time.perf_counter()
            result = algo.train()
            runners = result.get("env_runners", {})
            steps = runners.get("num_env_steps_sampled_lifetime", "?")
            ret = runners.get("episode_return_mean", float("nan"))
            print(
                f"rllib_ppo: iteration {i + 1}: {steps} env steps sampled, episode return mean {ret}, "
                f"{time.perf_counter() - start:.1f} s",
                flush=True,
            )
    finally:
        algo.stop()
        ray.shutdown()


if __name__ == "__main__":
    main()
