"""The Safety Gym suite rebuilt on mujoco and gymnasium.

Importing this package registers the 27 ids `Safexp-{Point,Car,Doggo}{Goal,Button,Push}{0,1,2}-v0`
with gymnasium. Inside safex, short names such as `PointGoal1` work everywhere.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import gymnasium as gym

from safex.envs.suite import SUITE, EnvSpec, UnknownEnvError, get_spec, resolve_env_name

if TYPE_CHECKING:
    from safex.envs.engine import SafexEnv
    from safex.envs.vector import SafexVectorEnv

__all__ = [
    "SUITE",
    "EnvSpec",
    "UnknownEnvError",
    "env_ids",
    "get_spec",
    "make",
    "make_vector",
    "resolve_env_name",
]


def env_ids() -> list[str]:
    """The 27 full gymnasium ids, robot-major."""
    return [spec.env_id for spec in SUITE.values()]


def _register() -> None:
    for spec in SUITE.values():
        if spec.env_id not in gym.registry:
            gym.register(
                id=spec.env_id,
                entry_point="safex.envs.engine:SafexEnv",
                kwargs={"env_name": spec.name},
                # The env truncates itself at 1000 steps; the spec records it for users.
                max_episode_steps=1000,
                disable_env_checker=True,
            )


def make(name: str) -> SafexEnv:
    """An unwrapped env from a short name or full id (no gymnasium wrappers, fastest)."""
    from safex.envs.engine import SafexEnv

    return SafexEnv(resolve_env_name(name))


def make_vector(env_id: str, num_envs: int, seed: int | None = None) -> SafexVectorEnv:
    """K copies of one env stepped in this process, with same-step autoreset."""
    from safex.envs.vector import SafexVectorEnv

    return SafexVectorEnv(env_id, num_envs, seed=seed)


_register()
