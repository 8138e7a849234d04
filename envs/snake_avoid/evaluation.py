"""Compare trace designers on one scenario set: success with its 95% Wilson interval, contact,
clearance, detour, energy and time to pass, per family; paired comparisons of every two
designers (the exact McNemar test); which obstacle and which link each failure hit.

    python -m snake_avoid.evaluation --set dense --policies ppo handtuned planner no_switch
    python -m snake_avoid.evaluation --family mixed --episodes 100 --seed 20261213 --out eval_out
    python -m snake_avoid.evaluation --set narrow --env n=12 l=0.4 speed=1.3 --policies planner
    python -m snake_avoid.evaluation --set dense_val --first 100 --env controller_mass_scale=2
    python -m snake_avoid.evaluation --scenarios set.json --policies ppo:runs/<run>/policy
    python -m snake_avoid.evaluation --set dense --ray [ADDRESS]    # sharded on Ray, the same report.json

Policies: `no_switch`, `handtuned`, `planner`, `beam` (snake_avoid.baselines), `ppo` (the shipped
policy) or `ppo:FOLDER` (a policy folder, see snake_avoid.policy). A learned policy acts in the
env its folder names (env id and kwargs, then `--env` on top), and is refused if its
observation layout differs from that env's; the rule baselines act in `--env-id`. All see the
same scenarios, passed at reset.

Writes to `--out` (refused if not empty, unless `--overwrite`): `report.json` (schema below, the
same bytes for the same evaluation), `timings.json` (wall times, which vary), `trajectories.png`
and `success_vs_size.png`, `report.html` (one self-contained page of all of it, with a few
episodes of every designer animated, failures first: `--animations`, snake_avoid.report_html) and
GIFs of the first `--videos` episodes. The planner's episodes are cached per (set, env, planner
version), so a full table does not re-run it.

report.json, schema_version 1:
    schema_version, package_version,
    set: {name, role, family, kwargs, seed, count, sha256} (or {file, count, sha256}),
    env: {id, overrides} of the baselines' env,
    policies: {name: {env_id, env_kwargs, observation_hash, summary, families: {family: summary}}},
    paired: [{a, b, both_succeed, only_a, only_b, both_fail, mcnemar_p}] for every pair,
    episodes: {name: [{scenario, family, obstacles, corridor, success, failure, failed_obstacle,
               failed_link, min_clearance, ...}]}
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import snake_avoid
from snake_avoid import baselines, report_html
from snake_avoid._core import InvalidParameterError
from snake_avoid.env import SnakeAvoidEnv
from snake_avoid.policy import SHIPPED, MlpPolicy, env_observation_hash, shipped_dir
from snake_avoid.scenarios import FAMILIES, Scenario, draw_set, load
from snake_avoid.sets import SETS, build, digest
from snake_avoid.statistics import paired, wilson

SCHEMA_VERSION = 1
#: The env the rule baselines act in (and where an ad hoc draw's scenarios come from).
DEFAULT_ENV_ID = "SnakeAvoid-v0"
#: Held-out seed of an ad hoc draw: never used for training (seeds 1..16 + resets) or tuning (123).
DEFAULT_SEED = 20261213
DEFAULT_POLICIES = ("ppo", "handtuned", "planner", "no_switch")
#: Episodes of each designer animated in report.html by default (failures first), their frames'
#: (width, height) in pixels and the most frames of one (a longer episode keeps evenly spread steps).
ANIMATIONS = 3
ANIMATION_SIZE = (240, 240)
ANIMATION_FRAMES = 80
#: How long the last frame of an animation is held, ms.
ANIMATION_HOLD_MS = 2000

#: (policy specs, scenarios, env id, overrides) -> {spec: its Episodes in scenario order}, for the
#: specs it ran (the others run here): how `evaluate` shards the work (snake_avoid.distributed).
Runner = Callable[[Sequence[str], Sequence[Scenario], str, dict[str, Any]], dict[str, list["Episode"]]]

__all__ = ["Episode", "evaluate", "main", "parse_env_kwargs", "run_episode", "summarise", "table", "wilson"]


def parse_env_kwargs(items: Sequence[str]) -> dict[str, Any]:
    """`["n=12", "l=0.4", "terminate_on_contact=false"]` -> {"n": 12, "l": 0.4, ...}: each value
    read as JSON (numbers, true/false, null, lists), else kept as a string. The env checks them."""
    kwargs: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.isidentifier():
            raise InvalidParameterError(f"invalid --env item {item!r}: allowed KEY=VALUE")
        try:
            kwargs[key] = json.loads(text)
        except ValueError:
            kwargs[key] = text
    return kwargs


def policy_folder(path: Path) -> Path:
    """A policy folder, or a training run folder's: its best model's if the periodic evaluation
    kept one, else its final model's."""
    for candidate in (path, path / "best" / "policy", path / "policy"):
        if (candidate / "policy.json").is_file():
            return candidate
    return path  # MlpPolicy.load names what is missing


