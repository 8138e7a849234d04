"""Non-learned trace designers to compare learned policies with.

- `NoSwitch`: the nominal gait throughout.
- `HandTuned`: switch to a fixed (w, L) when the head is a fixed distance before the next
  obstacle, back to the nominal gait once the tail has passed it. Its constants come from
  `python -m train.tune_handtuned` (grid search on training scenarios), recorded in
  `snake_avoid/shipped/handtuned.json`.
- `Planner`: with full knowledge of the scenario, searches (when to switch, for how long, w, L)
  obstacle by obstacle by simulating candidate plans in the native batch env, and replays the
  best plan. The upper reference of what is achievable; also a source of demonstrations.

Every policy has `reset(env)` (called after `env.reset`) and `act(obs) -> action`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from snake_avoid import _core
from snake_avoid.env import SnakeAvoidEnv
from snake_avoid.policy import shipped_dir

NO_SWITCH = np.array([0.0, 0.0, -1.0], dtype=np.float32)


#: The hand-tuned rule's constants, chosen by `python -m train.tune_handtuned` (installed with the
#: package; the one source of them).
HANDTUNED_FILE = shipped_dir() / "handtuned.json"


class Policy(Protocol):
    name: str

    def reset(self, env: SnakeAvoidEnv) -> None: ...

    def act(self, obs: np.ndarray) -> np.ndarray: ...


class NoSwitch:
    """The nominal gait throughout."""

    name = "no_switch"

    def reset(self, env: SnakeAvoidEnv) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        return NO_SWITCH


@dataclass
class HandTuned:
    """Switch to (w, L) when the head is `trigger` m before an obstacle's near edge; switch back
    to the nominal gait once the tail has passed the obstacle's far edge."""

    w: float
    L: float
    trigger: float
    name: str = "handtuned"

    @staticmethod
    def tuned(path: Path = HANDTUNED_FILE) -> HandTuned:
        """The rule with the tuned constants of `path` (a missing file is an error)."""
        if not path.is_file():
            raise FileNotFoundError(f"no hand-tuned constants at {path}: run `python -m train.tune_handtuned`")
        c = json.loads(path.read_text())["constants"]
        return HandTuned(w=float(c["w"]), L=float(c["L"]), trigger=float(c["trigger"]))

    def reset(self, env: SnakeAvoidEnv) -> None:
        self._env = env
        self._active: int | None = None  # index of the obstacle being avoided
        self._done: set[int] = set()

    def act(self, obs: np.ndarray) -> np.ndarray:
        env = self._env
        points = env.core.body_points
        head_y, tail_y = points[0, 1], env.core.tail_y
        obstacles = env.scenario.obstacles
        r = env._config["half_width"]
        if self._active is not None:
            o = obstacles[self._active]
            if tail_y > o.y + o.half_extents()[1] + r:
                self._done.add(self._active)
                self._active = None
                nominal = env._config
                return env.encode_action(nominal["nominal_w"], nominal["nominal_L"], 1e-6)
            return NO_SWITCH
        for j, o in enumerate(obstacles):
            if j not in self._done and o.y - o.half_extents()[1] - head_y <= self.trigger:
                self._active = j
                return env.encode_action(self.w, self.L, 1e-6)
        return NO_SWITCH


@dataclass
class PlannerBudget:
    """Candidates simulated per obstacle: random ones, then refinements of the best few."""

    random: int = 128
    refine: int = 64
    keep: int = 8
    max_wait: int = 14
    max_hold: int = 16
    seed: int = 0


