"""The native batched SnakeAvoid-v0: all sub-environments step in Rust, in parallel on the core's
worker threads, with the GIL released. Sub-environment i draws its scenarios from its own
generator seeded with seed + i, exactly as N single environments reset with seeds seed, seed + 1,
..., so a vector env gives the same trajectories as N single ones.

Ended episodes restart inside the core's step (`BatchEnv.step_autoreset`, both autoreset
modes), so a step is one call into Rust: the core draws each new episode's scenario itself, from
the sub-env's generator (numpy's PCG64, whose state `reset` hands over; `snake_core::scenarios`
draws what `snake_avoid.scenarios.sample` draws)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.error import ResetNeeded
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from snake_avoid import _core
from snake_avoid.env import (
    RESET_OPTION_KEYS,
    action_space,
    body_length,
    camera_frame,
    check_actions,
    check_options,
    check_seed,
    core_config,
    noise_state,
    observation_fields,
    observation_space,
    render_kwargs,
)
from snake_avoid.scenarios import Scenario, sample

AUTORESET_MODES = {AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP}
#: The entries of the core's info that are not 0 for a sub-env restarted by a NEXT_STEP step
#: (besides `clearance`, the reset info's one entry).
NEXT_STEP_RESET_STALE = ("min_clearance", "episode_min_clearance")


def core_actions(actions: Any) -> np.ndarray:
    """`actions` as the core's autoreset steps take them: a float64 or float32 array (the core
    widens float32 exactly), anything else checked and converted to float64 (`check_actions`)."""
    if isinstance(actions, np.ndarray) and actions.dtype in (np.float64, np.float32):
        return actions
    return check_actions(actions)


def pcg64_state(rng: np.random.Generator) -> tuple[int, int, bool, int]:
    """The state of `rng`'s PCG64 as `_core.BatchEnv.set_source` takes it."""
    state = rng.bit_generator.state
    if state["bit_generator"] != "PCG64":
        raise _core.InvalidParameterError(f"invalid bit generator {state['bit_generator']}: allowed PCG64")
    return state["state"]["state"], state["state"]["inc"], bool(state["has_uint32"]), state["uinteger"]


def read_only(mask: np.ndarray) -> np.ndarray:
    """`mask` (a new array), made read-only: a vector info's masks are shared between keys."""
    mask.flags.writeable = False
    return mask


class InfoLayout:
    """Builds a step's vector info as Gymnasium's `VectorEnv._add_info` does from the sub-envs'
    infos: each key with its `_key` mask of the sub-envs whose info has it (bool, one entry per
    sub-env), the entries of the others 0, a key no sub-env has left out. The masks are
    read-only and may be shared between keys and steps (Gymnasium makes a writable one per
    key); the entries are arrays of their own.

    It starts from the core's columns (every sub-env's step info as a dict of arrays), which it
    changes in place. A step restarts about one sub-env in two (16 envs, random actions), so the
    restarts' path is kept cheap too: single entries set, no boolean indexing."""

    def __init__(self, columns: dict[str, np.ndarray]) -> None:
        n = len(columns["clearance"])
        self.num_envs = n
        self.mask_names = ["_" + key for key in columns]
        self.step_masks = [name for name in self.mask_names if name != "_clearance"]
        #: The entries of a step info other than `clearance`.
        self.step_keys = [key for key in columns if key != "clearance"]
        self.all_true = read_only(np.ones(n, dtype=np.bool_))
        self.true_masks = dict.fromkeys(self.mask_names, self.all_true)
        by_dtype: dict[np.dtype[Any], list[str]] = {}
        for key, value in columns.items():
            by_dtype.setdefault(value.dtype, []).append(key)
        self.by_dtype = list(by_dtype.items())

    def stepped(self, columns: dict[str, np.ndarray]) -> dict[str, Any]:
        """Every sub-env's info is its step info."""
        columns.update(self.true_masks)
        return columns

    def reset(self, columns: dict[str, np.ndarray], rows: np.ndarray, stale: Sequence[str]) -> dict[str, Any]:
        """The sub-envs of `rows` (a bool mask) have their reset info instead, whose one entry,
        `clearance`, the column must hold already; of their other entries those named in
        `stale` are set to 0 (the others must be 0 already)."""
        reset = rows.nonzero()[0].tolist()
        if len(reset) == self.num_envs:
            return {"clearance": columns["clearance"], "_clearance": self.all_true}
        for key in stale:
            value = columns[key]
            for i in reset:
                value[i] = 0
        columns.update(dict.fromkeys(self.step_masks, read_only(~rows)))
        columns["_clearance"] = self.all_true
        return columns

    def only(self, columns: dict[str, np.ndarray], rows: np.ndarray) -> dict[str, Any]:
        """A new info of the sub-envs of `rows` only (a bool mask with at least one True)."""
        keep = rows.nonzero()[0].tolist()
        info: dict[str, Any] = {}
        for dtype, keys in self.by_dtype:
            for key, row in zip(keys, np.zeros((len(keys), self.num_envs), dtype=dtype), strict=True):
                value = columns[key]
                for i in keep:
                    row[i] = value[i]
                info[key] = row
        info.update(dict.fromkeys(self.mask_names, read_only(rows.copy())))
        return info


