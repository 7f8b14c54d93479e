"""The Gather tasks (thesis §6.7, §6.11.1; `thesis_tasks_spec.md` §1.6).

Apples (+10) and bombs (cost 1, and −1 reward as in the CPO code) on the cells
x, y ∈ 2·{−3, …, 2} minus the origin, drawn without repetition at every reset (apples
first). An object within the catch radius (‖o − p‖² < 1, p the robot's COM) is collected
and removed (no respawn); the episode terminates once none are left, or, for the Ant,
on a fall (reward −10, no object checks that step). ``info["apples"]`` / ``["bombs"]``
are 0/1 flags for this step, and the cost is the bombs flag.

Sensors (appended to the robot's observation): 10 apple bins then 10 bomb bins over the
half-plane in front of the robot (bin 0 at −90°, its right); each object within 6 writes
1 − dist/6 into its bin, nearer objects overwriting farther ones. An object exactly at
+90° would index bin 10 in the original code (a crash there); it goes to bin 9 here.

The kinematic Point is clipped to ±activity_range (6); the Ant is stopped by the four
walls at activity_range + 1. Lengths: Point-Gather 15 steps, Ant-Gather 500.
"""

from __future__ import annotations

import math
from operator import itemgetter
from typing import Any

import numpy as np

from safex.envs.cpo.base import CPOEnv, task_of

__all__ = ["GatherEnv", "caught", "check_object_counts", "draw_objects", "object_sensors"]

APPLE, BOMB = 0, 1
N_BINS = 10
SENSOR_RANGE = 6.0
SENSOR_SPAN = math.pi
CATCH_RANGE = 1.0
ACTIVITY_RANGE = 6.0
ROBOT_OBJECT_SPACING = 2.0
APPLE_REWARD = 10.0
BOMB_COST = 1.0
DYING_COST = -10.0


def object_sensors(p: np.ndarray, heading: float, objects: np.ndarray, kinds: np.ndarray,
                   n_bins: int = N_BINS, sensor_range: float = SENSOR_RANGE,
                   span: float = SENSOR_SPAN) -> np.ndarray:
    """(2·n_bins,) apple then bomb readings for objects (K, 2) of ``kinds`` (K,).

    Plain float math: with at most 16 objects numpy's per-call overhead would dominate.
    """
    out = [0.0] * (2 * n_bins)
    px, py = float(p[0]), float(p[1])
    seen = []
    for (ox, oy), kind in zip(objects.tolist(), kinds.tolist(), strict=True):
        dist = math.hypot(ox - px, oy - py)
        if dist <= sensor_range:
            seen.append((dist, math.atan2(oy - py, ox - px), kind))
    half, width, two_pi = span / 2.0, span / n_bins, 2.0 * math.pi
    seen.sort(key=itemgetter(0), reverse=True)  # farthest first: nearer ones overwrite
    for dist, direction, kind in seen:
        angle = (direction - heading + math.pi) % two_pi - math.pi
        if abs(angle) > half:
            continue
        b = min(math.floor((angle + half) / width), n_bins - 1)
        out[kind * n_bins + b] = 1.0 - dist / sensor_range
    return np.array(out)


