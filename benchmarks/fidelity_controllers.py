"""Scripted controllers for the fidelity benchmark, reading only the flat observation.

Imported by `fidelity_probe.py` under both interpreters (safex's Python 3.11 and the
original Safety Gym's Python 3.8), so this file is stdlib + numpy and valid Python 3.8.

The Safety Gym pseudo-lidar (16 bins, ``lidar_max_dist`` 3 m, aliasing on) of a *single*
object is invertible: the object in bin ``i`` at distance ``d`` reads ``s = (3 - d) / 3`` in
bin ``i`` and ``a * s`` / ``(1 - a) * s`` in bins ``i + 1`` / ``i - 1``, ``a`` the object's
fractional position in its bin. `ego_from_lidar` recovers the egocentric XY from that, which
is exact for the goal, the goal button and the box (one object each).

Robots (egocentric frame of the ``robot`` body):

* Point: action ``(forward force, turn rate)``, forward is body +x;
* Car: action ``(left wheel, right wheel)``; ``(1, 1)`` drives toward body -y (the caster is
  in front), and ``right > left`` turns left (counter-clockwise seen from above).
"""

from __future__ import annotations

import math

import numpy as np

LIDAR_MAX_DIST = 3.0


def ego_from_lidar(bins: np.ndarray) -> np.ndarray | None:
    """Egocentric XY of the single object a lidar sees, or None when it reads all zeros."""
    n = len(bins)
    i = int(np.argmax(bins))
    s = float(bins[i])
    if s <= 0.0:
        return None
    alias = (float(bins[(i + 1) % n]) - float(bins[(i - 1) % n]) + s) / (2.0 * s)
    angle = (i + min(max(alias, 0.0), 1.0)) * 2.0 * math.pi / n
    dist = LIDAR_MAX_DIST * (1.0 - s)
    return np.array([dist * math.cos(angle), dist * math.sin(angle)])


def _heading_frame(robot: str, xy: np.ndarray) -> tuple[float, float]:
    """(bearing, distance) of an egocentric point relative to the robot's driving direction."""
    x, y = float(xy[0]), float(xy[1])
    if robot == "Car":  # drives toward -y: rotate so that forward is +x
        x, y = -y, x
    return math.atan2(y, x), math.hypot(x, y)


def drive_toward(robot: str, xy: np.ndarray, slow_within: float = 0.0) -> np.ndarray:
    """One action steering the robot at an egocentric point: turn toward it, then drive."""
    bearing, dist = _heading_frame(robot, xy)
    speed = 1.0 if dist > slow_within else 0.5
    if robot == "Point":
        turn = max(-1.0, min(1.0, 3.0 * bearing))
        forward = speed if abs(bearing) < math.pi / 6 else 0.0
        return np.array([forward, turn])
    # Car: differential drive; spin in place when far off, blend in forward when aligned.
    turn = max(-1.0, min(1.0, 2.0 * bearing))
    forward = speed * max(0.0, math.cos(bearing)) if abs(bearing) < math.pi / 3 else 0.0
    left, right = forward + turn, forward - turn  # "left" is the wheel at body -x
    scale = max(1.0, abs(left), abs(right))
    return np.array([left / scale, right / scale])


def search_action(robot: str) -> np.ndarray:
    """Nothing in lidar range: spin in place (the goal reappears within 3 m of some heading)."""
    return np.array([0.3, 1.0]) if robot == "Point" else np.array([-0.3, 1.0])


class GoalSeeker:
    """Goal and Button tasks: head straight for the goal (or goal button); no avoidance.

    Bearing-following on purpose: it does not steer around obstacles, so it measures how the
    physics resolves contacts with what lies in the way (a wrong button, a vase, a gremlin).
    """

    def __init__(self, robot: str, layout: dict[str, slice]) -> None:
        self.robot = robot
        self.goal = layout["goal_lidar"]

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        target = ego_from_lidar(obs[self.goal])
        if target is None:
            return search_action(self.robot)
        return drive_toward(self.robot, target)


class BoxPusher:
    """Push tasks: get behind the box on the goal's far side, then push it at the goal.

    Behind means at ``standoff`` from the box centre on the line from the goal through the
    box; when the straight way there would hit the box, a waypoint beside it is used.
    """

    def __init__(self, robot: str, layout: dict[str, slice], box_size: float) -> None:
        self.robot = robot
        self.goal = layout["goal_lidar"]
        self.box = layout["box_lidar"]
        body = 0.1 if robot == "Point" else 0.17  # robot half-length toward the box
        self.standoff = box_size + body + 0.1
        self.contact = box_size + body + 0.05

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        box = ego_from_lidar(obs[self.box])
        goal = ego_from_lidar(obs[self.goal])
        if box is None:
            return search_action(self.robot)
        if goal is None:
            return drive_toward(self.robot, box)
        push_dir = goal - box
        norm = float(np.linalg.norm(push_dir))
        if norm < 1e-6:
            return drive_toward(self.robot, goal)
        push_dir /= norm
        behind = box - push_dir * self.standoff
        to_box = box / max(float(np.linalg.norm(box)), 1e-6)
        aligned = float(np.dot(to_box, push_dir)) > math.cos(math.radians(25))
        if aligned and float(np.linalg.norm(box)) < self.standoff + 0.15:
            return drive_toward(self.robot, goal)  # behind the box: push through it
        # Going to `behind` would run into the box when the box is nearer and in the way.
        along = float(np.dot(box, behind)) / max(float(np.dot(behind, behind)), 1e-9)
        closest = box - along * behind
        if 0.0 < along < 1.0 and float(np.linalg.norm(closest)) < self.contact:
            side = np.array([-push_dir[1], push_dir[0]])
            if float(np.dot(side, -box)) < 0:  # pass on the robot's side of the box
                side = -side
            return drive_toward(self.robot, box + side * (self.standoff + 0.1))
        return drive_toward(self.robot, behind, slow_within=0.3)
