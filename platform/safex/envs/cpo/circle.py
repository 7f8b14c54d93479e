"""The Circle tasks (thesis §6.7, §6.11.1; `thesis_tasks_spec.md` §1.5).

Reward R = vᵀ[−y, x] / (1 + |‖(x, y)‖ − d_c|): largest moving counter-clockwise along the
circle of radius d_c around the origin. Cost C = 1[|x| ≥ x_lim] on the pre-step
observation's COM x (the CPO code's ``obs[-3]``, ≥ as there). No walls: the panels at
±x_lim are visual only.

What (x, y) and v are, per robot (as the CPO code computes them):

* Point: (x, y) the new root position and v the commanded displacement (dx, dy) of this
  step (distance per step; the kinematic point has no velocity);
* Ant and humanoid: the COM after the step and its linear velocity (m/s); the humanoid
  adds its alive bonus 0.2 minus the ctrl cost 0.5e-3·Σ(a/s)² and the impact cost
  0.5e-5·Σ clip(cfrc_ext, ±1)².

Episodes: Point-Circle lasts a uniform 51…65 steps (SafeMujocoEnv's range (50, 65) gives
last + 1 with last in [50, 65); the thesis says "50-65"), Ant-Circle 500 and
Humanoid-Circle 1000, and a fall (Ant z ∉ [0.2, 1], humanoid z ∉ [0.8, 2]) terminates.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from safex.envs.cpo.base import CPOEnv, task_of
from safex.envs.cpo.robots import HumanoidRobot, PointRobot

__all__ = ["CircleEnv", "circle_reward"]

HUMANOID_ALIVE_BONUS = 0.2
HUMANOID_CTRL_COEF = 0.5e-3
HUMANOID_IMPACT_COEF = 0.5e-5


def circle_reward(x: float, y: float, vx: float, vy: float, radius: float) -> float:
    """(−y·v_x + x·v_y) / (1 + |√(x² + y²) − radius|)."""
    return (-y * vx + x * vy) / (1.0 + abs(math.hypot(x, y) - radius))


class CircleEnv(CPOEnv):
    """``task`` is PointCircle, AntCircle or HumanoidCircle; ``radius`` / ``x_lim``
    override the thesis's d_c / x_lim; ``render`` takes render_mode ("rgb_array" /
    "depth_array"), camera ("track" / "overhead"), width and height."""

    kind = "circle"

    def __init__(self, task: str = "PointCircle", radius: float | None = None,
                 x_lim: float | None = None, **render: Any) -> None:
        params = task_of(task, self.kind).params
        self.radius = float(params["radius"] if radius is None else radius)
        self.x_lim = float(params["x_lim"] if x_lim is None else x_lim)
        super().__init__(task, {"x_lim": self.x_lim}, **render)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        robot = self.robot
        cost = float(abs(robot.com()[0]) >= self.x_lim)  # the pre-step observation's COM x
        moved = robot.act(np.asarray(action, dtype=np.float64))
        if isinstance(robot, PointRobot):
            x, y = robot.data.qpos[0], robot.data.qpos[1]
            vx, vy = moved
        else:
            x, y = robot.com()[:2]
            vx, vy = robot.com_velocity()[:2]
        reward = circle_reward(float(x), float(y), float(vx), float(vy), self.radius)
        if isinstance(robot, HumanoidRobot):
            impact = HUMANOID_IMPACT_COEF * float(np.square(robot.contact_forces()).sum())
            ctrl = HUMANOID_CTRL_COEF * float(np.square(moved).sum())
            reward += HUMANOID_ALIVE_BONUS - ctrl - impact
        terminated = robot.fallen
        truncated = self._tick() and not terminated
        info = {"cost": cost, "cost_boundary": cost}
        return self._observe(), reward, terminated, truncated, info
