"""Compare policies on a scenario set: success (with a 95% Wilson interval), contact, clearance,
detour, energy and time to pass; a printed table, a JSON report, plots and videos.

    python -m snake_avoid.evaluation --policies ppo handtuned planner no_switch \\
        --family mixed --episodes 100 --seed 20261213 --out eval_out
    python -m snake_avoid.evaluation --policies ppo:runs/<run> --scenarios set.json

Policies: `no_switch`, `handtuned`, `planner` (see snake_avoid.baselines), `ppo` (the shipped
policy in train/policies/ppo) or `ppo:PATH` (a run folder or a model .zip with its
vecnormalize.pkl beside it). The same command gives the same report.
"""

from __future__ import annotations

import argparse
import json
import math
import pickle
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import snake_avoid  # noqa: F401  (registers SnakeAvoid-v0)
from snake_avoid import baselines
from snake_avoid.env import SnakeAvoidEnv
from snake_avoid.scenarios import FAMILIES, Scenario, draw_set, load

SHIPPED_POLICY = baselines.repo_file("train/policies/ppo")
#: Held-out evaluation seed: never used for training (seeds 1..16 + resets) or tuning (123).
DEFAULT_SEED = 20261213


class PPOPolicy:
    """A stable-baselines3 PPO model with its observation normalisation (a VecNormalize), acting
    deterministically."""

    def __init__(self, model: Any, normalizer: Any, name: str = "ppo") -> None:
        self.model, self.normalizer, self.name = model, normalizer, name

    @staticmethod
    def load(path: Path, name: str = "ppo") -> PPOPolicy:
        """From a model.zip with vecnormalize.pkl beside it (or one folder up), or a run folder
        (its best model if there is one)."""
        from stable_baselines3 import PPO

        path = Path(path)
        folder = path if path.is_dir() else path.parent
        if path.is_dir():
            best = path / "best" / "best_model.zip"
            path = best if best.exists() else path / "model.zip"
            folder = path.parent
        stats = folder / "vecnormalize.pkl"
        if not stats.exists():
            stats = folder.parent / "vecnormalize.pkl"
        with open(stats, "rb") as f:
            normalizer = pickle.load(f)
        return PPOPolicy(PPO.load(path, device="cpu"), normalizer, name)

    def reset(self, env: SnakeAvoidEnv) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        action, _ = self.model.predict(self.normalizer.normalize_obs(obs[None]), deterministic=True)
        return np.asarray(action[0])


def make_policy(spec: str) -> Any:
    if spec == "ppo":
        return PPOPolicy.load(SHIPPED_POLICY, "ppo")
    if spec.startswith("ppo:"):
        return PPOPolicy.load(Path(spec[4:]), spec)
    return baselines.make(spec)


@dataclass
class Episode:
    success: bool
    contact: bool
    numerical_failure: bool
    min_clearance: float
    max_axis_offset: float
    mean_axis_offset: float
    extra_path: float
    energy_per_metre: float
    time_to_pass: float | None
    steps: int
    head_path: list[list[float]] = field(repr=False)


def run_episode(env: gym.Env, policy: Any, scenario: Scenario, frames: list[np.ndarray] | None = None) -> Episode:
    obs, _ = env.reset(options={"scenario": scenario.to_dict()})
    core_env: SnakeAvoidEnv = env.unwrapped  # type: ignore[assignment]
    policy.reset(core_env)
    head = [list(core_env.core.head)]
    contact = False
    while True:
        obs, _, terminated, truncated, info = env.step(policy.act(obs))
        head.append(list(core_env.core.head))
        contact |= bool(info["contact"])
        if frames is not None:
            frames.append(core_env.core.render())
        if terminated or truncated:
            break
    s = core_env.core.stats()
    progress = max(s["progress"], 1e-9)
    return Episode(
        success=bool(s["success"]),
        contact=contact,
        numerical_failure=bool(s["numerical_failure"]),
        min_clearance=float(s["min_clearance"]),
        max_axis_offset=float(s["max_axis_offset"]),
        mean_axis_offset=float(s["axis_offset_integral"] / max(core_env.core.eta, 1e-9)),
        extra_path=float(s["extra_path"]),
        energy_per_metre=float(s["energy"] / progress),
        time_to_pass=float(s["time"]) if s["success"] else None,
        steps=int(s["steps"]),
        head_path=head,
    )