class Planner:
    """Search, obstacle by obstacle, the plan 'wait s steps, switch to (w, L) after a fraction f
    of the interval, hold h steps, return to the nominal gait' that passes the obstacle with the
    best score (success, then clearance, then axis offset and extra path), by simulating every
    candidate from the episode start in the native batch env. Deterministic for a scenario."""

    name = "planner"
    #: Bumped whenever a change could change any plan: the reference planner's results are
    #: cached and reported under its version (with its budget).
    VERSION = 1

    def __init__(self, budget: PlannerBudget | None = None, num_threads: int = 2) -> None:
        self.budget = budget or PlannerBudget()
        self.num_threads = num_threads

    def reset(self, env: SnakeAvoidEnv) -> None:
        self._plan = self.plan(env)
        self._t = 0

    def act(self, obs: np.ndarray) -> np.ndarray:
        a = self._plan[self._t] if self._t < len(self._plan) else NO_SWITCH
        self._t += 1
        return a

    def plan(self, env: SnakeAvoidEnv) -> np.ndarray:
        """The action sequence chosen from env's current state (the episode start after a reset,
        any state of an episode for relabelling), for the obstacles its tail has not passed."""
        rng, r, nominal, here, off_nominal, ahead = self._start(env)
        if off_nominal and not ahead:
            return nominal[None].copy()
        plan: list[np.ndarray] = []
        for o in ahead:
            passing = self._search(rng, here, o, nominal, r, first=off_nominal and not plan)
            chosen = passing[0][1]
            for a in chosen:
                here.step(tuple(float(x) for x in a))
            plan.extend(chosen)
        return np.array(plan, dtype=np.float32).reshape(-1, 3)

    def _start(self, env: SnakeAvoidEnv) -> tuple[np.random.Generator, float, np.ndarray, Any, bool, list[Any]]:
        """(the search's generator, the body's half width, the nominal gait's action, a private
        copy of the episode to advance along the chosen plan (candidates branch off it), whether
        the gait is off the nominal one (mid-episode: "return to it now" is then a candidate),
        the obstacles the tail has not passed, by y)."""
        cfg = env._config
        r = cfg["half_width"]
        nominal = env.encode_action(cfg["nominal_w"], cfg["nominal_L"], 1e-6)
        here = env.core.copy()
        off_nominal = not np.allclose(here.gait[:2], (cfg["nominal_w"], cfg["nominal_L"]))
        tail_y = here.tail_y
        ahead = sorted((o for o in env.scenario.obstacles if o.y + o.half_extents()[1] + r > tail_y), key=lambda o: o.y)
        return np.random.default_rng(self.budget.seed), r, nominal, here, off_nominal, ahead

    def _search(
        self, rng: np.random.Generator, here: Any, o: Any, nominal: np.ndarray, r: float, first: bool
    ) -> list[tuple[float, np.ndarray]]:
        """Candidate plans past obstacle `o` from state `here`, best first, as (score, actions):
        random candidates, then refinements of the best `keep`; the best of each refinement
        group (its seed candidate or one of its refinements), so the plans differ."""
        finish = o.y + o.half_extents()[1] + r
        params = self._random_params(rng, self.budget.random)
        if first:  # mid-episode off the nominal gait: "return to it now" is a candidate too
            params = np.vstack([params, (0, 0, self.budget.max_hold, nominal[0], nominal[1])])
        scores, schedules, ends = self._evaluate(here, params, nominal, finish)
        best = np.argsort(-scores)[: self.budget.keep]
        per_group = self.budget.refine // self.budget.keep
        refined = np.concatenate([self._perturb(rng, params[b], per_group) for b in best])
        s2, sch2, end2 = self._evaluate(here, refined, nominal, finish)
        all_scores = np.concatenate([scores, s2])
        all_schedules, all_ends = schedules + sch2, np.concatenate([ends, end2])
        # Index k of the overall best first (as VERSION 1 chose), then each group's best.
        k = int(np.argmax(all_scores))
        ranked = [k]
        for g, b in enumerate(best):
            members = [int(b), *range(len(scores) + g * per_group, len(scores) + (g + 1) * per_group)]
            top = max(members, key=lambda m: all_scores[m])
            if top not in ranked:
                ranked.append(top)
        ranked = [ranked[0], *sorted(ranked[1:], key=lambda m: -all_scores[m])]
        return [(float(all_scores[m]), all_schedules[m][: all_ends[m]]) for m in ranked]

    def _random_params(self, rng: np.random.Generator, count: int) -> np.ndarray:
        """Rows (wait, fraction, hold, a_w, a_L); row 0 is 'never switch'."""
        b = self.budget
        p = np.column_stack(
            [
                rng.integers(0, b.max_wait + 1, count),
                rng.uniform(0.0, 1.0, count),
                rng.integers(1, b.max_hold + 1, count),
                rng.uniform(-1, 1, count),
                rng.uniform(-1, 1, count),
            ]
        ).astype(np.float64)
        p[0] = (-1, 0, 0, 0, 0)
        return p

    def _perturb(self, rng: np.random.Generator, row: np.ndarray, count: int) -> np.ndarray:
        if row[0] < 0:
            return self._random_params(rng, count)
        p = np.repeat(row[None], count, axis=0)
        p[:, 0] = np.clip(p[:, 0] + rng.integers(-1, 2, count), 0, self.budget.max_wait)
        p[:, 1] = np.clip(p[:, 1] + rng.normal(0, 0.15, count), 0.0, 1.0)
        p[:, 2] = np.clip(p[:, 2] + rng.integers(-2, 3, count), 1, self.budget.max_hold)
        p[:, 3:] = np.clip(p[:, 3:] + rng.normal(0, 0.15, (count, 2)), -1, 1)
        return p

    def _schedule(self, row: np.ndarray, nominal: np.ndarray, horizon: int) -> np.ndarray:
        sched = np.tile(NO_SWITCH, (horizon, 1))
        wait, frac, hold, aw, al = row
        if wait >= 0:
            t = int(wait)
            sched[t] = (aw, al, max(frac, 1e-6))
            sched[min(t + int(hold), horizon - 1)] = nominal
        return sched

    def _evaluate(
        self, here: Any, params: np.ndarray, nominal: np.ndarray, finish: float
    ) -> tuple[np.ndarray, list[np.ndarray], np.ndarray]:
        """Score every candidate by simulating it from `here` until the tail passes `finish`."""
        k = len(params)
        horizon = 160
        schedules = [self._schedule(row, nominal, horizon) for row in params]
        stacked = np.stack(schedules).astype(np.float64)
        batch = here.clone_batch(k, self.num_threads)
        alive = np.ones(k, dtype=bool)
        passed = np.zeros(k, dtype=bool)
        ends = np.full(k, horizon)
        for t in range(horizon):
            _, _, terminated, info = batch.step(stacked[:, t], [None] * k, alive.tolist(), observe=False)
            crossed = alive & (batch.tail_y() > finish) & ~info["contact"] & ~info["numerical_failure"]
            passed |= crossed
            ends[crossed] = t + 1
            alive &= ~(terminated | crossed)
            if not alive.any():
                break
        scores = np.empty(k)
        for i in range(k):
            s = batch.stats(i)
            if passed[i]:
                scores[i] = 10.0 + 10.0 * min(s["min_clearance"], 0.3) - abs(s["axis_offset"]) - 2.0 * s["extra_path"]
            else:
                scores[i] = -100.0 + s["progress"]
        return scores, schedules, ends


