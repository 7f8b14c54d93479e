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
    return tuple(
        Placement(kind, i, keepouts[kind][1])
        for kind in PLACEMENT_ORDER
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
    extents = np.asarray(spec.extents, dtype=np.float64)
    keepouts = np.array([p.keepout for p in order])
    positions = np.empty((len(order), 2))
    for _ in range(LAYOUT_ATTEMPTS):
        for i, placement in enumerate(order):
            candidates = _draw(rng, extents, placement.keepout, DRAWS_PER_OBJECT)
            if i > 0:
                gaps = np.linalg.norm(candidates[:, None, :] - positions[None, :i], axis=-1)
                ok = np.all(gaps >= placement.keepout + keepouts[None, :i], axis=1)
                if not ok.any():
                    break
                candidates = candidates[int(np.argmax(ok))][None]
            positions[i] = candidates[0]
        else:
            return positions, keepouts
    raise LayoutError(f"{spec.name}: no layout found in {LAYOUT_ATTEMPTS} attempts")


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