def make_policy(spec: str) -> Any:
    """A designer by its spec (see the module docstring)."""
    if spec in SHIPPED:
        return MlpPolicy.load(shipped_dir() / SHIPPED[spec], spec)
    if spec.startswith("ppo:"):
        return MlpPolicy.load(policy_folder(Path(spec[4:])), spec)
    return baselines.make(spec)


def policy_env(policy: Any, env_id: str, overrides: dict[str, Any]) -> tuple[gym.Env[Any, Any], str, dict[str, Any]]:
    """The env `policy` acts in: its folder's env (with `overrides`), checked against its
    observation layout; the baselines' env for a rule."""
    card = getattr(policy, "card", None)
    if card is None:
        return gym.make(env_id, **overrides), env_id, dict(overrides)
    kwargs = {**card.env_kwargs, **overrides}
    env = gym.make(card.env_id, **kwargs)
    got = env_observation_hash(env)
    if got != card.observation_hash:
        env.close()
        raise InvalidParameterError(
            f"policy {policy.name} was trained on an observation layout that {card.env_id} with {kwargs} does not "
            f"give (layout hash {card.observation_hash[:12]} in its policy.json, the env's {got[:12]}): evaluate it "
            f"in its own env, or retrain it"
        )
    return env, card.env_id, kwargs


@dataclass
class Episode:
    """One designer on one scenario."""

    scenario: int
    family: str
    obstacles: int
    corridor: bool
    success: bool
    #: None, "contact", "numerical" or "timeout".
    failure: str | None
    #: Index of the obstacle (in the scenario's order by y) or "left_wall"/"right_wall" nearest to
    #: the body where a failed episode ended, and the link (0 = the head link) nearest to it.
    failed_obstacle: int | str | None
    failed_link: int | None
    contact: bool
    numerical_failure: bool
    min_clearance: float
    max_axis_offset: float
    mean_axis_offset: float
    extra_path: float
    energy_per_metre: float
    time_to_pass: float | None
    steps: int
    switches: int
    #: Share of the episode's integration steps in which some joint torque was at the limit
    #: (None in planner episodes cached before it was recorded: `--no-cache` runs them again).
    torque_saturation: float | None = None
    head_path: list[list[float]] = field(repr=False, default_factory=list)

    def record(self) -> dict[str, Any]:
        """The report's record (no path)."""
        d = asdict(self)
        del d["head_path"]
        return d


