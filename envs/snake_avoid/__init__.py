"""SnakeAvoid: a wheeled snake robot that avoids obstacles by switching its serpenoid trace.

`import snake_avoid` registers ``SnakeAvoid-v0``; ``gymnasium.make("snake_avoid:SnakeAvoid-v0")``
works without the import. The low-level simulator is :class:`Simulator`.
"""

from importlib import metadata as _metadata

from snake_avoid._core import (
    OBS_DIM,
    InfeasibleSwitchError,
    InvalidParameterError,
    InvalidParameterTypeError,
    NumericalError,
    Simulator,
)

__all__ = [
    "OBS_DIM",
    "InfeasibleSwitchError",
    "InvalidParameterError",
    "InvalidParameterTypeError",
    "MODEL_ERROR",
    "NumericalError",
    "Simulator",
    "register_envs",
]

try:  # the installed package's metadata, whose version is the Cargo workspace's
    __version__ = _metadata.version("snake_avoid")
except _metadata.PackageNotFoundError:  # pragma: no cover - a source tree never installed
    __version__ = "0+unknown"


#: The arguments SnakeAvoid-v1 is registered with: six obstacle slots, shown from 6 m ahead of
#: the head, and the dense scenes by default (v0: three slots, no look-ahead limit, `mixed`).
V1_KWARGS = {"scenario_family": "dense", "obstacle_slots": 6, "look_ahead": 6.0}

#: The env arguments of issue 20's model-error condition (docs/model.md §3, "Model error"): the
#: controller believes the links twice as heavy and the friction half of the plant's, sees every
#: measured length of its observation with 5 cm of Gaussian noise, and each joint torque is
#: limited to 5 N m (the default is 10). `gym.make("SnakeAvoid-v1", **MODEL_ERROR)`, or
#: `python -m snake_avoid.evaluation --env controller_mass_scale=2 controller_friction_scale=0.5
#: observation_noise=0.05 torque_limit=5`.
MODEL_ERROR = {
    "controller_mass_scale": 2.0,
    "controller_friction_scale": 0.5,
    "observation_noise": 0.05,
    "torque_limit": 5.0,
}


def register_envs() -> None:
    """Register SnakeAvoid-v0 and SnakeAvoid-v1 with Gymnasium (idempotent)."""
    from gymnasium.envs.registration import register, registry

    if "SnakeAvoid-v1" in registry:
        return
    register(
        id="SnakeAvoid-v0",
        entry_point="snake_avoid.env:SnakeAvoidEnv",
        vector_entry_point="snake_avoid.vector:SnakeAvoidVectorEnv",
        max_episode_steps=200,
    )
    # Dense scenes run up to ~60 m: 400 steps (200 s) leave room for slow robots (speed 0.5).
    register(
        id="SnakeAvoid-v1",
        entry_point="snake_avoid.env:SnakeAvoidEnv",
        vector_entry_point="snake_avoid.vector:SnakeAvoidVectorEnv",
        max_episode_steps=400,
        kwargs=dict(V1_KWARGS),
    )


register_envs()