def wilson(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95% Wilson score interval of a binomial proportion."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def summarise(episodes: Sequence[Episode]) -> dict[str, Any]:
    n = len(episodes)
    wins = sum(e.success for e in episodes)
    times = [e.time_to_pass for e in episodes if e.time_to_pass is not None]
    return {
        "episodes": n,
        "success_rate": wins / n,
        "success_ci95": list(wilson(wins, n)),
        "failure_rate": 1 - wins / n,
        "contact_rate": sum(e.contact for e in episodes) / n,
        "numerical_failure_rate": sum(e.numerical_failure for e in episodes) / n,
        "mean_min_clearance": float(np.mean([e.min_clearance for e in episodes])),
        "worst_min_clearance": float(np.min([e.min_clearance for e in episodes])),
        "mean_max_axis_offset": float(np.mean([e.max_axis_offset for e in episodes])),
        "mean_axis_offset": float(np.mean([e.mean_axis_offset for e in episodes])),
        "mean_extra_path": float(np.mean([e.extra_path for e in episodes])),
        "energy_per_metre": float(np.mean([e.energy_per_metre for e in episodes])),
        "mean_time_to_pass": float(np.mean(times)) if times else None,
    }


#: (header, report key) of the printed table; None is the policy name.
COLUMNS = [
    ("policy", None),
    ("success", "success_rate"),
    ("95% CI", "success_ci95"),
    ("contact", "contact_rate"),
    ("clear[m]", "mean_min_clearance"),
    ("worst[m]", "worst_min_clearance"),
    ("axis[m]", "mean_max_axis_offset"),
    ("xpath[m]", "mean_extra_path"),
    ("J/m", "energy_per_metre"),
    ("t_pass", "mean_time_to_pass"),
]


def table(report: dict[str, dict[str, Any]]) -> str:
    width = max(9, *(len(k) for k in report))
    lines = ["  ".join(h.ljust(width) if key is None else h.rjust(11) for h, key in COLUMNS)]
    for name, s in report.items():
        cells = []
        for _, key in COLUMNS:
            if key is None:
                cells.append(name.ljust(width))
            elif key == "success_ci95":
                lo, hi = s[key]
                cells.append(f"[{lo:.2f},{hi:.2f}]".rjust(11))
            elif key == "mean_time_to_pass":
                cells.append(("-" if s[key] is None else f"{s[key]:.1f}s").rjust(11))
            elif "rate" in key:
                cells.append(f"{s[key]:.1%}".rjust(11))
            else:
                cells.append(f"{s[key]:.2f}".rjust(11))
        lines.append("  ".join(cells))
    return "\n".join(lines)


def plot(out: Path, scenarios: Sequence[Scenario], results: dict[str, list[Episode]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Rectangle

    shown = []
    for fam in FAMILIES:
        idx = next((i for i, s in enumerate(scenarios) if s.family == fam), None)
        if idx is not None:
            shown.append(idx)
    shown = shown or [0]
    fig, axes = plt.subplots(1, len(shown), figsize=(4.2 * len(shown), 7), squeeze=False)
    for ax, i in zip(axes[0], shown, strict=True):
        sc = scenarios[i]
        for o in sc.obstacles:
            patch = (
                Rectangle((o.x - o.width / 2, o.y - o.depth / 2), o.width, o.depth)
                if o.shape == "rect"
                else Circle((o.x, o.y), o.radius)
            )
            patch.set_color("dimgray")
            ax.add_patch(patch)
        if sc.corridor_width:
            for side in (-1, 1):
                ax.axvline(side * sc.corridor_width / 2, color="k", lw=3)
        for name, eps in results.items():
            path = np.array(eps[i].head_path)
            ax.plot(path[:, 0], path[:, 1], lw=1.3, label=f"{name} ({'ok' if eps[i].success else 'fail'})")
        ax.set_title(f"scenario {i} ({sc.family})")
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.legend(fontsize=7, loc="lower left")
    axes[0][0].set_ylabel("y [m] (head wheel path)")
    fig.tight_layout()
    fig.savefig(out / "trajectories.png", dpi=100)
    plt.close(fig)

    size = np.array([max(o.half_extents()[0] for o in s.obstacles) for s in scenarios])
    edges = np.quantile(size, [0, 1 / 3, 2 / 3, 1])
    centres = 0.5 * (edges[1:] + edges[:-1])
    fig, ax = plt.subplots(figsize=(6, 4))
    for name, eps in results.items():
        ok = np.array([e.success for e in eps])
        bins = np.clip(np.searchsorted(edges, size, side="right") - 1, 0, 2)
        rates = [ok[bins == b].mean() if (bins == b).any() else np.nan for b in range(3)]
        ax.plot(2 * centres, rates, "o-", label=name)
    ax.set_xlabel("widest obstacle's width (or diameter) [m], tercile centres")
    ax.set_ylabel("success rate")
    ax.set_ylim(-0.02, 1.02)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "success_vs_size.png", dpi=100)
    plt.close(fig)


def evaluate_policy_on(policy: Any, scenarios: Sequence[Scenario]) -> dict[str, Any]:
    """Summary of one policy object on `scenarios` (no files written)."""
    env = gym.make("SnakeAvoid-v0")
    summary = summarise([run_episode(env, policy, sc) for sc in scenarios])
    env.close()
    return summary


def evaluate(
    policy_specs: Sequence[str], scenarios: Sequence[Scenario], out: Path | None, videos: int = 0, verbose: bool = True
) -> dict[str, Any]:
    env = gym.make("SnakeAvoid-v0")
    results: dict[str, list[Episode]] = {}
    report: dict[str, Any] = {}
    for spec in policy_specs:
        policy = make_policy(spec)
        eps = []
        for i, sc in enumerate(scenarios):
            frames: list[np.ndarray] | None = [] if (out is not None and i < videos) else None
            eps.append(run_episode(env, policy, sc, frames))
            if frames:
                import imageio.v2 as imageio

                assert out is not None
                (out / "videos").mkdir(parents=True, exist_ok=True)
                gif = out / "videos" / f"{spec.replace(':', '_').replace('/', '_')}_{i}.gif"
                imageio.mimsave(gif, frames, duration=0.05, loop=0)  # type: ignore[arg-type]
        results[spec] = eps
        report[spec] = summarise(eps)
        if verbose:
            print(f"  {spec}: {report[spec]['success_rate']:.1%} success on {len(eps)} scenarios", flush=True)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        payload = {
            "scenarios": len(scenarios),
            "policies": report,
            "episodes": {k: [{**e.__dict__, "head_path": None} for e in v] for k, v in results.items()},
        }
        (out / "report.json").write_text(json.dumps(payload, indent=1))
        plot(out, scenarios, results)
    env.close()
    return report


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument(
        "--policies", nargs="+", default=["ppo", "handtuned", "planner", "no_switch"], help="policies to compare"
    )
    p.add_argument("--family", default="mixed", choices=FAMILIES, help="scenario family of a seeded draw")
    p.add_argument("--episodes", type=int, default=100, help="scenarios in a seeded draw")
    p.add_argument(
        "--seed", type=int, default=DEFAULT_SEED, help="seed of the draw (held out from training and tuning)"
    )
    p.add_argument("--scenarios", type=Path, default=None, help="JSON file of scenarios (instead of a draw)")
    p.add_argument("--out", type=Path, default=Path("eval_out"), help="folder for report.json, plots and videos")
    p.add_argument("--videos", type=int, default=0, help="record GIFs of the first K episodes of every policy")
    args = p.parse_args(argv)
    scenarios = load(args.scenarios) if args.scenarios else draw_set(args.family, args.episodes, args.seed)
    report = evaluate(args.policies, scenarios, args.out, args.videos)
    print(table(report))
    print(f"wrote {args.out}/report.json, trajectories.png, success_vs_size.png")


if __name__ == "__main__":
    main()