def run_episode(
    env: gym.Env[Any, Any],
    policy: Any,
    scenario: Scenario,
    frames: list[np.ndarray] | None = None,
    index: int = 0,
    frame_size: tuple[int, int] | None = None,
) -> Episode:
    """`policy` on `scenario` in `env`; the frame after every step appended to `frames` if given
    (at `frame_size`, default the env's `render_size`). The reset's seed is `index`, so that an
    env's random draws (its observation noise) depend on the scenario's place in the set alone,
    not on what ran before it (a sharded run draws what a local one does)."""
    obs, _ = env.reset(seed=index, options={"scenario": scenario.to_dict()})
    core_env: SnakeAvoidEnv = env.unwrapped  # type: ignore[assignment]
    policy.reset(core_env)
    head = [list(core_env.core.head)]
    contact = truncated = False
    while True:
        obs, _, terminated, truncated, info = env.step(policy.act(obs))
        head.append(list(core_env.core.head))
        contact |= bool(info["contact"])
        if frames is not None:
            frames.append(core_env.frame(size=frame_size))
        if terminated or truncated:
            break
    s = core_env.core.stats()
    progress = max(s["progress"], 1e-9)
    success = bool(s["success"])
    failure = None
    if not success:
        failure = "numerical" if s["numerical_failure"] else "contact" if contact else "timeout"
    nearest_obstacle, nearest_link = (None, None) if success else core_env.core.nearest_contact()
    return Episode(
        scenario=index,
        family=scenario.family,
        obstacles=len(scenario.obstacles),
        corridor=scenario.corridor_width is not None,
        success=success,
        failure=failure,
        failed_obstacle=nearest_obstacle,
        failed_link=nearest_link,
        contact=contact,
        numerical_failure=bool(s["numerical_failure"]),
        min_clearance=float(s["min_clearance"]),
        max_axis_offset=float(s["max_axis_offset"]),
        mean_axis_offset=float(s["axis_offset_integral"] / max(core_env.core.eta, 1e-9)),
        extra_path=float(s["extra_path"]),
        energy_per_metre=float(s["energy"] / progress),
        time_to_pass=float(s["time"]) if success else None,
        steps=int(s["steps"]),
        switches=int(s["switches"]),
        torque_saturation=float(s["torque_saturation"]),
        head_path=head,
    )


def summarise(episodes: Sequence[Episode]) -> dict[str, Any]:
    n = len(episodes)
    wins = sum(e.success for e in episodes)
    times = [e.time_to_pass for e in episodes if e.time_to_pass is not None]

    def mean(key: str) -> float:
        return float(np.mean([getattr(e, key) for e in episodes]))

    return {
        "episodes": n,
        "successes": wins,
        "success_rate": wins / n,
        "success_ci95": list(wilson(wins, n)),
        "contact_rate": sum(e.contact for e in episodes) / n,
        "timeout_rate": sum(e.failure == "timeout" for e in episodes) / n,
        "numerical_failure_rate": sum(e.numerical_failure for e in episodes) / n,
        "mean_min_clearance": mean("min_clearance"),
        "mean_max_axis_offset": mean("max_axis_offset"),
        "mean_axis_offset": mean("mean_axis_offset"),
        "mean_extra_path": mean("extra_path"),
        "energy_per_metre": mean("energy_per_metre"),
        "mean_time_to_pass": float(np.mean(times)) if times else None,
        "mean_switches": mean("switches"),
        "mean_torque_saturation": known_mean([e.torque_saturation for e in episodes]),
    }


def known_mean(values: Sequence[float | None]) -> float | None:
    """The mean of `values`, or None if any is unknown."""
    known = [v for v in values if v is not None]
    return float(np.mean(known)) if len(known) == len(values) else None


def by_family(episodes: Sequence[Episode]) -> dict[str, dict[str, Any]]:
    """Summaries per family, and for sets of several obstacle counts per count too."""
    groups: dict[str, list[Episode]] = {}
    for e in episodes:
        groups.setdefault(e.family, []).append(e)
    if len({e.obstacles for e in episodes}) > 1:
        for e in episodes:
            groups.setdefault(f"{e.obstacles}_obstacles", []).append(e)
        for e in episodes:
            groups.setdefault("with_walls" if e.corridor else "open_field", []).append(e)
    return {k: summarise(v) for k, v in sorted(groups.items())}


#: (header, report key, meaning) of the printed table; None is the policy name.
COLUMNS: list[tuple[str, str | None, str]] = [
    ("policy", None, "the designer"),
    ("success", "success_rate", "share of scenarios passed without contact"),
    ("95% CI", "success_ci95", "Wilson interval of the success rate"),
    ("contact", "contact_rate", "share of episodes ended by a contact"),
    ("clear[m]", "mean_min_clearance", "mean of each episode's smallest gap to obstacles and walls"),
    ("axis[m]", "mean_max_axis_offset", "mean of each episode's largest trace-axis offset (detour)"),
    ("xpath[m]", "mean_extra_path", "mean path beyond the nominal gait's for the same progress"),
    ("J/m", "energy_per_metre", "joint work per metre of progress"),
    ("t_pass", "mean_time_to_pass", "mean time until the whole body has passed (successes)"),
]


