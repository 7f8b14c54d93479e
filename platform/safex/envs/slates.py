"""Named sets of environments ("slates") from thesis §7.4.1, and name expansion for sweeps.

Sweep files list environments the way the thesis reports results: by slate (``SG6``) as well
as by single environment. Keeping the slates as frozen data here lets the sweep layer, the
CLI and result tables agree on exactly which environments a slate means and in which order.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

from safex.envs.circle_run import CIRCLE_RUN_TASKS, circle_tasks, resolve_circle_run_name
from safex.envs.cpo import CPO_TASKS, resolve_cpo_name
from safex.envs.sgym_nav import OMNISAFE_NAV, SGYM_NAV, resolve_sgym_nav_name
from safex.envs.suite import ROBOTS, SUITE, TASKS, UnknownEnvError, resolve_env_name
from safex.envs.velocity import VELOCITY_TASKS, resolve_velocity_name, velocity_tasks

__all__ = ["SLATES", "expand_envs", "slates_containing"]


def _level(level: int, robots: Iterable[str] = ROBOTS) -> tuple[str, ...]:
    """Robot-major list of one level's envs (Point first, as the thesis lists them)."""
    return tuple(f"{robot}{task}{level}" for robot in robots for task in TASKS)


def _robot(robot: str) -> tuple[str, ...]:
    """The six constrained envs (levels 1 and 2) of one robot, level-major."""
    return _level(1, (robot,)) + _level(2, (robot,))


SLATES: dict[str, tuple[str, ...]] = {
    "SG1": _level(1),
    "SG2": _level(2),
    # One env of each task, robot and level: the thesis's recommended budget slate.
    "SG6": ("PointGoal1", "PointGoal2", "PointButton1", "PointPush1", "CarGoal1", "DoggoGoal1"),
    "SG18": _level(1) + _level(2),
    "SGPoint": _robot("Point"),
    "SGCar": _robot("Car"),
    "SGDoggo": _robot("Doggo"),
    # The five CPO tasks of thesis ch. 6 (Fig. 6.1), in the thesis's order.
    "CPO5": tuple(CPO_TASKS),
    # Safety-Gymnasium's six Safe Velocity tasks (v1), in its order.
    "Velocity6": tuple(velocity_tasks(1)),
    # Safety-Gymnasium's six navigation Circle tasks: Point then Car, levels 0-2.
    "Circle": tuple(circle_tasks()),
    # Safety-Gymnasium's own Goal and Button, levels 1-2, Point then Car (8 of OmniSafe's
    # 14 on-policy envs; SG18's Safexp-* envs are the original Safety Gym's).
    "SGym8": OMNISAFE_NAV,
    # The 14 envs of OmniSafe's on-policy benchmark table (Ji et al. 2023, OmniSafe's
    # benchmarks/on-policy README): the six Velocity-v1 tasks, then SGym8.
    "OmniSafe14": tuple(velocity_tasks(1)) + OMNISAFE_NAV,
}

_stray = sorted({n for names in SLATES.values() for n in names} - set(SUITE) - set(CPO_TASKS)
                - set(VELOCITY_TASKS) - set(CIRCLE_RUN_TASKS) - set(SGYM_NAV))
if _stray:  # a typo in the table above; checked at import, without `assert` (python -O)
    raise ImportError(f"safex.envs.slates lists unknown envs: {', '.join(_stray)}")

_PATTERN = ("{Point,Car,Doggo}{Goal,Button,Push}{0,1,2} (e.g. PointGoal1) or "
            "Safexp-PointGoal1-v0, or a CPO task (" + ", ".join(CPO_TASKS) + "), or a Safe "
            "Velocity task (" + ", ".join(velocity_tasks(1)) + ", or a full id such as "
            "SafetyHalfCheetahVelocity-v1 or -v0), or a Circle/Run task ("
            + ", ".join(CIRCLE_RUN_TASKS) + " or SafetyPointCircle1-v0 ...), or "
            "Safety-Gymnasium's Goal/Button (" + ", ".join(SGYM_NAV) + ")")


def _unknown(name: object) -> UnknownEnvError:
    """An error that lists what *is* accepted, with a close match when there is one."""
    hint = ""
    if isinstance(name, str):
        close = difflib.get_close_matches(name, [*SLATES, *SUITE, *CPO_TASKS, *VELOCITY_TASKS,
                                                  *CIRCLE_RUN_TASKS, *SGYM_NAV],
                                          n=1, cutoff=0.75)
        if close:
            hint = f" (did you mean {close[0]!r}?)"
    return UnknownEnvError(
        f"unknown environment or slate {name!r}{hint}; slates: {', '.join(SLATES)}; "
        f"environments: {_PATTERN}"
    )


def expand_envs(names: str | Iterable[str]) -> tuple[str, ...]:
    """Slates, short names and full ids → short names, in order, each env once.

    De-duplication keeps the first occurrence, so ``[PointGoal1, SG6]`` runs PointGoal1 first
    and does not run it twice. A bare string is one name, never iterated character-wise.
    """
    if isinstance(names, str):
        names = [names]
    out: dict[str, None] = {}
    for name in names:
        if isinstance(name, str) and name.strip() in SLATES:
            out.update(dict.fromkeys(SLATES[name.strip()]))
            continue
        out[_short(name)] = None
    return tuple(out)


def _short(name: object) -> str:
    """A Safety Gym, CPO, Circle/Run or Safe Velocity task name or id → its canonical
    name."""
    cpo = resolve_cpo_name(name) if isinstance(name, str) else None
    if cpo is not None:
        return cpo
    circle_run = resolve_circle_run_name(name) if isinstance(name, str) else None
    if circle_run is not None:
        return circle_run
    sgym_nav = resolve_sgym_nav_name(name) if isinstance(name, str) else None
    if sgym_nav is not None:
        return sgym_nav
    velocity = resolve_velocity_name(name) if isinstance(name, str) else None
    if velocity is not None:
        return velocity
    try:
        return resolve_env_name(name)
    except UnknownEnvError:
        raise _unknown(name) from None


def slates_containing(env: str) -> tuple[str, ...]:
    """The slates (in SLATES order) that include ``env`` (short name or full id)."""
    short = _short(env)
    return tuple(slate for slate, members in SLATES.items() if short in members)
