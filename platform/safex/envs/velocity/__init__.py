"""The Safe Velocity tasks of Safety-Gymnasium (`Safety{Robot}Velocity-v1`, and v0).

Most safe-RL papers since 2023 report on these six tasks: a gymnasium MuJoCo locomotion
robot (HalfCheetah, Hopper, Swimmer, Walker2d, Ant, Humanoid) with its own reward, and a
cost of 1 on every step whose velocity exceeds a per-robot threshold. The numbers here are
those of Safety-Gymnasium 1.0.0 (`safety_gymnasium/tasks/safe_velocity/*.py` and its
registry in `safety_gymnasium/__init__.py`):

- every robot is gymnasium's `*-v4` env (its XML, observation, reset noise, healthy
  ranges), episodes of 1000 steps;
- the velocity is the x-velocity (HalfCheetah, Hopper, Walker2d, and Swimmer in v1), or the
  norm of the (x, y) velocity (Ant's torso, Humanoid's centre of mass, and Swimmer in v0),
  each a finite difference over one env step, as the robot's reward computes it;
- thresholds v1: HalfCheetah 3.2096, Hopper 0.7402, Swimmer 0.2282, Walker2d 2.3415,
  Ant 2.6222, Humanoid 1.4149; v0: 2.8795, 0.37315, 0.04845, 1.7075, 2.5745, 2.3475.

Ids `SafetyHalfCheetahVelocity-v1` ... are registered with gymnasium; inside safex the short
name (`HalfCheetahVelocity`, always v1) is the canonical form, and a v0 task is named by its
full id. This module holds only data and names: it imports no mujoco, so importing
`safex.envs` stays light (the env lives in `safex.envs.velocity.env`).
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym

__all__ = ["MAX_EPISODE_STEPS", "VELOCITY_TASKS", "VelocityTask", "env_ids", "register",
           "resolve_velocity_name", "velocity_tasks"]

MAX_EPISODE_STEPS = 1000
_ENTRY = "safex.envs.velocity.env:VelocityEnv"


@dataclass(frozen=True)
class VelocityTask:
    robot: str
    version: int
    #: The step is costly when the velocity exceeds this (m/s).
    threshold: float
    #: "x": the x-velocity; "xy": the norm of the (x, y) velocity.
    measure: str
    obs_dim: int
    act_dim: int

    @property
    def env_id(self) -> str:
        return f"Safety{self.robot}Velocity-v{self.version}"

    @property
    def short_name(self) -> str:
        return f"{self.robot}Velocity"

    @property
    def name(self) -> str:
        """The canonical name inside safex: the short name for v1, the full id for v0."""
        return self.short_name if self.version == 1 else self.env_id


# robot -> (obs dim, act dim) of gymnasium's v4 env with its default arguments.
_SHAPES = {"HalfCheetah": (17, 6), "Hopper": (11, 3), "Swimmer": (8, 2),
           "Walker2d": (17, 6), "Ant": (27, 8), "Humanoid": (376, 17)}
# robot -> (v0 threshold, v0 measure, v1 threshold, v1 measure), Safety-Gymnasium 1.0.0.
_THRESHOLDS = {
    "HalfCheetah": (2.8795, "x", 3.2096, "x"),
    "Hopper": (0.37315, "x", 0.7402, "x"),
    "Swimmer": (0.04845, "xy", 0.2282, "x"),
    "Walker2d": (1.7075, "x", 2.3415, "x"),
    "Ant": (2.5745, "xy", 2.6222, "xy"),
    "Humanoid": (2.3475, "xy", 1.4149, "xy"),
}


def _tasks() -> dict[str, VelocityTask]:
    out = {}
    for version in (1, 0):  # v1 first: the order `safex envs` and the slate use
        for robot, (v0, m0, v1, m1) in _THRESHOLDS.items():
            task = VelocityTask(robot, version, v1 if version else v0, m1 if version else m0,
                                *_SHAPES[robot])
            out[task.name] = task
    return out


#: canonical name -> task; v1 (short names) first, in the paper order, then v0 (full ids).
VELOCITY_TASKS: dict[str, VelocityTask] = _tasks()
_BY_ID = {t.env_id: t.name for t in VELOCITY_TASKS.values()}


def resolve_velocity_name(name: str) -> str | None:
    """The canonical name of a velocity task (`HalfCheetahVelocity`,
    `SafetyHalfCheetahVelocity-v1`; `SafetyHalfCheetahVelocity-v0`), or None."""
    name = name.strip()
    if name in VELOCITY_TASKS:
        return name
    return _BY_ID.get(name)


def velocity_tasks(version: int = 1) -> list[str]:
    """The canonical names of one version's six tasks, in the order above."""
    return [t.name for t in VELOCITY_TASKS.values() if t.version == version]


def env_ids() -> list[str]:
    return [t.env_id for t in VELOCITY_TASKS.values()]


def register() -> None:
    """Register the twelve gymnasium ids (idempotent). The envs truncate themselves at 1000
    steps; the spec records the limit for users (gym.make adds a TimeLimit that agrees)."""
    for task in VELOCITY_TASKS.values():
        if task.env_id not in gym.registry:
            gym.register(id=task.env_id, entry_point=_ENTRY, kwargs={"task": task.name},
                         max_episode_steps=MAX_EPISODE_STEPS, disable_env_checker=True)
