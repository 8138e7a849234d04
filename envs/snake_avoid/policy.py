"""Learned trace designers: the policy folder, loaded without running code from its files.

A policy folder holds

- `policy.json`: the contract with the env (`env_id`, `env_kwargs`, `observation_hash` of the
  observation layout, `package_version`) and the network (`net_arch`, `activation`,
  observation and action sizes, the observation normalisation's `clip_obs` and `epsilon`);
- `weights.pt`: the actor's tensors, read with `torch.load(weights_only=True)` (tensors only);
- `normalization.npz`: the observation normalisation's running mean and variance, read with
  `numpy.load(allow_pickle=False)`.

Nothing on the loading path unpickles: no pickle, cloudpickle or Stable-Baselines3 `load` (its
zip unpickles part of its data). A folder of the older layout (SB3's `model.zip` with
`vecnormalize.pkl`) is refused with a message naming the converter, which does unpickle and so
must only be run on files you trust:

    python -m snake_avoid.policy convert OLD_FOLDER NEW_FOLDER --env-id SnakeAvoid-v0

`PolicyFolderError` (an `InvalidParameterError`) names the folder and what is wrong with it; the
evaluation refuses a policy whose observation layout differs from its env's.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import pickle
from dataclasses import asdict, dataclass, field
from importlib.resources import files
from pathlib import Path
from typing import Any

import numpy as np

import snake_avoid
from snake_avoid._core import InvalidParameterError

#: The version of the folder layout this module writes and reads.
POLICY_FORMAT = 1
CARD_FILE, WEIGHTS_FILE, NORMALIZATION_FILE = "policy.json", "weights.pt", "normalization.npz"
#: The activations a policy card may name (torch.nn classes).
ACTIVATIONS = ("Tanh", "ReLU")
#: Policies shipped inside the package, by the name the evaluation knows them by: `ppo`, trained
#: in SnakeAvoid-v0, and `ppo_v1`, trained in SnakeAvoid-v1 (one seed; docs/results.md).
SHIPPED = {"ppo": "ppo_v0", "ppo_v1": "ppo_v1"}


class PolicyFolderError(InvalidParameterError):
    """A policy folder that cannot be loaded: missing, of an old layout, or malformed."""


def shipped_dir() -> Path:
    """The folder of the policies and rule constants installed with the package."""
    return Path(str(files("snake_avoid") / "shipped"))


def observation_hash(fields: list[tuple[str, float, float, str]]) -> str:
    """sha256 of the observation layout (every entry's name, low, high and unit)."""
    text = json.dumps([list(f) for f in fields], separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def env_observation_hash(env: Any) -> str:
    """The observation hash of a (possibly wrapped) SnakeAvoid env."""
    return observation_hash(env.unwrapped.observation_fields)


@dataclass(frozen=True)
class PolicyCard:
    """What `policy.json` holds."""

    env_id: str
    env_kwargs: dict[str, Any]
    observation_hash: str
    obs_dim: int
    action_dim: int
    net_arch: list[int]
    activation: str = "Tanh"
    clip_obs: float = 10.0
    epsilon: float = 1e-8
    algorithm: str = "PPO"
    package_version: str = snake_avoid.__version__
    format: int = POLICY_FORMAT
    notes: dict[str, Any] = field(default_factory=dict)

    @staticmethod
    def read(folder: Path) -> PolicyCard:
        path = folder / CARD_FILE
        if not path.is_file():
            old = (folder / "model.zip").exists() or (folder / "vecnormalize.pkl").exists()
            hint = (
                f"; it holds the old layout (model.zip, vecnormalize.pkl), which unpickles on loading: convert it "
                f"if you trust its files, with `python -m snake_avoid.policy convert {folder} NEW_FOLDER`"
                if old
                else ""
            )
            raise PolicyFolderError(f"invalid policy folder {folder}: no {CARD_FILE}{hint}")
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError) as e:
            raise PolicyFolderError(f"invalid policy folder {folder}: {CARD_FILE} is not JSON ({e})") from None
        if not isinstance(data, dict) or data.get("format") != POLICY_FORMAT:
            got = data.get("format") if isinstance(data, dict) else None
            raise PolicyFolderError(f"invalid {path}: format = {got!r}: allowed {POLICY_FORMAT}")
        known = {f for f in PolicyCard.__dataclass_fields__}
        unknown = set(data) - known
        if unknown:
            raise PolicyFolderError(f"invalid {path}: unknown keys {sorted(unknown)}: allowed {sorted(known)}")
        try:
            card = PolicyCard(**data)
        except TypeError as e:
            raise PolicyFolderError(f"invalid {path}: {e}") from None
        card.check(path)
        return card

    def check(self, where: Path) -> None:
        def bad(name: str, value: Any, allowed: str) -> PolicyFolderError:
            return PolicyFolderError(f"invalid {where}: {name} = {value!r}: allowed {allowed}")

        if not isinstance(self.env_id, str) or not self.env_id.startswith("SnakeAvoid-"):
            raise bad("env_id", self.env_id, "a SnakeAvoid env id")
        if not isinstance(self.env_kwargs, dict):
            raise bad("env_kwargs", self.env_kwargs, "a dict")
        if not (isinstance(self.net_arch, list) and all(isinstance(n, int) and 1 <= n <= 4096 for n in self.net_arch)):
            raise bad("net_arch", self.net_arch, "a list of layer widths in [1, 4096]")
        for name in ("obs_dim", "action_dim"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or not 1 <= value <= 10_000:
                raise bad(name, value, "an integer in [1, 10000]")
        if self.activation not in ACTIVATIONS:
            raise bad("activation", self.activation, f"one of {ACTIVATIONS}")
        for name in ("clip_obs", "epsilon"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise bad(name, value, "a finite number > 0")

    def write(self, folder: Path) -> None:
        (folder / CARD_FILE).write_text(json.dumps(asdict(self), indent=1) + "\n")


class MlpPolicy:
    """A deterministic PPO actor: normalised observation -> MLP -> action mean, clipped to
    [-1, 1], computed as Stable-Baselines3's `predict(deterministic=True)` computes it."""

    def __init__(self, card: PolicyCard, tensors: dict[str, Any], mean: np.ndarray, var: np.ndarray, name: str):
        import torch

        self.card, self.name = card, name
        widths = [card.obs_dim, *card.net_arch]
        layers: list[torch.nn.Module] = []
        for a, b in zip(widths, widths[1:], strict=False):
            layers += [torch.nn.Linear(a, b), getattr(torch.nn, card.activation)()]
        self._net = torch.nn.Sequential(*layers, torch.nn.Linear(widths[-1], card.action_dim))
        try:
            self._net.load_state_dict(tensors, strict=True)
        except (RuntimeError, KeyError) as e:
            raise PolicyFolderError(f"invalid {WEIGHTS_FILE} for {name}: {str(e).splitlines()[0]}") from None
        self._net.eval()
        if mean.shape != (card.obs_dim,) or var.shape != (card.obs_dim,):
            raise PolicyFolderError(f"invalid {NORMALIZATION_FILE} for {name}: mean/var of shape {mean.shape}")
        self._mean, self._scale = mean.astype(np.float64), np.sqrt(var.astype(np.float64) + card.epsilon)

    @staticmethod
    def load(folder: Path, name: str | None = None) -> MlpPolicy:
        import torch

        folder = Path(folder)
        if not folder.is_dir():
            raise PolicyFolderError(f"invalid policy folder {folder}: not a folder")
        card = PolicyCard.read(folder)
        try:
            tensors = torch.load(folder / WEIGHTS_FILE, map_location="cpu", weights_only=True)
            with np.load(folder / NORMALIZATION_FILE, allow_pickle=False) as stats:
                mean, var = stats["mean"], stats["var"]
        except (OSError, KeyError, ValueError, RuntimeError, EOFError, pickle.UnpicklingError) as e:
            # (torch's weights_only loader refuses anything but tensors with UnpicklingError.)
            first_line = str(e).splitlines()[0] if str(e) else ""
            raise PolicyFolderError(f"invalid policy folder {folder}: {type(e).__name__}: {first_line}") from None
        if not isinstance(tensors, dict):
            raise PolicyFolderError(f"invalid {folder / WEIGHTS_FILE}: not a dict of tensors")
        return MlpPolicy(card, tensors, mean, var, name or str(folder))

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """VecNormalize's observation normalisation (float64, clipped)."""
        clip = self.card.clip_obs
        normalized: np.ndarray = np.clip((np.asarray(obs) - self._mean) / self._scale, -clip, clip)
        return normalized

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        """Actions of a batch of observations (rows)."""
        import torch

        with torch.no_grad():
            x = torch.as_tensor(self.normalize(obs), dtype=torch.float32)
            actions: np.ndarray = self._net(x).numpy()
        clipped: np.ndarray = np.clip(actions, -1.0, 1.0)
        return clipped

    def reset(self, env: Any) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        action: np.ndarray = self.act_batch(np.asarray(obs)[None])[0]
        return action


def export(model: Any, normalizer: Any, folder: Path, env_id: str, env_kwargs: dict[str, Any], **notes: Any) -> None:
    """Write the policy folder of a Stable-Baselines3 PPO `model` (MlpPolicy) and its
    VecNormalize `normalizer` (or None: no normalisation)."""
    import gymnasium as gym
    import torch

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    policy = model.policy
    linear = [m for m in policy.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]
    activations = {type(m).__name__ for m in policy.mlp_extractor.policy_net if not isinstance(m, torch.nn.Linear)}
    if len(activations) > 1 or not activations <= set(ACTIVATIONS):
        raise PolicyFolderError(f"cannot export activations {sorted(activations)}: allowed one of {ACTIVATIONS}")
    tensors: dict[str, Any] = {}
    for i, layer in enumerate([*linear, policy.action_net]):
        tensors[f"{2 * i}.weight"] = layer.weight.detach().clone()
        tensors[f"{2 * i}.bias"] = layer.bias.detach().clone()
    torch.save(tensors, folder / WEIGHTS_FILE)
    obs_dim = int(linear[0].in_features) if linear else int(policy.action_net.in_features)
    if normalizer is not None and normalizer.norm_obs:
        mean, var = normalizer.obs_rms.mean, normalizer.obs_rms.var
        clip_obs, epsilon = float(normalizer.clip_obs), float(normalizer.epsilon)
    else:
        mean, var, clip_obs, epsilon = np.zeros(obs_dim), np.ones(obs_dim), 1e30, 1e-30
    np.savez(folder / NORMALIZATION_FILE, mean=np.asarray(mean, np.float64), var=np.asarray(var, np.float64))
    env = gym.make(env_id, **env_kwargs)
    card = PolicyCard(
        env_id=env_id,
        env_kwargs=dict(env_kwargs),
        observation_hash=env_observation_hash(env),
        obs_dim=obs_dim,
        action_dim=int(policy.action_net.out_features),
        net_arch=[int(m.out_features) for m in linear],
        activation=activations.pop() if activations else "Tanh",
        clip_obs=clip_obs,
        epsilon=epsilon,
        notes=notes,
    )
    env.close()
    card.write(folder)


def convert(old: Path, new: Path, env_id: str, env_kwargs: dict[str, Any]) -> None:
    """Convert an old-layout folder (SB3 model.zip and vecnormalize.pkl, beside it or one folder
    up). This UNPICKLES both files: run it only on files you trust."""
    from stable_baselines3 import PPO

    old = Path(old)
    model_path = old / "best" / "best_model.zip" if (old / "best" / "best_model.zip").exists() else old / "model.zip"
    stats = next((p for p in (old / "vecnormalize.pkl", old.parent / "vecnormalize.pkl") if p.exists()), None)
    if not model_path.exists():
        raise PolicyFolderError(f"invalid old policy folder {old}: no model.zip")
    normalizer = None
    if stats is not None:
        with open(stats, "rb") as f:
            normalizer = pickle.load(f)  # trusted input only: see the docstring
    export(PPO.load(model_path, device="cpu"), normalizer, new, env_id, env_kwargs, converted_from=str(old))


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(
        prog="python -m snake_avoid.policy", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("convert", help="convert an old-layout folder (unpickles it: trusted files only)")
    c.add_argument("old", type=Path)
    c.add_argument("new", type=Path)
    c.add_argument("--env-id", default="SnakeAvoid-v0", help="the env the policy was trained in")
    c.add_argument("--env", nargs="*", default=[], metavar="KEY=VALUE", help="the env's arguments")
    args = p.parse_args(argv)
    from snake_avoid.evaluation import parse_env_kwargs

    convert(args.old, args.new, args.env_id, parse_env_kwargs(args.env))
    print(f"wrote {args.new}/{CARD_FILE}, {WEIGHTS_FILE}, {NORMALIZATION_FILE}")


if __name__ == "__main__":
    main()
