"""Sweep train/ppo.py's training over seeds and a search space, as Ray Tune trials (`pip install
".[train,ray]"`).

    python -m train.sweep --config train/sweeps/seeds.yml
    python -m train.sweep --config train/sweeps/seeds.yml --resume     # continue an interrupted sweep
    python -m train.sweep --config sweep.yml --address HOST:6379       # on an existing cluster

Each trial is `python -m train.ppo` with the trial's arguments (the same `train.ppo.train`, its
command line recorded in config.yml), in a run folder of its own under
<runs_dir>/<name>/runs/, with a plain run's artifacts. After every periodic evaluation the trial
reports the evaluation's success rate (`success`) to Tune, and the ASHA scheduler stops the
trials that trail at its rungs; a stopped trial's run folder holds the model, normalisation and
policy folder of its last evaluation (saved at each), best/, evaluations.npz and the TensorBoard
logs, not timing.yml. A trial reserves the CPUs it uses, its torch threads plus its env threads
(`resources`), and runs with both set. The summary, one row per trial (config, validation success
of the last and best periodic evaluation, steps, training and trial wall time, status, run folder), is written to
<runs_dir>/<name>/summary.csv and summary.json and printed.

The sweep file (YAML; every key but `name` optional):

    name: seeds                    # the sweep's folder: <runs_dir>/<name>
    runs_dir: runs/sweeps          # relative to the working folder
    seeds: [1, 2, 3]               # a grid over train.ppo's --seed
    args:                          # train.ppo's arguments for every trial (fields of train.ppo.Args)
      total_timesteps: 2000000
      eval_freq: 100000
    search_space:                  # hyperparameters (dotted keys into hyperparams.yml, as --overrides),
      learning_rate: {grid: [lin_1.0e-4, lin_3.0e-4]}   # every value, crossed with the seeds
      ent_coef: {uniform: [0.0, 0.01]}                  # drawn per trial
      n_epochs: {choice: [3, 5]}                        # drawn per trial
      gamma: 0.995                                      # a plain value: fixed
    num_samples: 1                 # trials per grid point (each with its own draws)
    resources: {torch_threads: 1, num_threads: 1}       # per trial; it reserves their sum of CPUs
    scheduler:                     # ASHA on `success` over env steps (null: none)
      grace_period: 500000         # steps before a trial can be stopped
      reduction_factor: 2
    max_concurrent_trials: null    # default: as many as the CPUs allow

`--resume` continues the sweep in <runs_dir>/<name> from Tune's checkpoint of it: finished and
stopped trials are kept, trials that had not started start, and trials cut off mid-training
(train.ppo has no mid-run checkpoint) start again in a new run folder (the one cut off is kept,
renamed <run>.interrupted). An interrupted sweep exits with status 1 and says so. A bad sweep
file ends with a message naming the key.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import sys
import time
import typing
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from unittest import mock

import numpy as np
import tyro
import yaml

from train import ppo

TOP_KEYS = ("name", "runs_dir", "seeds", "args", "search_space", "num_samples", "resources", "scheduler")
TOP_KEYS += ("max_concurrent_trials",)
DISTRIBUTIONS = ("grid", "choice", "uniform", "loguniform")
SCHEDULER_KEYS = ("grace_period", "reduction_factor", "max_t")
RESOURCE_KEYS = ("torch_threads", "num_threads")
#: train.ppo arguments the sweep sets itself.
SET_BY_SWEEP = {
    "seed": "seeds",
    "runs_dir": "runs_dir",
    "exp_name": "name",
    "torch_threads": "resources",
    "num_threads": "resources",
    "progress_bar": "(always off in a trial)",
}
METRIC = "success"
TIME_ATTR = "timesteps"
SUMMARY_COLUMNS = ("trial", "seed", "config", "success", "best_success", "timesteps", "train_seconds", "trial_seconds")
SUMMARY_COLUMNS += ("status", "run")


class SweepError(ValueError):
    """A bad sweep file, or a sweep that cannot start or resume."""


@dataclass
class Sweep:
    """A checked sweep file."""

    path: Path
    name: str
    runs_dir: Path
    seeds: list[int]
    args: dict[str, Any]
    search_space: dict[str, Any]
    num_samples: int = 1
    torch_threads: int = 1
    num_threads: int = 1
    scheduler: dict[str, Any] | None = field(default_factory=dict)
    max_concurrent_trials: int | None = None

    @property
    def folder(self) -> Path:
        return (self.runs_dir / self.name).resolve()

    def cpus(self) -> int:
        """CPUs a trial reserves: its torch threads plus its env threads (the native env's Rust
        threads, DummyVecEnv's one, SubprocVecEnv's processes)."""
        vec_env = self.args.get("vec_env", "native")
        if vec_env == "native":
            env_threads = self.num_threads
        elif vec_env == "subproc":
            env_threads = int(self.args.get("n_envs") or ppo.load_hyperparams(self.base_args(1))["n_envs"])
        else:
            env_threads = 1
        return self.torch_threads + env_threads

    def argv(self, seed: int, hyperparams: dict[str, Any], trial: str) -> list[str]:
        """train.ppo's command line of a trial."""
        argv: list[str] = []
        fixed = {
            **self.args,
            "seed": seed,
            "runs_dir": str(self.folder / "runs"),
            "exp_name": f"{self.name}-{trial}",
            "torch_threads": self.torch_threads,
            "num_threads": self.num_threads,
            "progress_bar": False,
        }
        overrides = list(fixed.pop("overrides", []))
        for key, value in fixed.items():
            flag = "--" + key.replace("_", "-")
            if isinstance(value, bool):
                argv.append(flag if value else "--no-" + key.replace("_", "-"))
            elif value is not None:
                argv += [flag, str(value)]
        overrides += [f"{k}={json.dumps(v)}" for k, v in hyperparams.items()]
        if overrides:
            argv += ["--overrides", *overrides]
        return argv

    def base_args(self, seed: int, hyperparams: dict[str, Any] | None = None) -> ppo.Args:
        return ppo.parse_args(self.argv(seed, hyperparams or {}, "check"))