@dataclass
class BeamBudget(PlannerBudget):
    """PlannerBudget, and the beam: partial plans kept after each obstacle, and the distinct
    plans past the next obstacle tried from each."""

    beam: int = 4
    branch: int = 3


class BeamPlanner(Planner):
    """The Planner's search, but keeping after each obstacle the `beam` best partial plans by
    their summed scores, each extended by its `branch` best distinct plans past the next
    obstacle: a plan that passes one obstacle well but leaves the body badly placed for the next
    can lose to another. About beam x branch / 2 times the Planner's cost from the second
    obstacle on. Deterministic for a scenario."""

    name = "beam"
    VERSION = 1
    budget: BeamBudget

    def __init__(self, budget: BeamBudget | None = None, num_threads: int = 2) -> None:
        super().__init__(budget or BeamBudget(), num_threads)

    def plan(self, env: SnakeAvoidEnv) -> np.ndarray:
        rng, r, nominal, start, off_nominal, ahead = self._start(env)
        if off_nominal and not ahead:
            return nominal[None].copy()
        beams: list[tuple[float, Any, list[np.ndarray]]] = [(0.0, start, [])]
        for j, o in enumerate(ahead):
            children = []
            for total, state, plan in beams:
                for score, chosen in self._search(rng, state, o, nominal, r, first=off_nominal and j == 0)[
                    : self.budget.branch
                ]:
                    child = state.copy()
                    for a in chosen:
                        child.step(tuple(float(x) for x in a))
                    children.append((total + score, child, [*plan, *chosen]))
            children.sort(key=lambda c: -c[0])  # stable: ties keep the search's order
            beams = children[: self.budget.beam]
        return np.array(beams[0][2], dtype=np.float32).reshape(-1, 3)


#: The search planners by name, with their budget types.
SEARCH_PLANNERS: dict[str, tuple[type[Planner], type[PlannerBudget]]] = {
    "planner": (Planner, PlannerBudget),
    "beam": (BeamPlanner, BeamBudget),
}


def search_planner(name: str, **budget: Any) -> Planner:
    """A search planner by name (planner, beam) with its budget's fields as keywords."""
    planner, budget_type = SEARCH_PLANNERS[name]
    return planner(budget_type(**budget))


def make(name: str) -> Policy:
    """A baseline by name: no_switch, handtuned, planner, beam."""
    if name == "no_switch":
        return NoSwitch()
    if name == "handtuned":
        return HandTuned.tuned()
    if name in SEARCH_PLANNERS:
        return search_planner(name)
    raise _core.InvalidParameterError(f"invalid baseline = {name!r}: allowed no_switch, handtuned, planner, beam")


__all__ = [
    "SEARCH_PLANNERS",
    "BeamBudget",
    "BeamPlanner",
    "HandTuned",
    "NoSwitch",
    "Planner",
    "PlannerBudget",
    "Policy",
    "make",
    "search_planner",
]