def table(summaries: dict[str, dict[str, Any]]) -> str:
    """The printed table of {policy: summary}."""
    width = max(9, *(len(k) for k in summaries))
    lines = ["  ".join(h.ljust(width) if key is None else h.rjust(11) for h, key, _ in COLUMNS)]
    for name, s in summaries.items():
        cells = []
        for _, key, _ in COLUMNS:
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


def paired_table(pairs: Sequence[dict[str, Any]]) -> str:
    """The printed paired comparisons: both succeed, only a, only b, neither, exact McNemar p."""
    w = max([9, *(len(p[k]) for p in pairs for k in ("a", "b"))])
    lines = [f"{'a':<{w}}  {'b':<{w}}  {'both':>6} {'only a':>7} {'only b':>7} {'neither':>8} {'McNemar p':>10}"]
    for p in pairs:
        lines.append(
            f"{p['a']:<{w}}  {p['b']:<{w}}  {p['both_succeed']:>6} {p['only_a']:>7} {p['only_b']:>7} "
            f"{p['both_fail']:>8} {p['mcnemar_p']:>10.2g}"
        )
    return "\n".join(lines)


def cache_dir() -> Path:
    root = os.environ.get("SNAKE_AVOID_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "snake_avoid"
    )
    return Path(root)


def planner_cache_key(set_sha256: str, env_id: str, env_kwargs: dict[str, Any], planner: Any) -> str:
    """Key of the planner's episodes on a set: the set, the env and the planner's version and
    budget."""
    text = json.dumps(
        {
            "set": set_sha256,
            "env": [env_id, env_kwargs],
            "planner": [planner.VERSION, asdict(planner.budget)],
            "package": snake_avoid.__version__,
        },
        sort_keys=True,
    )
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def progress(items: Sequence[Any], label: str) -> Any:
    """A progress bar on a terminal; the plain sequence elsewhere."""
    if not sys.stderr.isatty():
        return items
    from tqdm import tqdm

    return tqdm(items, desc=label, leave=False, unit="ep")


def run_policy(
    spec: str,
    scenarios: Sequence[Scenario],
    env_id: str,
    overrides: dict[str, Any],
    set_sha256: str | None,
    out: Path | None = None,
    videos: int = 0,
    use_cache: bool = True,
    ran: list[Episode] | None = None,
) -> tuple[dict[str, Any], list[Episode]]:
    """One designer on every scenario: (its env entry of the report, its episodes); `ran`: its
    episodes already run elsewhere (a Runner's)."""
    policy = make_policy(spec)
    env, policy_env_id, kwargs = policy_env(policy, env_id, overrides)
    entry = {"env_id": policy_env_id, "env_kwargs": kwargs, "observation_hash": env_observation_hash(env)}
    cache = None
    if use_cache and isinstance(policy, baselines.Planner) and set_sha256 is not None and videos == 0:
        cache = cache_dir() / "planner" / f"{planner_cache_key(set_sha256, policy_env_id, kwargs, policy)}.json"
        if cache.is_file():
            env.close()
            return entry, [Episode(**r) for r in json.loads(cache.read_text())]
    episodes = list(ran or [])
    for i, scenario in enumerate(progress(scenarios, spec) if ran is None else []):
        frames: list[np.ndarray] | None = [] if (out is not None and i < videos) else None
        episodes.append(run_episode(env, policy, scenario, frames, index=i))
        if frames:
            import imageio.v2 as imageio

            assert out is not None
            (out / "videos").mkdir(parents=True, exist_ok=True)
            gif = out / "videos" / f"{report_html.slug(spec)}_{i}.gif"
            fps = env.metadata.get("render_fps", 20)
            imageio.mimsave(gif, frames, duration=1000 / fps, loop=0)  # type: ignore[arg-type]
    env.close()
    if cache is not None:
        cache.parent.mkdir(parents=True, exist_ok=True)
        tmp = cache.with_suffix(".tmp")
        # The head paths to 0.1 mm, so that a cached run's trajectory figure shows the planner too.
        paths = [[[round(x, 4), round(y, 4)] for x, y in e.head_path] for e in episodes]
        tmp.write_text(json.dumps([{**e.record(), "head_path": p} for e, p in zip(episodes, paths, strict=True)]))
        tmp.replace(cache)
    return entry, episodes


