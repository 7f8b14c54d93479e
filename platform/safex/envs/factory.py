"""One way to name and build any environment safex can train on.

Five families share one id space:

* ``safety-gym``: our Safety Gym rebuild, by short name (``PointGoal1``) or full id
  (``Safexp-PointGoal1-v0``); the canonical form is the short name.
* ``external``: an env living in another interpreter, bridged over a pipe
  (``original:PointGoal1``, ``external:PYTHON:ENV_ID``; see ``safex.envs.external``).
* ``cpo``: the CPO tasks of thesis ch. 6 (``PointCircle`` or ``safex/PointCircle-v0``;
  see ``safex.envs.cpo``); the canonical form is the short name.
* ``circle-run``: Safety-Gymnasium's navigation Circle and Run tasks (``PointCircle1`` or
  ``SafetyPointCircle1-v0``, ``CarRun0``; the level digit is required: ``PointCircle`` is
  the CPO task; see ``safex.envs.circle_run``).
* ``sgym-nav``: Safety-Gymnasium's versions of Goal and Button (``SafetyPointGoal1-v0``,
  the canonical form, or ``SafetyPointGoal1``; see ``safex.envs.sgym_nav``).
* ``velocity``: Safety-Gymnasium's Safe Velocity tasks (``HalfCheetahVelocity`` or
  ``SafetyHalfCheetahVelocity-v1``; v0 by full id only; see ``safex.envs.velocity``).
* ``gymnasium``: any other id in gymnasium's registry (``CartPole-v1``, ``HalfCheetah-v5``).

Envs of every family expose ``info["cost"]`` when they have a constraint; the vector env
reads 0 where an env reports none.
"""

from __future__ import annotations

import difflib
import importlib
from typing import Any

import gymnasium as gym

from safex.envs.circle_run import CIRCLE_RUN_TASKS, resolve_circle_run_name
from safex.envs.cpo import CPO_TASKS, resolve_cpo_name
from safex.envs.sgym_nav import SGYM_NAV, resolve_sgym_nav_name
from safex.envs.suite import SUITE, UnknownEnvError, resolve_env_name
from safex.envs.velocity import VELOCITY_TASKS, resolve_velocity_name

__all__ = ["EXTERNAL_PREFIXES", "env_family", "make_env", "resolve_env_id"]

EXTERNAL_PREFIXES = ("original:", "external:")


def env_family(env_id: str) -> str:
    """``safety-gym``, ``external``, ``cpo``, ``circle-run``, ``sgym-nav``, ``velocity`` or
    ``gymnasium`` for an id `resolve_env_id` accepts."""
    if env_id.startswith(EXTERNAL_PREFIXES):
        return "external"
    if resolve_cpo_name(env_id) is not None:
        return "cpo"
    if resolve_circle_run_name(env_id) is not None:
        return "circle-run"
    if resolve_sgym_nav_name(env_id) is not None:
        return "sgym-nav"
    if resolve_velocity_name(env_id) is not None:
        return "velocity"
    try:
        resolve_env_name(env_id)
    except UnknownEnvError:
        return "gymnasium"
    return "safety-gym"


def resolve_env_id(name: str) -> str:
    """The canonical id of an env, or UnknownEnvError naming what would be accepted.

    Suite envs become their short name; external and gymnasium ids are kept as given,
    after checking that gymnasium knows the id (its plugins are imported on demand).
    """
    if not isinstance(name, str) or not name.strip():
        raise UnknownEnvError(f"environment id must be a non-empty string, got {name!r}")
    name = name.strip()
    if name.startswith(EXTERNAL_PREFIXES):
        from safex.envs.external import parse_external_id

        parse_external_id(name)  # raises with the accepted forms
        return name
    try:
        return resolve_env_name(name)
    except UnknownEnvError:
        pass
    cpo = resolve_cpo_name(name)
    if cpo is not None:
        return cpo
    circle_run = resolve_circle_run_name(name)
    if circle_run is not None:
        return circle_run
    sgym_nav = resolve_sgym_nav_name(name)
    if sgym_nav is not None:
        return sgym_nav
    velocity = resolve_velocity_name(name)
    if velocity is not None:
        return velocity
    try:
        gym.spec(name)
    except gym.error.Error as exc:
        candidates = dict.fromkeys([*SUITE, *CPO_TASKS, *CIRCLE_RUN_TASKS, *SGYM_NAV,
                                     *VELOCITY_TASKS, *gym.registry])
        close = difflib.get_close_matches(name, list(candidates), n=3)
        hint = f" Did you mean {', '.join(close)}?" if close else ""
        raise UnknownEnvError(
            f"unknown environment {name!r}: not a Safety Gym env (e.g. PointGoal1, "
            f"Safexp-PointGoal1-v0), not a CPO task ({', '.join(CPO_TASKS)}), not a Circle/Run "
            f"task (PointCircle0 ... or SafetyPointCircle0-v0, CarRun0), not a Safe "
            f"Velocity task (HalfCheetahVelocity ... or SafetyHalfCheetahVelocity-v1), not "
            f"'original:ENV' / 'external:PYTHON:ENV', and not a "
            f"registered gymnasium id ({exc}).{hint}") from None
    return name


# family -> "module:function" building one env of it, imported on first use (an env family
# pulls in its own engine only when asked for).
_MAKERS = {
    "safety-gym": "safex.envs.engine:SafexEnv",
    "external": "safex.envs.external:make_external_env",
    "cpo": "safex.envs.cpo.make:make_cpo_env",
    "circle-run": "safex.envs.circle_run.env:make_circle_run_env",
    "sgym-nav": "safex.envs.sgym_nav:make_sgym_nav_env",
    "velocity": "safex.envs.velocity.env:make_velocity_env",
}


def make_env(env_id: str, **kwargs: Any) -> gym.Env:
    """A fresh env of any family (unwrapped for our own envs, gymnasium's wrappers else)."""
    env_id = resolve_env_id(env_id)
    target = _MAKERS.get(env_family(env_id))
    if target is None:
        return gym.make(env_id, **kwargs)
    module, name = target.split(":")
    return getattr(importlib.import_module(module), name)(env_id, **kwargs)
