"""Train a PPO agent on SnakeAvoid-v0 (stable-baselines3).

    python -m train.ppo --total-timesteps 2000000 --exp-name ppo
    python -m train.ppo --help

Each run writes runs/<env>__<exp>__<seed>__<time>/ with config.yml (the arguments and the
hyperparameters it ran), model.zip, vecnormalize.pkl, best/ (the best model of the periodic
evaluation), TensorBoard logs and evaluations.npz.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import tyro
import yaml

HYPERPARAMS = Path(__file__).with_name("hyperparams.yml")


@dataclass
class Args:
    env_id: str = "SnakeAvoid-v0"
    """Gymnasium id of the environment (a block of the hyperparameter file)."""
    exp_name: str = "ppo"
    """Name of the experiment, part of the run folder's name."""
    seed: int = 1
    """Seed of PPO, of the training envs (seed .. seed + n_envs - 1) and of the evaluation envs."""
    total_timesteps: int = 8_000_000
    """Environment steps to train for."""
    scenario_family: str = "mixed"
    """Scenario family to train on (see snake_avoid.scenarios)."""
    vec_env: str = "native"
    """Vectorisation: native (Rust batch, threaded), subproc (SB3 SubprocVecEnv) or dummy (DummyVecEnv)."""
    n_envs: int | None = None
    """Parallel environments (default: the hyperparameter file's)."""
    num_threads: int = 2
    """Rust threads of the native vector env."""
    torch_threads: int = 1
    """Torch threads (one is fastest for this small MLP on 2 cores)."""
    eval_freq: int = 100_000
    """Evaluate every this many environment steps (0: never)."""
    eval_episodes: int = 200
    """Episodes per periodic evaluation (seeds 10_000 + i, never used in training)."""
    runs_dir: Path = Path("runs")
    """Folder that holds the run folders."""
    hyperparams: Path = HYPERPARAMS
    """YAML file of hyperparameters keyed by env id."""
    progress_bar: bool = True
    """Show a progress bar."""
    device: str = "cpu"
    """Torch device."""
    demos: Path | None = None
    """Demonstrations (.npz of snake_avoid.demonstrations) to clone, instead of collecting them as `pretrain` says."""
    overrides: list[str] = field(default_factory=list)
    """Hyperparameter overrides as key=value (YAML values), e.g. n_steps=64 or pretrain=null."""


def parse_args(argv: list[str] | None = None) -> Args:
    """The Args of a command line (default: sys.argv[1:]); --help prints each field's docstring."""
    return tyro.cli(Args, args=argv, prog="python -m train.ppo", description=__doc__)


def load_hyperparams(args: Args) -> dict[str, Any]:
    params = dict(yaml.safe_load(args.hyperparams.read_text())[args.env_id])
    for item in args.overrides:
        key, _, value = item.partition("=")
        # A dotted key reaches into a block: pretrain.episodes=8.
        *blocks, name = key.split(".")
        target = params
        for block in blocks:
            if not isinstance(target.get(block), dict):
                raise SystemExit(f"unknown hyperparameter block {block!r} in {key!r}")
            inner = dict(target[block])  # a copy: the loaded file's dict stays as read
            target[block] = inner
            target = inner
        if name not in target:
            raise SystemExit(f"unknown hyperparameter {key!r}; known: {sorted(target)}")
        target[name] = yaml.safe_load(value)
    if args.n_envs is not None:
        params["n_envs"] = args.n_envs
    # The env's own registered arguments (v1: its observation), then the file's on top.
    registered = {k: v for k, v in registered_spec(args.env_id).kwargs.items() if k != "scenario_family"}
    if registered:
        params["env_kwargs"] = {**registered, **(params.get("env_kwargs") or {})}
    training_families(params.get("training_families"), int(params["n_envs"]))  # fail before any work
    from snake_avoid.baselines import SEARCH_PLANNERS

    teacher = (params.get("pretrain") or {}).get("teacher", "planner")
    if teacher not in SEARCH_PLANNERS:
        raise SystemExit(f"invalid pretrain.teacher {teacher!r}: allowed {', '.join(SEARCH_PLANNERS)}")
    return params


def linear_schedule(initial: float) -> Callable[[float], float]:
    """SB3 schedule falling linearly from `initial` to 0 over training (progress 1 -> 0)."""
    return lambda progress_remaining: progress_remaining * initial


def schedule(value: Any) -> Any:
    """A hyperparameter value, or `lin_<x>` (the Zoo's notation) for a linear decay from x."""
    if isinstance(value, str) and value.startswith("lin_"):
        return linear_schedule(float(value[4:]))
    return value