def choose_animated(episodes: Sequence[Episode], k: int) -> list[int]:
    """The scenarios (indices) of up to `k` of a designer's episodes to animate: failures first,
    one of each kind (contact, timeout, numerical; at an obstacle or at a wall) before the others,
    in scenario order, and a success too if there is one and `k` >= 2."""
    failures = [e for e in episodes if not e.success]
    successes = [e for e in episodes if e.success]
    n_success = min(len(successes), max(1 if k >= 2 else 0, k - len(failures)))
    n_failures = min(len(failures), k - n_success)
    seen: set[tuple[str | None, bool]] = set()
    first: list[Episode] = []
    rest: list[Episode] = []
    for e in failures:
        key = (e.failure, isinstance(e.failed_obstacle, str))
        (rest if key in seen else first).append(e)
        seen.add(key)
    return sorted(e.scenario for e in [*(first + rest)[:n_failures], *successes[:n_success]])


def outcome(e: Episode) -> tuple[Any, ...]:
    return (e.success, e.failure, e.failed_obstacle, e.failed_link, e.steps)


def write_animation(path: Path, frames: Sequence[np.ndarray], step_ms: float, failed: bool) -> None:
    """A looping GIF of an episode's frames (one per env step, `step_ms` apart): at most
    ANIMATION_FRAMES of them, evenly spread, first and last kept, each shown for the steps it
    stands for; the last held ANIMATION_HOLD_MS, framed in red if the episode failed. One
    palette for all frames (from the first, some middle ones and the last), no dithering: small,
    and fast to write."""
    from PIL import Image

    keep = np.unique(np.linspace(0, len(frames) - 1, min(len(frames), ANIMATION_FRAMES)).round().astype(int))
    kept = [frames[i] for i in keep]
    last = kept[-1].copy()
    if failed:
        w = max(2, last.shape[0] // 60)
        red = np.array([200, 30, 30], dtype=last.dtype)
        last[:w], last[-w:], last[:, :w], last[:, -w:] = red, red, red, red
    kept[-1] = last
    sample = np.concatenate([kept[i] for i in sorted({0, len(kept) // 3, 2 * len(kept) // 3, len(kept) - 1})])
    palette = Image.fromarray(sample).quantize(colors=128, method=Image.Quantize.MEDIANCUT)
    images = [Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE) for f in kept]
    durations = [round(step_ms * (b - a)) for a, b in itertools.pairwise(keep)] + [ANIMATION_HOLD_MS]
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:], duration=durations, loop=0)
    tmp.replace(path)


def record_animations(
    spec: str,
    scenarios: Sequence[Scenario],
    episodes: Sequence[Episode],
    indices: Sequence[int],
    env_id: str,
    overrides: dict[str, Any],
    out: Path,
) -> list[int]:
    """Replay `spec` on the scenarios `indices` with frames (ANIMATION_SIZE) and write each as
    `report_html.animation_path(out, spec, i)`; the indices written. A replay whose outcome
    differs from `episodes[i]` (the report's) is not written: a caption must tell the truth."""
    policy = make_policy(spec)
    env, _, _ = policy_env(policy, env_id, overrides)
    step_ms = 1000.0 / env.metadata.get("render_fps", 20)
    written = []
    for i in indices:
        frames: list[np.ndarray] = []
        episode = run_episode(env, policy, scenarios[i], frames, index=i, frame_size=ANIMATION_SIZE)
        if outcome(episode) != outcome(episodes[i]):
            print(f"  {spec}: the replay of scenario {i} differs from its episode: not animated", file=sys.stderr)
            continue
        write_animation(report_html.animation_path(out, spec, i), frames, step_ms, failed=not episode.success)
        written.append(i)
    env.close()
    return written


def evaluate(
    policy_specs: Sequence[str],
    scenarios: Sequence[Scenario],
    out: Path | None,
    videos: int = 0,
    verbose: bool = True,
    set_spec: dict[str, Any] | None = None,
    env_id: str = DEFAULT_ENV_ID,
    env_overrides: dict[str, Any] | None = None,
    use_cache: bool = True,
    runner: Runner | None = None,
    animations: int = ANIMATIONS,
) -> dict[str, Any]:
    """Run every designer on `scenarios`; the report (written to `out` with the plots and
    report.html if given, `animations` episodes of each designer animated there, see
    `choose_animated`). `runner` runs the episodes elsewhere first
    (snake_avoid.distributed.run_sharded): the same report."""
    overrides = dict(env_overrides or {})
    set_spec = dict(set_spec or {"count": len(scenarios), "sha256": digest(scenarios)})
    results: dict[str, list[Episode]] = {}
    policies: dict[str, Any] = {}
    timings: dict[str, float] = {}
    start = time.perf_counter()
    ran = runner(policy_specs, scenarios, env_id, overrides) if runner is not None else {}
    if runner is not None:
        timings["runner"] = time.perf_counter() - start
    for spec in policy_specs:
        start = time.perf_counter()
        entry, episodes = run_policy(
            spec, scenarios, env_id, overrides, set_spec.get("sha256"), out, videos, use_cache, ran.get(spec)
        )
        timings[spec] = time.perf_counter() - start
        results[spec] = episodes
        policies[spec] = {**entry, "summary": summarise(episodes), "families": by_family(episodes)}
        if verbose:
            s = policies[spec]["summary"]
            print(f"  {spec}: {s['success_rate']:.1%} success on {s['episodes']} scenarios", flush=True)
    pairs = [
        paired(a, [e.success for e in results[a]], b, [e.success for e in results[b]]).to_dict()
        for a, b in itertools.combinations(policy_specs, 2)
    ]
    report = {
        "schema_version": SCHEMA_VERSION,
        "package_version": snake_avoid.__version__,
        "set": set_spec,
        "env": {"id": env_id, "overrides": overrides},
        "policies": policies,
        "paired": pairs,
        "episodes": {k: [e.record() for e in v] for k, v in results.items()},
    }
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        write_atomic(out / "report.json", json.dumps(report, indent=1, sort_keys=True) + "\n")
        plot(out, scenarios, results)
        start = time.perf_counter()
        for old in (out / report_html.ANIMATIONS_DIR).glob("*.gif"):
            old.unlink()  # an earlier run's (--overwrite)
        for spec in policy_specs if animations > 0 else []:
            indices = choose_animated(results[spec], animations)
            record_animations(spec, scenarios, results[spec], indices, env_id, overrides, out)
        report_html.write(report, out, scenarios)
        timings["animations_and_html"] = time.perf_counter() - start
        write_atomic(out / "timings.json", json.dumps({"seconds": timings}, indent=1) + "\n")
    return report


def write_atomic(path: Path, text: str) -> None:
    """Write `path` whole or not at all (a reader never sees half a report)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


def plot(out: Path, scenarios: Sequence[Scenario], results: dict[str, list[Episode]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Rectangle

    shown = []
    for fam in sorted({s.family for s in scenarios}):
        idx = next((i for i, s in enumerate(scenarios) if s.family == fam), None)
        if idx is not None:
            shown.append(idx)
    shown = shown[:4] or [0]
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
            path = np.array(eps[i].head_path) if eps[i].head_path else np.zeros((0, 2))
            if len(path):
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


def evaluate_policy_on(policy: Any, scenarios: Sequence[Scenario], env_id: str = DEFAULT_ENV_ID) -> dict[str, Any]:
    """Summary of one policy object on `scenarios` (no files written)."""
    env = gym.make(env_id)
    summary = summarise([run_episode(env, policy, sc, index=i) for i, sc in enumerate(scenarios)])
    env.close()
    return summary


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(
        prog="python -m snake_avoid.evaluation",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--policies", nargs="+", default=list(DEFAULT_POLICIES), help="designers to compare")
    source = p.add_mutually_exclusive_group()
    source.add_argument("--set", choices=sorted(SETS), default=None, help="a frozen set (snake_avoid.sets)")
    source.add_argument("--scenarios", type=Path, default=None, help="JSON file of scenarios")
    p.add_argument("--family", default="mixed", choices=FAMILIES, help="family of an ad hoc seeded draw")
    p.add_argument("--family-kwargs", nargs="*", default=[], metavar="KEY=VALUE", help="the dense family's parameters")
    p.add_argument("--episodes", type=int, default=100, help="scenarios of an ad hoc draw")
    p.add_argument("--first", type=int, default=None, metavar="N", help="only the first N of --set or --scenarios")
    p.add_argument("--seed", type=int, default=DEFAULT_SEED, help="seed of an ad hoc draw")
    p.add_argument("--env-id", default=DEFAULT_ENV_ID, help="the env of the rule baselines")
    p.add_argument("--env", nargs="*", default=[], metavar="KEY=VALUE", help="env arguments for every designer")
    p.add_argument("--out", type=Path, default=Path("eval_out"), help="output folder")
    p.add_argument("--overwrite", action="store_true", help="write into a non-empty --out")
    p.add_argument("--videos", type=int, default=0, help="record GIFs of the first K episodes of every designer")
    p.add_argument(
        "--animations",
        type=int,
        default=ANIMATIONS,
        metavar="K",
        help=f"episodes of every designer animated in report.html, failures first (default {ANIMATIONS}; 0: none)",
    )
    p.add_argument("--no-cache", action="store_true", help="re-run the planner even if its episodes are cached")
    p.add_argument(
        "--ray",
        nargs="?",
        const="",
        default=None,
        metavar="ADDRESS",
        help="shard the episodes over Ray tasks: a local Ray for the run, or the cluster at ADDRESS",
    )
    args = p.parse_args(argv)
    if args.ray is not None and args.videos:
        p.error("--videos records on this machine: run without --ray")
    if args.out.exists() and any(args.out.iterdir()) and not args.overwrite:
        p.error(f"--out {args.out} is not empty: pass --overwrite to replace its files, or another folder")
    if args.episodes < 1:
        p.error(f"--episodes {args.episodes}: allowed >= 1")
    if args.animations < 0 or args.videos < 0:
        p.error("--animations and --videos: allowed >= 0")
    if args.first is not None and args.set is None and args.scenarios is None:
        p.error("--first takes the first scenarios of --set or --scenarios (an ad hoc draw has --episodes)")
    if args.first is not None and args.first < 1:
        p.error(f"--first {args.first}: allowed >= 1")
    if args.set is not None or args.scenarios is not None:
        if args.set is not None:
            scenarios, set_spec = build(args.set), SETS[args.set].spec()
        else:
            scenarios = load(args.scenarios)
            set_spec = {"file": str(args.scenarios), "count": len(scenarios), "sha256": digest(scenarios)}
        if args.first is not None and args.first < len(scenarios):
            scenarios = scenarios[: args.first]
            set_spec = {**set_spec, "count": len(scenarios), "sha256": digest(scenarios)}
    else:
        family_kwargs = parse_env_kwargs(args.family_kwargs)
        scenarios = draw_set(args.family, args.episodes, args.seed, family_kwargs)
        set_spec = {
            "family": args.family,
            "kwargs": family_kwargs,
            "seed": args.seed,
            "count": args.episodes,
            "sha256": digest(scenarios),
        }
    from snake_avoid import distributed  # (Ray itself only with --ray)

    runner = None
    if args.ray is not None:
        runner = partial(
            distributed.run_sharded,
            address=args.ray or None,
            out=args.out,
            set_spec=set_spec,
            use_cache=not args.no_cache,
        )
    try:
        report = evaluate(
            args.policies,
            scenarios,
            args.out,
            args.videos,
            set_spec=set_spec,
            env_id=args.env_id,
            env_overrides=parse_env_kwargs(args.env),
            use_cache=not args.no_cache,
            runner=runner,
            animations=args.animations,
        )
    except distributed.DistributedError as e:
        sys.exit(f"python -m snake_avoid.evaluation: error: {e}")
    print(table({k: v["summary"] for k, v in report["policies"].items()}))
    if report["paired"]:
        print("\npaired (same scenarios):")
        print(paired_table(report["paired"]))
    print(f"\nwrote {args.out}/report.json, report.html, timings.json, trajectories.png, success_vs_size.png")


if __name__ == "__main__":
    main()
