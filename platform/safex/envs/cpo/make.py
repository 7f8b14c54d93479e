"""Build a CPO task env by short name or id, unwrapped (the env truncates itself)."""

from __future__ import annotations

from typing import Any

from safex.envs.cpo import CPO_TASKS, resolve_cpo_name
from safex.envs.cpo.base import CPOEnv
from safex.envs.suite import UnknownEnvError

__all__ = ["make_cpo_env"]


def make_cpo_env(name: str, **kwargs: Any) -> CPOEnv:
    """``PointCircle`` / ``safex/PointCircle-v0`` → its env; kwargs go to the env class."""
    short = resolve_cpo_name(name)
    if short is None:
        raise UnknownEnvError(f"unknown CPO task {name!r}; allowed: {', '.join(CPO_TASKS)}")
    if CPO_TASKS[short].kind == "circle":
        from safex.envs.cpo.circle import CircleEnv

        return CircleEnv(short, **kwargs)
    from safex.envs.cpo.gather import GatherEnv

    return GatherEnv(short, **kwargs)