def _fail(path: Path, key: str, why: str) -> SweepError:
    return SweepError(f"{path}: {key}: {why}")


def _int(path: Path, key: str, value: Any, low: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise _fail(path, key, f"{value!r}: allowed an integer >= {low}")
    return value


def load_sweep(path: Path) -> Sweep:
    """The sweep file at `path`, checked: every error names its key."""
    path = Path(path)
    try:
        raw = yaml.safe_load(path.read_text())
    except OSError as e:
        raise SweepError(f"{path}: cannot read the sweep file: {e.strerror}") from None
    except yaml.YAMLError as e:
        raise SweepError(f"{path}: not YAML: {' '.join(str(e).split())}") from None
    if not isinstance(raw, dict):
        raise SweepError(f"{path}: a sweep file is a mapping of {', '.join(TOP_KEYS)}")
    for key in raw:
        if key not in TOP_KEYS:
            raise _fail(path, str(key), f"unknown key; allowed {', '.join(TOP_KEYS)}")
    name = raw.get("name")
    if not isinstance(name, str) or not name or "/" in name or name.startswith("."):
        raise _fail(path, "name", f"{name!r}: allowed a folder name")
    seeds = raw.get("seeds", [1])
    if not isinstance(seeds, list) or not seeds:
        raise _fail(path, "seeds", f"{seeds!r}: allowed a non-empty list of integers")
    seeds = [_int(path, f"seeds[{i}]", s, 0) for i, s in enumerate(seeds)]
    if len(set(seeds)) != len(seeds):
        raise _fail(path, "seeds", f"{seeds}: a seed twice")

    args = raw.get("args") or {}
    if not isinstance(args, dict):
        raise _fail(path, "args", "allowed a mapping of train.ppo arguments")
    fields = {f.name: f for f in dataclasses.fields(ppo.Args)}
    for key in args:
        if key in SET_BY_SWEEP:
            raise _fail(path, f"args.{key}", f"set by the sweep (see `{SET_BY_SWEEP[key]}`)")
        if key not in fields:
            allowed = ", ".join(sorted(set(fields) - set(SET_BY_SWEEP)))
            raise _fail(path, f"args.{key}", f"not an argument of train.ppo; allowed {allowed}")
    if "overrides" in args and not (
        isinstance(args["overrides"], list) and all(isinstance(o, str) and "=" in o for o in args["overrides"])
    ):
        raise _fail(path, "args.overrides", "allowed a list of KEY=VALUE strings")
    for key in ("hyperparams", "demos"):
        if args.get(key) is not None:
            args[key] = str(Path(args[key]).resolve())  # a trial runs in a folder of its own

    resources = raw.get("resources") or {}
    if not isinstance(resources, dict):
        raise _fail(path, "resources", "allowed a mapping of torch_threads, num_threads")
    for key in resources:
        if key not in RESOURCE_KEYS:
            raise _fail(path, f"resources.{key}", f"unknown key; allowed {', '.join(RESOURCE_KEYS)}")
    torch_threads = _int(path, "resources.torch_threads", resources.get("torch_threads", 1))
    num_threads = _int(path, "resources.num_threads", resources.get("num_threads", 1))

    scheduler = raw.get("scheduler", {})
    if scheduler is not None:
        if not isinstance(scheduler, dict):
            raise _fail(path, "scheduler", f"allowed null or a mapping of {', '.join(SCHEDULER_KEYS)}")
        for key, value in scheduler.items():
            if key not in SCHEDULER_KEYS:
                raise _fail(path, f"scheduler.{key}", f"unknown key; allowed {', '.join(SCHEDULER_KEYS)}")
            _int(path, f"scheduler.{key}", value, 2 if key == "reduction_factor" else 1)

    space = raw.get("search_space") or {}
    if not isinstance(space, dict):
        raise _fail(path, "search_space", "allowed a mapping of hyperparameter: distribution or value")
    for key, spec in space.items():
        _check_distribution(path, f"search_space.{key}", spec)
    max_concurrent = raw.get("max_concurrent_trials")
    sweep = Sweep(
        path=path,
        name=name,
        runs_dir=Path(raw.get("runs_dir", "runs/sweeps")),
        seeds=seeds,
        args=args,
        search_space=space,
        num_samples=_int(path, "num_samples", raw.get("num_samples", 1)),
        torch_threads=torch_threads,
        num_threads=num_threads,
        scheduler=scheduler,
        max_concurrent_trials=None if max_concurrent is None else _int(path, "max_concurrent_trials", max_concurrent),
    )
    # train.ppo checks the rest: its arguments' types, and the hyperparameters' names and values
    # (with the first value of each distribution).
    try:
        args_checked = sweep.base_args(seeds[0])
    except SystemExit as e:
        raise _fail(path, "args", f"train.ppo refuses them (see its message above){_code(e)}") from None
    if args_checked.eval_freq <= 0 and scheduler is not None:
        raise _fail(path, "args.eval_freq", "the scheduler needs the periodic evaluation: allowed > 0")
    for key, spec in space.items():
        try:
            ppo.load_hyperparams(sweep.base_args(seeds[0], {key: _first(spec)}))
        except SystemExit as e:
            raise _fail(path, f"search_space.{key}", str(e.code)) from None
    return sweep


def _code(e: SystemExit) -> str:
    return f": {e.code}" if isinstance(e.code, str) else ""


def _check_distribution(path: Path, key: str, spec: Any) -> None:
    if not isinstance(spec, dict):
        return  # a fixed value
    if len(spec) != 1 or next(iter(spec)) not in DISTRIBUTIONS:
        raise _fail(path, key, f"{spec!r}: allowed a value or one of {{{': [...]}, {'.join(DISTRIBUTIONS)}: [...]}}")
    kind, values = next(iter(spec.items()))
    if kind in ("grid", "choice"):
        if not isinstance(values, list) or not values:
            raise _fail(path, f"{key}.{kind}", f"{values!r}: allowed a non-empty list")
    else:
        ok = isinstance(values, list) and len(values) == 2 and all(_is_number(v) for v in values)
        if not ok or not values[0] < values[1] or (kind == "loguniform" and values[0] <= 0):
            raise _fail(path, f"{key}.{kind}", f"{values!r}: allowed [low, high] with low < high (low > 0 for log)")


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _first(spec: Any) -> Any:
    if not isinstance(spec, dict):
        return spec
    kind, values = next(iter(spec.items()))
    return values[0] if kind in ("grid", "choice") else (values[0] + values[1]) / 2 if kind == "uniform" else values[0]


def param_space(sweep: Sweep) -> dict[str, Any]:
    """Tune's search space of the sweep: {"seed": grid, "hyperparams": {key: domain or value}}."""
    from ray import tune

    def domain(spec: Any) -> Any:
        if not isinstance(spec, dict):
            return spec
        kind, values = next(iter(spec.items()))
        if kind == "grid":
            return tune.grid_search(values)
        if kind == "choice":
            return tune.choice(values)
        return (tune.uniform if kind == "uniform" else tune.loguniform)(*values)

    return {"seed": tune.grid_search(sweep.seeds), "hyperparams": {k: domain(v) for k, v in sweep.search_space.items()}}


# ------------------------------------------------------------------------------------- the trial


def _report_callback() -> type:
    """An SB3 callback run after each periodic evaluation (EvalCallback's callback_after_eval):
    it saves the model, normalisation and policy folder as they are (what an early-stopped trial
    keeps) and reports the evaluation's success rate to Tune."""
    from ray import tune
    from stable_baselines3.common.callbacks import BaseCallback

    class TuneReportImpl(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.best = -1.0
            self.evaluations = 0

        def _on_step(self) -> bool:
            evaluation = self.parent
            assert evaluation is not None
            successes = list(evaluation._is_success_buffer)
            success = float(np.mean(successes)) if successes else 0.0
            self.best = max(self.best, success)
            self.evaluations += 1
            if self.num_timesteps >= evaluation.run_args.total_timesteps:
                return True  # the last evaluation: the trial reports it when train.ppo has saved the run
            run_dir = Path(evaluation.log_path).parent
            normalizer = self.model.get_vec_normalize_env()
            if self.evaluations > 1:  # the first is before any PPO step
                self.model.save(run_dir / "model.zip")
                normalizer.save(str(run_dir / "vecnormalize.pkl"))
                ppo.export_policy(
                    self.model, normalizer, run_dir / "policy", evaluation.run_args, evaluation.run_params
                )
            tune.report(
                {
                    METRIC: success,
                    "best_success": self.best,
                    TIME_ATTR: int(self.num_timesteps),
                    "mean_reward": float(evaluation.last_mean_reward),
                    "run": str(run_dir),
                    "finished": False,
                }
            )
            return True

    return TuneReportImpl


@contextmanager
def _reporting() -> typing.Iterator[Any]:
    """train.ppo.train with the reporting callback after each periodic evaluation (train.ppo
    builds its evaluation callback through the module's SyncedEvalCallback, patched here, in the
    trial's process only)."""
    original = ppo.SyncedEvalCallback
    callback = _report_callback()()

    def with_report(*a: Any, **kw: Any) -> Any:
        return original(*a, callback_after_eval=callback, **kw)

    with mock.patch.object(ppo, "SyncedEvalCallback", with_report):
        yield callback


def run_trial(config: dict[str, Any], sweep: Sweep) -> None:
    """One trial: train.ppo.train with the trial's command line, reporting to Tune."""
    from ray import tune

    trial = tune.get_context().get_trial_id()
    argv = sweep.argv(int(config["seed"]), dict(config.get("hyperparams") or {}), trial)
    args = ppo.parse_args(argv)
    # An attempt cut off by an interrupted sweep (no timing.yml) is kept, renamed; this one starts anew.
    for earlier in args.runs_dir.glob(f"{args.env_id}__{args.exp_name}__{args.seed}__*"):
        if earlier.is_dir() and not earlier.name.endswith(".interrupted") and not (earlier / "timing.yml").exists():
            earlier.rename(earlier.with_name(earlier.name + ".interrupted"))
    start = time.perf_counter()
    with mock.patch.object(sys, "argv", ["train.ppo", *argv]), _reporting() as callback:
        run_dir = ppo.train(args)
    timing = yaml.safe_load((run_dir / "timing.yml").read_text())
    evaluations = run_dir / "evaluations.npz"
    success = callback.best if callback.evaluations else 0.0
    if evaluations.is_file():
        with np.load(evaluations) as e:
            if "successes" in e.files and len(e["successes"]):
                success = float(np.mean(e["successes"][-1]))
    tune.report(
        {
            METRIC: success,
            "best_success": max(callback.best, success),
            TIME_ATTR: int(timing["timesteps"]),
            "run": str(run_dir),
            "train_seconds": float(timing.get("wall_seconds", time.perf_counter() - start)),
            "finished": True,
        }
    )


# ------------------------------------------------------------------------------------ the driver


def tuner(sweep: Sweep, resume: bool) -> Any:
    from ray import tune

    trainable = tune.with_resources(tune.with_parameters(run_trial, sweep=sweep), {"cpu": sweep.cpus()})
    storage = sweep.folder / "tune"
    if resume:
        if not tune.Tuner.can_restore(str(storage)):
            raise SweepError(f"--resume: no sweep to continue in {storage}")
        return tune.Tuner.restore(str(storage), trainable, resume_unfinished=True, resume_errored=True)
    scheduler = None
    if sweep.scheduler is not None:
        total = int(sweep.base_args(sweep.seeds[0]).total_timesteps)
        scheduler = recording_asha(
            stopped_file(sweep.folder),
            time_attr=TIME_ATTR,
            max_t=int(sweep.scheduler.get("max_t", total)),
            grace_period=int(sweep.scheduler.get("grace_period", max(1, total // 4))),
            reduction_factor=int(sweep.scheduler.get("reduction_factor", 2)),
        )
    return tune.Tuner(
        trainable,
        param_space=param_space(sweep),
        tune_config=tune.TuneConfig(
            metric=METRIC,
            mode="max",
            scheduler=scheduler,
            num_samples=sweep.num_samples,
            max_concurrent_trials=sweep.max_concurrent_trials,
        ),
        run_config=tune.RunConfig(name="tune", storage_path=str(sweep.folder), verbose=1),
    )


def _trials(results: Any) -> list[Any]:
    """The Tune trials behind a ResultGrid, in its order (their config, which a trial that
    reported nothing has too); empty if this Ray does not expose them."""
    trials = list(getattr(getattr(results, "_experiment_analysis", None), "trials", None) or [])
    return trials if len(trials) == len(results) else []


def stopped_file(folder: Path) -> Path:
    """Where the scheduler records the trials it stopped (one id a line), across resumes."""
    return folder / "stopped_trials.txt"


def recording_asha(record: Path, **kwargs: Any) -> Any:
    """ASHA that also writes the id of each trial it stops to `record`: after an interrupted
    sweep (which Tune reports with every trial terminated) a trial without a final report is
    either stopped by the scheduler or cut off."""
    from ray.tune.schedulers import ASHAScheduler, TrialScheduler

    class RecordingASHA(ASHAScheduler):
        def on_trial_result(self, tune_controller: Any, trial: Any, result: dict[str, Any]) -> str:
            action = str(super().on_trial_result(tune_controller, trial, result))
            if action == TrialScheduler.STOP and not result.get("finished"):
                with open(record, "a") as f:
                    f.write(f"{trial.trial_id}\n")
            return action

    return RecordingASHA(**kwargs)


def summary_rows(results: Any, sweep: Sweep) -> list[dict[str, Any]]:
    """One row per trial of a Tune ResultGrid, ordered by seed and config."""
    rows = []
    total = int(sweep.base_args(sweep.seeds[0]).total_timesteps)
    trials = _trials(results)
    record = stopped_file(sweep.folder)
    stopped = set(record.read_text().split()) if record.is_file() else set()
    for i, result in enumerate(results):
        m = dict(result.metrics or {})
        tune_trial = trials[i] if trials else None
        config = dict(result.config or getattr(tune_trial, "config", None) or {})
        trial = str(getattr(tune_trial, "trial_id", None) or m.get("trial_id") or Path(str(result.path)).name)
        if result.error is not None:
            status = f"error: {type(result.error).__name__}: {str(result.error).strip().splitlines()[-1][:200]}"
        elif m.get("finished"):
            status = "finished"
        elif trial in stopped:
            status = f"stopped early at {m.get(TIME_ATTR, 0)} of {total} steps"
        else:
            status = "unfinished: --resume continues it"
        rows.append(
            {
                "trial": trial,
                "seed": config.get("seed"),
                "config": config.get("hyperparams") or {},
                "success": m.get(METRIC),
                "best_success": m.get("best_success"),
                "timesteps": m.get(TIME_ATTR),
                "train_seconds": m.get("train_seconds"),
                "trial_seconds": m.get("time_total_s"),
                "status": status,
                "run": m.get("run"),
            }
        )
    return sorted(rows, key=lambda r: (r["seed"] is None, r["seed"], json.dumps(r["config"], sort_keys=True)))


def write_summary(rows: list[dict[str, Any]], folder: Path) -> str:
    """summary.json and summary.csv in `folder`; the printed table."""
    (folder / "summary.json").write_text(json.dumps(rows, indent=1, sort_keys=False) + "\n")
    with open(folder / "summary.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=SUMMARY_COLUMNS)
        writer.writeheader()
        for row in rows:
            writer.writerow({**row, "config": json.dumps(row["config"], sort_keys=True)})

    def cell(value: Any) -> str:
        if isinstance(value, float):
            return f"{value:.3f}" if value <= 1 else f"{value:.1f}"
        return json.dumps(value, sort_keys=True) if isinstance(value, dict) else str(value)

    columns = SUMMARY_COLUMNS[:-1]
    table = [[cell(r[c]) for c in columns] for r in rows]
    widths = [max(len(c), *(len(t[i]) for t in table)) for i, c in enumerate(columns)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(columns, widths, strict=True))]
    lines += ["  ".join(v.ljust(w) for v, w in zip(t, widths, strict=True)) for t in table]
    return "\n".join(lines)


def run_sweep(sweep: Sweep, resume: bool = False, address: str | None = None) -> list[dict[str, Any]]:
    """Run (or continue) `sweep`; its summary rows."""
    from snake_avoid import distributed

    folder = sweep.folder
    if not resume and (folder / "tune").exists():
        raise SweepError(f"{folder} holds a sweep already: pass --resume to continue it, or change `name`")
    folder.mkdir(parents=True, exist_ok=True)
    if not resume:
        (folder / "sweep.yml").write_text(sweep.path.read_text())
    started = distributed.connect(address)
    import ray

    try:
        if sweep.cpus() > int(ray.cluster_resources().get("CPU", 0)):
            raise SweepError(
                f"{sweep.path}: resources: a trial reserves {sweep.cpus()} CPUs (torch_threads + env threads), "
                f"the cluster has {ray.cluster_resources().get('CPU', 0):.0f}"
            )
        results = tuner(sweep, resume).fit()
    finally:
        if started:
            ray.shutdown()
    rows = summary_rows(results, sweep)
    print(write_summary(rows, folder))
    print(f"\nwrote {folder}/summary.csv, summary.json")
    unfinished = [r["trial"] for r in rows if str(r["status"]).startswith("unfinished")]
    if unfinished:
        raise SweepError(f"interrupted with {len(unfinished)} trial(s) unfinished: --resume continues the sweep")
    return rows


@dataclass
class Args:
    config: Path
    """The sweep file (YAML, see above)."""
    resume: bool = False
    """Continue the interrupted sweep of this file (in <runs_dir>/<name>)."""
    address: str | None = None
    """A Ray cluster's address, HOST:PORT (default: a local Ray started for the sweep)."""


def parse_args(argv: list[str] | None = None) -> Args:
    """The Args of a command line (default: sys.argv[1:])."""
    return tyro.cli(Args, args=argv, prog="python -m train.sweep", description=__doc__)


def main(argv: list[str] | None = None) -> None:
    from snake_avoid.distributed import DistributedError

    args = parse_args(argv)
    try:
        run_sweep(load_sweep(args.config), resume=args.resume, address=args.address)
    except (SweepError, DistributedError) as e:
        sys.exit(f"python -m train.sweep: error: {e}")


if __name__ == "__main__":
    main()
