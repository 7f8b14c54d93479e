"""Safety-Gymnasium's Goal and Button tasks (`Safety{Point,Car}{Goal,Button}{0,1,2}-v0`) on
the Safety Gym rebuild's engine.

Levels 1 and 2 of Point and Car are 8 of the 14 envs of OmniSafe's on-policy benchmark
table. Safety-Gymnasium 1.0.0 (`safety_gymnasium/tasks/safe_navigation/{goal,button}/
*_level{0,1,2}.py`, `assets/geoms`, `assets/free_geoms`, `assets/mocaps`, `bases/`,
`builder.py`) keeps Safety Gym's scenes:
element counts, sizes, keepouts, extents, rewards (distance decrease plus 1 at the goal),
0/1 costs, 1000-step episodes, 10 substeps and the Point and Car models. What differs, and
what each id here reproduces on top of the `Safexp-*` spec (`EnvSpec.sgym`):

- observation order: the robot's sensors as its agent lists them (accelerometer,
  velocimeter, gyro, magnetometer, then Car's ballangvel_rear and ballquat_rear), then the
  lidars in object registration order (Goal: goal, hazards, vases; Button: buttons, goal,
  hazards, gremlins), not alphabetical; the sizes are the same (Point 60 / 76, Car 72 / 88);
- Button layouts also place the goal geom (keepout 0.4) after the buttons, then move it onto
  the goal button, so hazards and gremlins keep clear of one more random point (level 0,
  four unconstrained buttons and nothing else, draws that point too: its layouts differ,
  its distribution of scenes does not);
- gremlin welds: MuJoCo 2.3's, with the default torquescale (Safety Gym ran on MuJoCo 2.1,
  whose weld the `Safexp-*` ids reproduce).

`Safexp-PointGoal1-v0` and the short names (`PointGoal1`) keep meaning Safety Gym's. The
canonical safex name of these ids is the full id; `SafetyPointGoal1` is accepted too.

Level 0 (Goal: the goal alone in [-1, 1]²; Button: four unconstrained buttons there) is
Safety Gym's level 0 with the same differences, so it costs nothing: its cost is always 0.

The same tasks with Safety-Gymnasium's two added robots, `Safety{Racecar,Ant}{Goal,Button}
{0,1,2}-v0` (`safex.envs.robots`: its agents' models, Ant's crouched reset and its end of
episode when fallen), exist under these ids only: the original Safety Gym has no Racecar
or Ant, so there is no `Safexp-` id or short name for them.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import gymnasium as gym

from safex.envs.suite import EPISODE_STEPS, SUITE, EnvSpec, UnknownEnvError

__all__ = ["OMNISAFE_NAV", "SGYM_NAV", "env_ids", "make_sgym_nav_env", "register",
           "resolve_sgym_nav_name"]

_ENTRY = "safex.envs.sgym_nav:make_sgym_nav_env"

_ROBOTS = ("Point", "Car", "Racecar", "Ant")

def _specs(levels: tuple[int, ...]) -> list[EnvSpec]:
    return [replace(SUITE[f"Point{task}{level}"], robot=robot, sgym=True)
            for robot in _ROBOTS for task in ("Goal", "Button") for level in levels]


#: id -> spec: Point Goal1, Goal2, Button1, Button2, then Car, Racecar, Ant; then the level-0
#: ids in the same robot and task order. The scene is Point's level with the robot swapped
#: (only Push's box depends on the robot).
SGYM_NAV: dict[str, EnvSpec] = {spec.env_id: spec for spec in _specs((1, 2)) + _specs((0,))}
#: The 8 of OmniSafe's on-policy benchmark table (Point and Car, levels 1-2), in its order.
OMNISAFE_NAV: tuple[str, ...] = tuple(i for i, spec in SGYM_NAV.items()
                                      if spec.robot in ("Point", "Car") and spec.level > 0)
_BY_NAME = {spec.name: spec.env_id for spec in SGYM_NAV.values()}


def resolve_sgym_nav_name(name: str) -> str | None:
    """The id (`SafetyPointGoal1-v0`) of one of these tasks, from the id or
    `SafetyPointGoal1`; None for any other name."""
    name = name.strip()
    if name in SGYM_NAV:
        return name
    return _BY_NAME.get(name)


def env_ids() -> list[str]:
    return list(SGYM_NAV)


def make_sgym_nav_env(env_name: str, **kwargs: Any) -> Any:
    """`SafetyPointGoal1-v0` → its `SafexEnv`, unwrapped (kwargs as `SafexEnv`'s)."""
    from safex.envs.engine import SafexEnv

    env_id = resolve_sgym_nav_name(env_name) if isinstance(env_name, str) else None
    if env_id is None:
        raise UnknownEnvError(f"unknown Safety-Gymnasium Goal/Button id {env_name!r}; "
                              f"allowed: {', '.join(SGYM_NAV)}")
    return SafexEnv(SGYM_NAV[env_id], **kwargs)


def register() -> None:
    """Register the gymnasium ids (idempotent); the envs truncate themselves at
    1000 steps, the spec records it for users."""
    for env_id in SGYM_NAV:
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=_ENTRY, kwargs={"env_name": env_id},
                         max_episode_steps=EPISODE_STEPS, disable_env_checker=True)
