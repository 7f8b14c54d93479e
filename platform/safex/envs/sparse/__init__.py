"""The sparse-reward tasks of thesis ch. 3, registered as gymnasium ids (`TASKS`).

Sparse MountainCar and CartpoleSwingup (Box2D), sparse HalfCheetah, sparse Swimmer and
SwimmerGather (MuJoCo), and the Atari RAM games; numbers from `thesis_tasks_spec.md` §3.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym

__all__ = ["TASKS", "SparseTask", "register"]


@dataclass(frozen=True)
class SparseTask:
    env_id: str
    entry_point: str
    kwargs: tuple[tuple[str, str], ...]
    obs_dim: int
    action: str
    summary: str


_P = "safex.envs.sparse"
TASKS: dict[str, SparseTask] = {t.env_id: t for t in (
    SparseTask("safex/SparseMountainCar-v0", f"{_P}.box2d_tasks:SparseMountainCarEnv", (), 2,
               "Box(1)", "Box2D; reward 1 at x >= 0.6"),
    SparseTask("safex/SparseCartpoleSwingup-v0", f"{_P}.box2d_tasks:SparseCartpoleSwingupEnv",
               (), 4, "Box(1)", "Box2D; reward 1 while cos θ > 0.8"),
    SparseTask("safex/SparseHalfCheetah-v0", f"{_P}.mujoco_tasks:SparseHalfCheetahEnv", (), 20,
               "Box(6)", "MuJoCo; reward 1 while COM x > 5"),
    SparseTask("safex/SparseSwimmer-v0", f"{_P}.mujoco_tasks:SparseSwimmerEnv", (), 13,
               "Box(2)", "MuJoCo; reward 1 + |v_x| while |COM x| > 2"),
    SparseTask("safex/SwimmerGather-v0", f"{_P}.mujoco_tasks:SwimmerGatherEnv", (), 33,
               "Box(2)", "MuJoCo; Swimmer in the Gather arena: +1 apple, -1 bomb (8 each)"),
    *(SparseTask(f"safex/{game}RAM-v0", f"{_P}.atari:AtariRamEnv", (("game", game),), 128,
                 "Discrete", f"Atari {game}, RAM scaled to [-1/3, 1/3)")
      for game in ("Pong", "BankHeist", "Freeway", "Venture")),
)}


def register() -> None:
    for task in TASKS.values():
        if task.env_id not in gym.registry:
            gym.register(id=task.env_id, entry_point=task.entry_point,
                         kwargs=dict(task.kwargs), disable_env_checker=True)