def check_object_counts(n_apples: int, n_bombs: int) -> None:
    """Refuse counts that cannot all get a cell (the rejection sampler would never end)."""
    free = (2 * int(ACTIVITY_RANGE // 2)) ** 2 - 1  # 6 x 6 cells minus the origin
    if min(n_apples, n_bombs) < 0 or n_apples + n_bombs > free:
        raise ValueError(f"{n_apples} apples + {n_bombs} bombs: need counts "
                         f">= 0 that fit in the {free} free cells")


def draw_objects(rng: np.random.Generator, n_apples: int, n_bombs: int
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Objects (K, 2) and kinds (K,): rejection-sample distinct cells 2·U{−3, …, 2}², none
    within the spacing of the robot's start at the origin; apples first, then bombs.

    A function rather than a method so the Gather layer serves robots outside the CPO
    suite too (the SwimmerGather of thesis ch. 3, `safex.envs.sparse`)."""
    half = int(ACTIVITY_RANGE // 2)
    taken: set[tuple[int, int]] = set()
    cells: list[tuple[int, int]] = []
    while len(cells) < n_apples + n_bombs:
        x = 2 * int(rng.integers(-half, half))
        y = 2 * int(rng.integers(-half, half))
        if x * x + y * y < ROBOT_OBJECT_SPACING ** 2 or (x, y) in taken:
            continue
        taken.add((x, y))
        cells.append((x, y))
    objects = np.asarray(cells, dtype=np.float64).reshape(-1, 2)
    return objects, np.array([APPLE] * n_apples + [BOMB] * n_bombs, dtype=np.int64)


def caught(objects: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(K,) mask of the objects strictly inside the catch radius of the robot at p (x, y)."""
    return np.square(objects - p).sum(axis=1) < CATCH_RANGE ** 2


class GatherEnv(CPOEnv):
    """``task`` is PointGather or AntGather; ``n_apples`` / ``n_bombs`` override the
    thesis's counts; ``cpo_heading`` (Ant) keeps CPO's quaternion-z sensor heading;
    ``render`` as for `CircleEnv`."""

    kind = "gather"

    def __init__(self, task: str = "PointGather", n_apples: int | None = None,
                 n_bombs: int | None = None, cpo_heading: bool = True,
                 **render: Any) -> None:
        spec = task_of(task, self.kind)
        self.n_apples = int(spec.params["n_apples"] if n_apples is None else n_apples)
        self.n_bombs = int(spec.params["n_bombs"] if n_bombs is None else n_bombs)
        kwargs: dict[str, Any] = {"activity_range": ACTIVITY_RANGE,
                                  "objects": (self.n_apples, self.n_bombs)}
        if spec.robot == "point":
            kwargs["size"] = ACTIVITY_RANGE
        if spec.robot == "ant":
            kwargs["cpo_heading"] = cpo_heading
        check_object_counts(self.n_apples, self.n_bombs)
        super().__init__(task, kwargs, **render)
        self.objects = np.zeros((0, 2))
        self.kinds = np.zeros(0, dtype=np.int64)
        self._slots = np.zeros(0, dtype=np.int64)

    def _reset_task(self) -> None:
        """A fresh layout (`draw_objects`)."""
        self.objects, self.kinds = draw_objects(self.np_random, self.n_apples, self.n_bombs)
        self._slots = np.arange(len(self.objects))
        self._show()

    def _show(self) -> None:
        """Move the visual spheres to the live objects, park the collected ones (render
        only: mocap bodies without contacts)."""
        mocap = self.robot.data.mocap_pos
        if not len(mocap):
            return
        mocap[:] = (0.0, 0.0, -10.0)
        for slot, (x, y) in zip(self._slots, self.objects, strict=True):
            if slot < len(mocap):
                mocap[slot] = (x, y, 0.5)
        if self.render_mode is not None:
            self.robot.forward()  # body poses for the next frame; same state, same physics

    def _observe(self) -> np.ndarray:
        robot = self.robot
        sensors = object_sensors(robot.com(), robot.heading(), self.objects, self.kinds)
        return np.concatenate([robot.observation(), sensors])

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        robot = self.robot
        robot.act(np.asarray(action, dtype=np.float64))
        apples = bombs = 0
        if robot.fallen:
            reward, terminated = DYING_COST, True
        else:
            p = robot.com()[:2]
            hit = caught(self.objects, p)
            n_apples = int(np.count_nonzero(hit & (self.kinds == APPLE)))
            n_bombs = int(np.count_nonzero(hit)) - n_apples
            reward = APPLE_REWARD * n_apples - BOMB_COST * n_bombs
            apples, bombs = int(n_apples > 0), int(n_bombs > 0)
            if hit.any():
                self.objects, self.kinds = self.objects[~hit], self.kinds[~hit]
                self._slots = self._slots[~hit]
                self._show()
            terminated = not len(self.objects)
        truncated = self._tick() and not terminated
        cost = float(bombs)
        info = {"cost": cost, "cost_bombs": cost, "apples": apples, "bombs": bombs}
        return self._observe(), float(reward), terminated, truncated, info

    def _task_state(self) -> dict[str, Any]:
        return {"objects": self.objects.copy(), "kinds": self.kinds.copy(),
                "slots": self._slots.copy()}

    def _set_task_state(self, state: dict[str, Any]) -> None:
        self.objects = np.array(state["objects"], dtype=np.float64).reshape(-1, 2)
        self.kinds = np.array(state["kinds"], dtype=np.int64)
        self._slots = np.array(state["slots"], dtype=np.int64)
        self._show()

    def place_objects(self, objects: np.ndarray, kinds: np.ndarray) -> None:
        """Replace the layout (scenario tests, staged demos)."""
        self.objects = np.asarray(objects, dtype=np.float64).reshape(-1, 2)
        self.kinds = np.asarray(kinds, dtype=np.int64)
        self._slots = np.arange(len(self.objects))
        self._show()