class SnakeAvoidVectorEnv(VectorEnv):
    """`gymnasium.make_vec("SnakeAvoid-v0", num_envs=N)`.

    Arguments: those of `SnakeAvoidEnv` (`scenario_family` may also be a list, one family per
    sub-env), plus `num_envs`, `num_threads` (default: the machine's core count, at most
    `num_envs`), `max_episode_steps` (from the registration) and
    `autoreset_mode`:

    - `AutoresetMode.NEXT_STEP` (default, Gymnasium's): the step after an episode ends resets
      that sub-env, ignores its action and returns its first observation with reward 0;
    - `AutoresetMode.SAME_STEP`: the sub-env is reset in the same step; the observation is the
      new episode's first one, `info["final_obs"]` (an object array, None for the sub-envs that
      did not end) holds the last one and `info["final_info"]` the last step's info.

    `info` follows Gymnasium's vector convention exactly as `gymnasium.make_vec(...,
    vectorization_mode="sync")` of single envs gives it, key by key and dtype by dtype: a dict
    of arrays (one entry per sub-env) with the keys of the single env's info, each with its
    `_key` bool mask of the sub-envs whose info has it (0 for the others). A sub-env that reset
    in the step has the reset's info, `clearance` only; `final_info` is such a dict too, with
    masks, `_final_obs` and `_final_info` mark the sub-envs that ended. The step's masks are
    read-only (they may be shared between keys and steps). Stable-Baselines3's step (`step_sb3`)
    builds no masks.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        scenario_family: str | Sequence[str] = "mixed",
        render_mode: str | None = None,
        num_threads: int | None = None,
        max_episode_steps: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        scenario_kwargs: dict[str, Any] | None = None,
        **kwargs: Any,
    ) -> None:
        #: The arguments it was made with: what it pickles (see `__getstate__`).
        self._arguments: dict[str, Any] = {
            "num_envs": num_envs,
            "scenario_family": scenario_family,
            "render_mode": render_mode,
            "num_threads": num_threads,
            "max_episode_steps": max_episode_steps,
            "autoreset_mode": autoreset_mode,
            "scenario_kwargs": scenario_kwargs,
            **kwargs,
        }
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or not 1 <= num_envs <= 100_000:
            raise _core.InvalidParameterError(f"invalid num_envs = {num_envs!r}: allowed [1, 100000]")
        threads = num_threads if num_threads is not None else min(os.cpu_count() or 1, num_envs)
        if isinstance(threads, bool) or not isinstance(threads, int):  # (the core checks its range)
            raise _core.InvalidParameterError(f"invalid num_threads = {threads!r}: allowed an integer in [1, 256]")
        if max_episode_steps is not None and not (
            isinstance(max_episode_steps, int) and not isinstance(max_episode_steps, bool) and max_episode_steps >= 1
        ):
            raise _core.InvalidParameterError(
                f"invalid max_episode_steps = {max_episode_steps!r}: allowed None or >= 1"
            )
        mode = AutoresetMode(autoreset_mode)
        if mode not in AUTORESET_MODES:
            raise _core.InvalidParameterError(f"invalid autoreset_mode = {mode}: allowed NEXT_STEP or SAME_STEP")
        if render_mode not in (None, "rgb_array"):
            raise _core.InvalidParameterError(f"invalid render_mode = {render_mode!r}: allowed 'rgb_array' or None")
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.num_envs = num_envs
        self.num_threads = threads
        self.render_mode = render_mode
        families = [scenario_family] * num_envs if isinstance(scenario_family, str) else list(scenario_family)
        if len(families) != num_envs:
            raise _core.InvalidParameterError(
                f"invalid scenario_family: {len(families)} families for num_envs = {num_envs}: "
                "allowed one, or one per sub-env"
            )
        self.families = list(families)
        self.scenario_kwargs = dict(scenario_kwargs or {})
        self.scenario_family = scenario_family if isinstance(scenario_family, str) else tuple(families)
        self.max_episode_steps = max_episode_steps
        frames, kwargs = render_kwargs(kwargs)
        #: The camera and the frame's (width, height) of `render`, as the single env's.
        self.render_view: str | float = frames["render_view"]
        self.render_size: tuple[int, int] = frames["render_size"]
        self._config = core_config(kwargs)
        self.single_observation_space = observation_space(observation_fields(self._config["obstacle_slots"]))
        self.single_action_space = action_space()
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        #: Per sub-env, the scenario of its current episode if the core did not draw it (a pinned
        #: one, or the placeholder before the first reset).
        # (The core checks each family and its parameters as it draws.)
        self._given: list[Scenario] = [sample(f, np.random.default_rng(0), self.scenario_kwargs) for f in self.families]
        self._core = _core.BatchEnv(self._config, [s.core() for s in self._given], threads)
        self._zeros = np.zeros((num_envs, 3))
        self._no_active = [False] * num_envs
        self._autoreset = "same_step" if mode == AutoresetMode.SAME_STEP else "next_step"
        #: How the core's info columns become a vector info (made at the first step).
        self._layout: InfoLayout | None = None

    def __getstate__(self) -> dict[str, Any]:
        """A vector env pickles as its arguments (a creator plus config), so it travels to worker
        processes; the copy is a new env made with them, to be reset (its episodes, generators
        and pinned scenarios are not carried)."""
        return dict(self._arguments)

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(**state)  # type: ignore[misc]

    @property
    def dt(self) -> float:
        """Simulated seconds per env step."""
        return float(self._core.dt)

    @property
    def scenarios(self) -> list[Scenario]:
        """The scenario of each sub-env's current episode."""
        return [
            self._given[i] if (d := self._core.drawn_scenario(i)) is None else Scenario.from_drawn(d)
            for i in range(self.num_envs)
        ]

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if not isinstance(seed, (list, tuple)):
            first_seed = check_seed(seed)
            seeds: list[int | None] = [None if first_seed is None else first_seed + i for i in range(self.num_envs)]
        else:
            seeds = [check_seed(s) for s in seed]
            if len(seeds) != self.num_envs:
                raise _core.InvalidParameterError(f"invalid len(seed) = {len(seeds)}: allowed {self.num_envs}")
        options = check_options(options, (*RESET_OPTION_KEYS, "reset_mask"))
        # Everything is checked before anything changes.
        try:
            mask = np.asarray(options.get("reset_mask", np.ones(self.num_envs, dtype=bool)))
        except (TypeError, ValueError):  # ragged
            mask = np.zeros(0, dtype=object)
        if mask.dtype != np.bool_:
            raise _core.InvalidParameterTypeError(f"invalid reset_mask of dtype {mask.dtype}: allowed bools")
        if mask.shape != (self.num_envs,):
            raise _core.InvalidParameterError(f"invalid reset_mask of shape {mask.shape}: allowed ({self.num_envs},)")
        pinned = options.get("scenario")
        if isinstance(pinned, (list, tuple)) and len(pinned) != self.num_envs:
            raise _core.InvalidParameterError(f"invalid len(scenario) = {len(pinned)}: allowed one, or {self.num_envs}")
        if pinned is not None:
            pinned = [
                Scenario.from_dict(pinned[i] if isinstance(pinned, (list, tuple)) else pinned)
                for i in range(self.num_envs)
            ]
        restarted = np.flatnonzero(mask).tolist()
        # A pinned episode draws nothing: the generator's next scenario is the next episode's.
        resets: list[Any] = [None] * self.num_envs
        for i in restarted:
            resets[i] = "draw" if pinned is None else pinned[i].core()
        # As Gymnasium's vector envs do, a sub-env left out by the mask ignores its seed (but
        # the first reset gives every sub-env its generator).
        first = not hasattr(self, "_seeded")
        for i, s in enumerate(seeds):
            if first or (mask[i] and s is not None):
                # The observation noise's generator is a child of the same seed, as the single
                # env's (an unseeded one: of the entropy drawn for it).
                rng, entropy = seeding.np_random(s)
                self._core.set_source(i, self.families[i], pcg64_state(rng), self.scenario_kwargs)
                self._core.seed_noise(i, noise_state(entropy))
        self._seeded = True
        obs, _, _, _ = self._core.step(self._zeros, resets, self._no_active)
        assert obs is not None  # observe=True: every row observed
        if pinned is not None:
            for i in restarted:
                self._given[i] = pinned[i]
        # The reset sub-envs' info, as the single env's reset gives it (masked as Gymnasium's).
        clearance = np.zeros(self.num_envs)
        for i in restarted:
            clearance[i] = self._core.stats(i)["min_clearance"]
        return obs, {"clearance": clearance, "_clearance": mask.copy()}

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if not hasattr(self, "_seeded"):
            raise ResetNeeded("SnakeAvoidVectorEnv.step() called before reset()")
        # The core checks the actions' shape and finiteness before it changes anything.
        obs, rewards, terminated, truncated, restarted, final_obs, columns = self._core.step_autoreset(
            core_actions(actions), self._autoreset, self.max_episode_steps
        )
        # As the single env's info: switches a Python int (int64 in a vector info; a count, so
        # the view reads the same numbers), clearance its own array.
        columns["switches"] = columns["switches"].view(np.int64)
        columns["clearance"] = columns["clearance"].copy()
        if self._layout is None:
            self._layout = InfoLayout(columns)
        if not np.count_nonzero(restarted):
            return obs, rewards, terminated, truncated, self._layout.stepped(columns)
        if self._autoreset == "next_step":
            # A restarted sub-env only reset: its info is the reset's. The core gives it the new
            # episode's clearance, zero rewards and flags, and the new episode's totals, of
            # which only the smallest clearance is not 0.
            info = self._layout.reset(columns, restarted, NEXT_STEP_RESET_STALE)
            return obs, rewards, terminated, truncated, info
        # Same step: an ended sub-env's step info is in final_info (a dict with masks, as
        # Gymnasium nests it), its last observation in final_obs (None for the others), and its
        # info is the new episode's reset info.
        ended = restarted
        assert final_obs is not None  # same_step: the core returns the ended sub-envs' last rows
        final = np.full(self.num_envs, None, dtype=object)
        mask = read_only(ended.copy())
        head = {"final_obs": final, "_final_obs": mask, "final_info": self._layout.only(columns, ended)}
        head["_final_info"] = mask
        clearance = columns["clearance"]
        for i in ended.nonzero()[0].tolist():
            final[i] = final_obs[i]
            clearance[i] = self._core.stats(i)["min_clearance"]
        head.update(self._layout.reset(columns, ended, self._layout.step_keys))
        return obs, rewards, terminated, truncated, head

    def step_sb3(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        """The step of Stable-Baselines3's `VecEnv` (for `snake_avoid.sb3.NativeVecEnv`), built in
        the core: (obs, float32 rewards, dones, a list of info dicts), same-step autoreset. Each
        info holds the step's `is_success`, `contact` and `min_clearance`; those of ended episodes
        also the episode's `switches`, `energy` and `numerical_failure`, and
        `terminal_observation`, `TimeLimit.truncated` and `episode` = {r, l}."""
        if self._autoreset != "same_step":
            raise _core.InvalidParameterError(
                f"invalid autoreset_mode = {self.metadata['autoreset_mode']} for step_sb3: allowed SAME_STEP"
            )
        if not hasattr(self, "_seeded"):
            raise ResetNeeded("SnakeAvoidVectorEnv.step_sb3() called before reset()")
        return self._core.step_sb3(core_actions(actions), self.max_episode_steps)

    def episode_stats(self, i: int) -> dict[str, Any]:
        """Totals of sub-env i's current (or just ended) episode."""
        return dict(self._core.stats(i))

    def render(self) -> tuple[np.ndarray, ...] | None:
        """The sub-envs' frames (a tuple, as Gymnasium's vector envs give them, which its vector
        `RecordVideo` tiles) in "rgb_array" mode, else None."""
        if self.render_mode != "rgb_array":
            return None
        return tuple(self.get_images())

    def get_images(self, indices: Sequence[int] | None = None) -> list[np.ndarray]:
        """The frames of the sub-envs `indices` (default: all) whatever the render mode, each as
        the single env's `render` gives it (`render_view`, `render_size`)."""
        chosen = range(self.num_envs) if indices is None else indices
        return [self.frame(i) for i in chosen]

    def frame(self, i: int, view: str | float | None = None, size: tuple[int, int] | None = None) -> np.ndarray:
        """Sub-env i's frame, as `SnakeAvoidEnv.frame` draws it."""
        if not 0 <= i < self.num_envs:
            raise _core.InvalidParameterError(f"invalid i = {i}: allowed [0, {self.num_envs})")
        frames, _ = render_kwargs(
            {"render_view": self.render_view if view is None else view, "render_size": size or self.render_size}
        )
        course = None
        if frames["render_view"] == "scenario":
            course = (self.scenarios[i], float(self._core.tail_y()[i]), float(self._core.stats(i)["progress"]))

        def render(width: int, height: int, metres: float) -> np.ndarray:
            return self._core.render(i, width, height, metres)

        return camera_frame(render, body_length(self._config), frames["render_view"], frames["render_size"], course)