def env_kwargs_of(params: dict[str, Any]) -> dict[str, Any]:
    """The env arguments of the hyperparameters (training and periodic evaluation)."""
    return dict(params.get("env_kwargs") or {})


def registered_spec(env_id: str) -> Any:
    """The Gymnasium registration of `env_id` (its kwargs and time limit)."""
    import gymnasium as gym

    import snake_avoid  # noqa: F401  (registers the envs)

    return gym.spec(env_id)


def make_vec_env(
    args: Args, n_envs: int, seed: int, env_kwargs: dict[str, Any], families: list[str] | None = None
) -> Any:
    """The VecEnv of `args.vec_env`; `families` gives each sub-env its scenario family."""
    import gymnasium as gym
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from snake_avoid.sb3 import NativeVecEnv

    families = families or [args.scenario_family] * n_envs
    if args.vec_env == "native":
        limit = registered_spec(args.env_id).max_episode_steps
        threads = args.num_threads
        return NativeVecEnv(
            n_envs, seed=seed, num_threads=threads, scenario_family=families, max_episode_steps=limit, **env_kwargs
        )
    if args.vec_env not in ("subproc", "dummy"):
        raise SystemExit(f"unknown --vec-env {args.vec_env!r}: native, subproc or dummy")

    def env_fn(family: str) -> Callable[[], Any]:
        return lambda: Monitor(gym.make(f"snake_avoid:{args.env_id}", scenario_family=family, **env_kwargs))

    venv = (SubprocVecEnv if args.vec_env == "subproc" else DummyVecEnv)([env_fn(f) for f in families])
    venv.seed(seed)  # sub-env i: seed + i, as SB3's make_vec_env
    return venv


def training_families(weights: dict[str, float] | None, n_envs: int) -> list[str] | None:
    """Per-env scenario families in proportion to `weights` ({family: weight}; env i takes the
    family at (i + 1/2) / n_envs of the cumulative weights). None: all `--scenario-family`."""
    if not weights:
        return None
    names, w = list(weights), np.asarray([float(x) for x in weights.values()])
    if not (np.all(w >= 0) and w.sum() > 0):
        raise SystemExit(f"invalid training_families {weights}: allowed weights >= 0, not all 0")
    edges = np.cumsum(w) / w.sum()
    return [
        names[min(int(np.searchsorted(edges, (i + 0.5) / n_envs, side="right")), len(names) - 1)] for i in range(n_envs)
    ]


