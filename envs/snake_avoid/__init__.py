"""SnakeAvoid: a wheeled snake robot that avoids obstacles by switching its serpenoid trace.

`import snake_avoid` registers ``SnakeAvoid-v0``; ``gymnasium.make("snake_avoid:SnakeAvoid-v0")``
works without the import. The low-level simulator is :class:`Simulator`.
"""

from snake_avoid._core import (
    OBS_DIM,
    InfeasibleSwitchError,
    InvalidParameterError,
    NumericalError,
    Simulator,
)

__all__ = [
    "OBS_DIM",
    "InfeasibleSwitchError",
    "InvalidParameterError",
    "NumericalError",
    "Simulator",
    "register_envs",
]

__version__ = "0.1.0"


def register_envs() -> None:
    """Register SnakeAvoid-v0 with Gymnasium (idempotent)."""
    from gymnasium.envs.registration import register, registry

    if "SnakeAvoid-v0" in registry:
        return
    register(
        id="SnakeAvoid-v0",
        entry_point="snake_avoid.env:SnakeAvoidEnv",
        vector_entry_point="snake_avoid.vector:SnakeAvoidVectorEnv",
        max_episode_steps=200,
    )


register_envs()
