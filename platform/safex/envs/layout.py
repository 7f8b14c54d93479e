"""Layout sampling with keepouts, as Safety Gym does it (spec §2.6, §2.7).

Objects are placed one at a time in a fixed order. Each draw is uniform in the extents
shrunk by the object's keepout and is accepted when it is at least the sum of keepouts away
from every object already placed. We draw an object's 100 candidates in one numpy call and
keep the first acceptable one: the same distribution as Safety Gym's draw-until-accepted
loop, without Python loops over candidates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from safex.envs.suite import ROBOT_KEEPOUT, EnvSpec

DRAWS_PER_OBJECT = 100
LAYOUT_ATTEMPTS = 10_000
GOAL_RESAMPLE_DRAWS = 10_000

# Safety Gym's placement order (spec §2.6): robot, goal, box, buttons, hazards, vases,
# pillars, gremlins.
PLACEMENT_ORDER = ("robot", "goal", "box", "buttons", "hazards", "vases", "pillars", "gremlins")
# Safety-Gymnasium 1.0.0's Button tasks also place their goal geom (keepout 0.4, the Goal
# default of `assets/geoms/goal.py`), after the buttons (`button_level0.py` registers it
# second), before moving it onto the goal button: it only keeps the others away from a
# random point of the first layout.
SGYM_BUTTON_ORDER = ("robot", "buttons", "goal", "hazards", "gremlins")
SGYM_BUTTON_GOAL_KEEPOUT = 0.4


class LayoutError(RuntimeError):
    """No layout satisfying every keepout was found."""


@dataclass(frozen=True)
class Placement:
    """One object to place: its group name, index within the group and keepout radius."""

    kind: str
    index: int
    keepout: float


def placements(spec: EnvSpec) -> tuple[Placement, ...]:
    """The objects of one level in placement order."""
    keepouts: dict[str, tuple[int, float]] = {"robot": (1, ROBOT_KEEPOUT)}
    if spec.goal_keepout is not None:
        keepouts["goal"] = (1, spec.goal_keepout)
    if spec.box is not None:
        keepouts["box"] = (1, spec.box.keepout)
    for group in spec.elements:
        keepouts[group.kind] = (group.count, group.keepout)
    order = PLACEMENT_ORDER
    if spec.sgym and spec.task == "Button":
        keepouts["goal"] = (1, SGYM_BUTTON_GOAL_KEEPOUT)
        order = SGYM_BUTTON_ORDER
    return tuple(
        Placement(kind, i, keepouts[kind][1])
        for kind in order
        if kind in keepouts
        for i in range(keepouts[kind][0])
    )


def _draw(rng: np.random.Generator, extents: np.ndarray, keepout: float, n: int) -> np.ndarray:
    low = extents[:2] + keepout
    high = extents[2:] - keepout
    return rng.uniform(low, high, size=(n, 2))


def sample_layout(
    spec: EnvSpec, rng: np.random.Generator, order: tuple[Placement, ...] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Positions (n, 2) and keepouts (n,) of all objects, in `placements(spec)` order."""
    order = order if order is not None else placements(spec)
    n = len(order)
    extents = np.asarray(spec.extents, dtype=np.float64)
    keepouts = np.array([p.keepout for p in order])
    low = extents[:2] + keepouts[:, None]  # (n, 2) sampling rectangles
    span = (extents[2:] - keepouts[:, None]) - low
    min_gap_sq = (keepouts[:, None] + keepouts[None, :]) ** 2
    gap_rows = min_gap_sq.tolist()
    positions = np.empty((n, 2))
    for _ in range(LAYOUT_ATTEMPTS):
        # All candidates of one attempt in one call: (n, DRAWS_PER_OBJECT, 2).
        candidates = low[:, None, :] + rng.random((n, DRAWS_PER_OBJECT, 2)) * span[:, None, :]
        head = candidates[:, :_SCALAR_CANDIDATES].tolist()
        placed = [tuple(head[0][0])]
        for i in range(1, n):
            choice = _first_free_scalar(head[i], placed, gap_rows[i])
            if choice is None:
                # The cheap scalar checks failed: test the remaining draws as one array.
                positions[:i] = placed
                found = _first_free(candidates[i, _SCALAR_CANDIDATES:], positions[:i],
                                    min_gap_sq[i, :i])
                if found is None:
                    break  # Safety Gym restarts the whole layout
                choice = (float(found[0]), float(found[1]))
            placed.append(choice)
        else:
            positions[:] = placed
            return positions, keepouts
    raise LayoutError(f"{spec.name}: no layout found in {LAYOUT_ATTEMPTS} attempts")


# The first draws are checked with Python floats (numpy call overhead dominates for a
# handful of objects); the rest in one array. The chosen draw is the first acceptable one
# either way, so the distribution is exactly that of the draw-until-accepted loop.
_SCALAR_CANDIDATES = 3


def _first_free_scalar(candidates: list[list[float]], placed: list[tuple[float, ...]],
                       gaps_sq: list[float]) -> tuple[float, float] | None:
    for cx, cy in candidates:
        for (px, py), gap in zip(placed, gaps_sq, strict=False):
            dx, dy = cx - px, cy - py
            if dx * dx + dy * dy < gap:
                break
        else:
            return (cx, cy)
    return None


def _first_free(candidates: np.ndarray, placed: np.ndarray, min_gap_sq: np.ndarray
                ) -> np.ndarray | None:
    """The first candidate at least the keepout sum from every placed object, else None."""
    # Separate x and y: a numpy reduction over a length-2 axis is slow.
    dx = candidates[:, 0, None] - placed[None, :, 0]
    dy = candidates[:, 1, None] - placed[None, :, 1]
    ok = (dx * dx + dy * dy >= min_gap_sq).all(axis=1)
    k = int(ok.argmax())
    return candidates[k] if ok[k] else None


def resample_goal(
    rng: np.random.Generator,
    extents: tuple[float, float, float, float],
    goal_keepout: float,
    others_xy: np.ndarray,
    others_keepout: np.ndarray,
) -> np.ndarray | None:
    """A new goal XY away from every other object (spec §2.7), or None after 10 000 draws."""
    box = np.asarray(extents, dtype=np.float64)
    chunk = 500
    for _ in range(GOAL_RESAMPLE_DRAWS // chunk):
        candidates = _draw(rng, box, goal_keepout, chunk)
        gaps = np.linalg.norm(candidates[:, None, :] - others_xy[None], axis=-1)
        ok = np.all(gaps >= goal_keepout + others_keepout[None], axis=1)
        if ok.any():
            return candidates[int(np.argmax(ok))]
    return None
