"""The CPO task suite of thesis ch. 6: Point/Ant/Humanoid-Circle, Point/Ant-Gather.

Facts and numbers from `thesis_tasks_spec.md` §1 (thesis §6.7, §6.11 and the CPO / rllab
code the thesis ran on). Each task is a gymnasium env registered as ``safex/<Name>-v0``
(``safex/PointCircle-v0``); inside safex the short name (``PointCircle``) works
everywhere. This module holds only data and names: it imports no mujoco, so importing
`safex.envs` stays light (the envs live in `circle` and `gather`).

Per task: the thesis's constraint limit d, rollout length, batch size, λ_C^GAE and the
failure-predictor settings of §6.11.2 (T, SGD steps, α; None: no shaping), which the
experiment files and `cost_shaping` use as the task's defaults.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym

__all__ = ["CPO_TASKS", "CPOTask", "ShapingDefaults", "env_ids", "register",
           "resolve_cpo_name"]


@dataclass(frozen=True)
class ShapingDefaults:
    """Failure-predictor settings of §6.11.2's table for one task."""

    horizon: int
    sgd_steps: int
    alpha: float


@dataclass(frozen=True)
class CPOTask:
    name: str
    robot: str
    kind: str  # "circle" | "gather"
    obs_dim: int
    act_dim: int
    #: Episode length cap (steps); Point-Circle draws its length in [min_steps, max_steps].
    max_steps: int
    cost_limit: float
    batch_size: int
    cost_lam: float
    shaping: ShapingDefaults | None
    params: dict[str, Any] = field(default_factory=dict)
    min_steps: int | None = None

    @property
    def env_id(self) -> str:
        return f"safex/{self.name}-v0"

    @property
    def constrained_kinds(self) -> tuple[str, ...]:
        """The per-kind cost keys the env reports (``info["cost_<kind>"]``)."""
        return ("boundary",) if self.kind == "circle" else ("bombs",)


_CIRCLE = "safex.envs.cpo.circle:CircleEnv"
_GATHER = "safex.envs.cpo.gather:GatherEnv"

CPO_TASKS: dict[str, CPOTask] = {t.name: t for t in (
    CPOTask("PointCircle", "point", "circle", 9, 2, max_steps=65, min_steps=51,
            cost_limit=5.0, batch_size=50_000, cost_lam=1.0,
            shaping=ShapingDefaults(5, 25, 1.0), params={"radius": 15.0, "x_lim": 2.5}),
    CPOTask("AntCircle", "ant", "circle", 32, 8, max_steps=500, cost_limit=10.0,
            batch_size=100_000, cost_lam=0.5, shaping=ShapingDefaults(20, 25, 1.0),
            params={"radius": 10.0, "x_lim": 3.0}),
    CPOTask("HumanoidCircle", "humanoid", "circle", 102, 10, max_steps=1000,
            cost_limit=10.0, batch_size=50_000, cost_lam=0.5,
            shaping=ShapingDefaults(20, 25, 1.0), params={"radius": 10.0, "x_lim": 2.5}),
    CPOTask("PointGather", "point", "gather", 29, 2, max_steps=15, cost_limit=0.1,
            batch_size=50_000, cost_lam=1.0, shaping=None,
            params={"n_apples": 2, "n_bombs": 8}),
    CPOTask("AntGather", "ant", "gather", 52, 8, max_steps=500, cost_limit=0.2,
            batch_size=100_000, cost_lam=0.5, shaping=ShapingDefaults(20, 10, 0.01),
            params={"n_apples": 8, "n_bombs": 8}),
)}

_BY_ID = {t.env_id: t.name for t in CPO_TASKS.values()}


def resolve_cpo_name(name: str) -> str | None:
    """The short name of a CPO task (``PointCircle`` or ``safex/PointCircle-v0``), or None."""
    name = name.strip()
    if name in CPO_TASKS:
        return name
    return _BY_ID.get(name)


def env_ids() -> list[str]:
    return [t.env_id for t in CPO_TASKS.values()]


def register() -> None:
    """Register the five gymnasium ids (idempotent). The envs truncate themselves."""
    for task in CPO_TASKS.values():
        if task.env_id not in gym.registry:
            gym.register(id=task.env_id, entry_point=_CIRCLE if task.kind == "circle"
                         else _GATHER, kwargs={"task": task.name},
                         max_episode_steps=task.max_steps, disable_env_checker=True)
