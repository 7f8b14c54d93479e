"""`init_from:` in a sweep: which trial's final policy (and optionally critics and λ) a
trial starts from, for the transfer problems of thesis §7.5.

The sweep file names the source with a template filled per trial, so one line covers a
whole slate: ``run: "transfer-level-source/{algo}-{robot}{task}1-s{seed}"`` makes the
PointGoal2 trial of seed 0 start from ``transfer-level-source/ppo_lagrangian-PointGoal1-s0``
(an MLflow ``EXPERIMENT/TRIAL_ID``; a run directory, a checkpoint file or an MLflow run id
work too, as for `safex eval`). Only the file is checked here (``safex validate`` needs no
tracking store); the driver resolves and checks every source before any trial starts
(`safex.orchestration.transfer`).
"""

from __future__ import annotations

import string
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from safex.envs.suite import SUITE

__all__ = ["INIT_PARTS", "PLACEHOLDERS", "InitFrom", "fill_template", "template_fields"]

#: What a trial may take from its source. The observation statistics always travel with
#: the policy (and the critics): both were trained on inputs normalised with them.
INIT_PARTS = ("policy", "critics", "multiplier")
#: Template fields; robot, task and level exist only for Safety Gym envs.
PLACEHOLDERS = ("algo", "env", "robot", "task", "level", "seed", "suffix")
_SUITE_ONLY = ("robot", "task", "level")


class InitFrom(BaseModel):
    """Where a trial's starting parameters come from (a string is shorthand for ``run``,
    policy only)."""

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True,
                              use_attribute_docstrings=True)

    run: Annotated[str, Field(min_length=1)]
    """The source: a `safex train` run directory, a checkpoint file, an MLflow run id or
    EXPERIMENT/TRIAL_ID, as a template with {algo} {env} {robot} {task} {level} {seed}
    {suffix} (the trial's grid-point suffix, '' or '-abc123')."""

    parts: Annotated[tuple[Literal["policy", "critics", "multiplier"], ...],
                     Field(min_length=1)] = ("policy",)
    """What to copy: policy (actor and observation statistics), critics (reward and cost
    value nets), multiplier (λ and the controller's state, e.g. the PID integral, and the
    β average); optimiser states always start fresh."""

    obs_map: Literal["exact", "by_name"] = "exact"
    """exact: the source's and the target's observation spaces must be the same (size and,
    for Safety Gym envs, sensor layout); by_name: Safety Gym sensors are matched by name,
    sensors the source lacks start with zero input weights (a task transfer such as
    PointGoal1 -> PointPush1), MLP policies without contexts only."""

    @field_validator("parts", mode="before")
    @classmethod
    def _listed(cls, value: Any) -> Any:
        return tuple(value) if isinstance(value, list) else value

    @field_validator("parts")
    @classmethod
    def _distinct(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        if len(set(value)) != len(value):
            raise ValueError(f"parts lists a part twice: {list(value)}")
        return value

    @field_validator("run")
    @classmethod
    def _template(cls, value: str) -> str:
        template_fields(value)
        return value


def as_init_from(value: Any) -> Any:
    """The string shorthand: ``init_from: RUN`` means ``{run: RUN, parts: [policy]}``."""
    return {"run": value} if isinstance(value, str) else value


def template_fields(template: str) -> set[str]:
    """The placeholders of `template`; a ValueError for a malformed or unknown one."""
    try:
        names = {name for _, name, spec, conv in string.Formatter().parse(template)
                 if name is not None}
    except ValueError as exc:
        raise ValueError(f"malformed template {template!r} ({exc}); use {{algo}}, "
                         "{seed}, ... and double braces for a literal brace") from None
    unknown = sorted(n for n in names if n not in PLACEHOLDERS)
    if unknown:
        raise ValueError(f"unknown placeholder {{{unknown[0]}}} in {template!r}; allowed: "
                         + ", ".join(f"{{{p}}}" for p in PLACEHOLDERS))
    return names


def fill_template(template: str, algo: str, env: str, seed: int, suffix: str = "") -> str:
    """The source of one trial; a ValueError when the template needs a Safety Gym field
    (robot, task, level) that `env` does not have."""
    names = template_fields(template)
    values: dict[str, Any] = {"algo": algo, "env": env, "seed": seed, "suffix": suffix}
    suite = SUITE.get(env)
    if suite is not None:
        values.update(robot=suite.robot, task=suite.task, level=suite.level)
    missing = sorted(n for n in names if n in _SUITE_ONLY and suite is None)
    if missing:
        raise ValueError(f"{{{missing[0]}}} in {template!r} needs a Safety Gym env; {env} "
                         "is not one (use {env} or a literal name)")
    return template.format(**values)