def build_model(
    args: Args,
    params: dict[str, Any],
    tensorboard_log: str | None = None,
    wrap: Callable[[Any], Any] = lambda venv: venv,
) -> Any:
    """PPO on VecNormalize(wrap(the training VecEnv)), as the hyperparameters say."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.vec_env import VecNormalize

    p = dict(params)
    n_envs = int(p.pop("n_envs"))
    norm_obs, norm_reward = bool(p.pop("normalize_observations")), bool(p.pop("normalize_rewards"))
    env_kwargs = env_kwargs_of(p)
    p.pop("env_kwargs", None)
    p.pop("pretrain", None)
    families = training_families(p.pop("training_families", None), n_envs)
    policy_kwargs = {"net_arch": p.pop("net_arch"), "log_std_init": p.pop("log_std_init")}
    for key in ("learning_rate", "clip_range"):
        p[key] = schedule(p[key])
    venv = VecNormalize(
        wrap(make_vec_env(args, n_envs, args.seed, env_kwargs, families)), norm_obs=norm_obs, norm_reward=norm_reward
    )
    model = PPO(
        "MlpPolicy",
        venv,
        seed=args.seed,
        device=args.device,
        policy_kwargs=policy_kwargs,
        tensorboard_log=tensorboard_log,
        verbose=0,
        **p,
    )
    if tensorboard_log is None:
        # A logger with no outputs: SB3's default one would make an empty folder
        # <tempdir>/SB3-<time> at every learn().
        model.set_logger(Logger(None, []))
    return model


def train(args: Args) -> Path:
    import torch
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    torch.set_num_threads(args.torch_threads)
    params = load_hyperparams(args)
    run_dir = args.runs_dir / f"{args.env_id}__{args.exp_name}__{args.seed}__{int(time.time())}"
    run_dir.mkdir(parents=True, exist_ok=False)
    config = {
        "args": {k: str(v) if isinstance(v, Path) else v for k, v in dataclasses.asdict(args).items()},
        "hyperparams": params,
        "command": " ".join(["python -m train.ppo", *sys.argv[1:]]),
    }
    (run_dir / "config.yml").write_text(yaml.safe_dump(config, sort_keys=False))

    model = build_model(args, params, tensorboard_log=str(run_dir / "tb"), wrap=EnvTimer)
    venv = model.get_env()
    env_timer = venv.venv  # VecNormalize(EnvTimer(the training VecEnv))
    timing: dict[str, Any] = {}
    if params.get("pretrain"):
        start = time.perf_counter()
        pretrain(model, args, params, run_dir)
        timing["pretrain_seconds"] = time.perf_counter() - start
    callbacks = []
    if args.eval_freq > 0:
        eval_timer = EnvTimer(make_vec_env(args, min(args.eval_episodes, 16), 10_000, env_kwargs_of(params)))
        eval_env = VecNormalize(VecMonitor(eval_timer), norm_obs=venv.norm_obs, norm_reward=False, training=False)
        callbacks.append(
            SyncedEvalCallback(
                eval_env,
                n_eval_episodes=args.eval_episodes,
                eval_freq=max(args.eval_freq // model.n_envs, 1),
                deterministic=True,
                best_model_save_path=str(run_dir / "best"),
                log_path=str(run_dir),
                run_args=args,
                run_params=params,
            )
        )
    env_timer.seconds = 0.0
    start = time.perf_counter()
    model.learn(total_timesteps=args.total_timesteps, callback=callbacks, progress_bar=args.progress_bar)
    elapsed = time.perf_counter() - start
    model.save(run_dir / "model.zip")
    venv.save(str(run_dir / "vecnormalize.pkl"))
    export_policy(model, venv, run_dir / "policy", args, params)
    # Wall time inside the training VecEnv, and inside the periodic evaluation's; env_share is of
    # the whole PPO time, the periodic evaluation included.
    timing.update(
        ppo_seconds=elapsed,
        timesteps=int(model.num_timesteps),
        env_seconds=env_timer.seconds,
        env_share=env_timer.seconds / elapsed,
    )
    if args.eval_freq > 0:
        timing["eval_env_seconds"] = eval_timer.seconds
    timing["wall_seconds"] = timing.get("pretrain_seconds", 0.0) + elapsed
    (run_dir / "timing.yml").write_text(yaml.safe_dump(timing))
    print(f"trained {model.num_timesteps} steps in {timing['wall_seconds']:.0f} s -> {run_dir}")
    return run_dir


def pretrain(model: Any, args: Args, params: dict[str, Any], run_dir: Path) -> None:
    """Clone planner demonstrations into `model` (train/bc.py): `args.demos`, or `episodes`
    collected on the training families' scenarios (seeds from the block's `seed`, disjoint from
    the evaluation seeds), with the block's `perturb` noise (DART), saved as run_dir/demos.npz.
    Then the block's `dagger` rounds, if any: the clone drives `episodes` fresh training scenarios
    per round, the planner relabels every `every`-th state, and the clone is fit again (the
    relabelled states saved as run_dir/relabelled.npz). The fits go to run_dir/pretrain.yml."""
    from snake_avoid.baselines import search_planner
    from snake_avoid.demonstrations import Demonstrations, collect
    from train import bc

    block = dict(params["pretrain"])
    episodes, seed = int(block.pop("episodes")), int(block.pop("seed"))
    perturb = float(block.pop("perturb", 0.0) or 0.0)
    dagger = dict(block.pop("dagger", None) or {})
    planner = search_planner(str(block.pop("teacher", "planner")), **dict(block.pop("planner", None) or {}))
    config = bc.CloneConfig(**block)
    if args.demos is not None:
        demos = Demonstrations.load(args.demos)
    else:
        demos = collect(
            planner,
            training_scenarios(args, params, episodes, seed),
            env_kwargs_of(params),
            perturb=perturb,
            env_id=args.env_id,
            seed=seed,
        )
        demos.save(run_dir / "demos.npz")
    kept = demos.successful()
    losses = bc.clone(model, kept, config, seed=args.seed)
    record: dict[str, Any] = {
        "demonstrated_episodes": len(demos.success),
        "successful_episodes": len(kept.success),
        "cloned_steps": len(kept),
        "teacher": planner.name,
        "planner_budget": dataclasses.asdict(planner.budget),
        **losses,
    }
    print(f"cloned {len(kept)} steps of {len(kept.success)} successful demonstrations: {losses}", flush=True)
    relabelled: list[Demonstrations] = []
    aggregate = None
    for r in range(int(dagger.get("rounds", 0))):
        scenarios = training_scenarios(args, params, int(dagger["episodes"]), int(dagger["seed"]) + 1000 * r)
        learner = LivePolicy(model, model.get_vec_normalize_env())
        relabelled.append(
            collect(
                learner,
                scenarios,
                env_kwargs_of(params),
                expert=planner,
                every=int(dagger["every"]),
                env_id=args.env_id,
            )
        )
        aggregate = Demonstrations.concatenate(relabelled)
        losses = bc.clone(model, kept, config, seed=args.seed, relabelled=aggregate)
        round_record = {
            "learner_success": float(relabelled[-1].success.mean()),
            "relabelled_states": len(aggregate),
            **losses,
        }
        record[f"dagger_round_{r + 1}"] = round_record
        print(f"DAgger round {r + 1}: {round_record}", flush=True)
    if aggregate is not None:
        aggregate.save(run_dir / "relabelled.npz")
    (run_dir / "pretrain.yml").write_text(yaml.safe_dump(record, sort_keys=False))


def training_scenarios(args: Args, params: dict[str, Any], episodes: int, seed: int) -> list[Any]:
    """`episodes` scenarios spread over the training envs' families (env i's draw from seed + i)."""
    from snake_avoid.scenarios import draw_set

    families = training_families(params.get("training_families"), int(params["n_envs"])) or [args.scenario_family]
    counts = np.bincount(np.arange(episodes) % len(families), minlength=len(families))
    return [
        s
        for i, (family, count) in enumerate(zip(families, counts, strict=True))
        for s in draw_set(family, int(count), seed + i)
    ]


def _synced_eval_callback() -> type:
    """EvalCallback that copies the training VecNormalize statistics into the eval env before
    evaluating and saves them beside the best model."""
    from stable_baselines3.common.callbacks import EvalCallback
    from stable_baselines3.common.vec_env import sync_envs_normalization

    class SyncedEvalCallbackImpl(EvalCallback):
        def _on_training_start(self) -> None:
            super()._on_training_start()
            self._on_step()  # n_calls = 0: evaluate the starting policy (the clone, if pretrained)

        def _on_step(self) -> bool:
            if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
                sync_envs_normalization(self.training_env, self.eval_env)
            best_before = self.best_mean_reward
            result = super()._on_step()
            if self.best_mean_reward > best_before and self.best_model_save_path is not None:
                best = Path(self.best_model_save_path)
                normalizer = self.model.get_vec_normalize_env()
                normalizer.save(str(best / "vecnormalize.pkl"))
                export_policy(self.model, normalizer, best / "policy", self.run_args, self.run_params)
            return result

    return SyncedEvalCallbackImpl


def SyncedEvalCallback(*a: Any, run_args: Args, run_params: dict[str, Any], **kw: Any) -> Any:  # noqa: N802
    """A class factory: the callback, which also exports the best model as a policy folder."""
    callback = _synced_eval_callback()(*a, **kw)
    callback.run_args, callback.run_params = run_args, run_params
    return callback


class LivePolicy:
    """The policy being trained, acting deterministically (for DAgger's relabelled episodes)."""

    def __init__(self, model: Any, normalizer: Any) -> None:
        self.model, self.normalizer = model, normalizer

    def reset(self, env: Any) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        action, _ = self.model.predict(self.normalizer.normalize_obs(obs[None]), deterministic=True)
        return np.asarray(action[0])


def export_policy(model: Any, normalizer: Any, folder: Path, args: Args, params: dict[str, Any]) -> None:
    """The policy folder of `model` (snake_avoid.policy): the env it acts in is the training env
    without the reward weights, which shape training only."""
    from snake_avoid.policy import export

    kwargs = {k: v for k, v in env_kwargs_of(params).items() if not k.startswith("reward_") and k != "clearance_margin"}
    export(model, normalizer, folder, args.env_id, kwargs, seed=args.seed, exp_name=args.exp_name)


def _env_timer() -> type:
    """VecEnvWrapper that adds up the wall time spent inside the VecEnv it wraps (reset,
    step_async, step_wait) in `seconds`."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class EnvTimerImpl(VecEnvWrapper):
        def __init__(self, venv: Any) -> None:
            super().__init__(venv)
            self.seconds = 0.0

        def _timed(self, fn: Callable[..., Any], *a: Any) -> Any:
            start = time.perf_counter()
            try:
                return fn(*a)
            finally:
                self.seconds += time.perf_counter() - start

        def reset(self) -> Any:
            return self._timed(self.venv.reset)

        def step_async(self, actions: Any) -> None:
            self._timed(self.venv.step_async, actions)

        def step_wait(self) -> Any:
            return self._timed(self.venv.step_wait)

    return EnvTimerImpl


def EnvTimer(venv: Any) -> Any:  # noqa: N802 - a class factory
    return _env_timer()(venv)


def main(argv: list[str] | None = None) -> None:
    train(parse_args(argv))


if __name__ == "__main__":
    main()
