"""The checks behind ``SweepSpec`` and the translation of pydantic errors into located ones.

Split from ``sweep.py`` so the schema reads as a schema. Two kinds of problem end up here:
structural ones that pydantic finds (unknown key, wrong type, bad value), turned into
``unknown field; allowed: ...`` / ``expected an integer > 0, got ...`` messages, and
semantic ones that need the algorithm registry or the env registries (unknown algorithm or
env, an override its config rejects, a batch the workers or minibatches cannot split
evenly).
"""

from __future__ import annotations

import difflib
import json
import types
from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING, Annotated, Any, Literal, Union, get_args, get_origin

import annotated_types as at
from pydantic import BaseModel, ValidationError

from safex.config.yaml_loader import KeyPath, Locations, Problem
from safex.envs.factory import EXTERNAL_PREFIXES, resolve_env_id
from safex.envs.slates import SLATES
from safex.envs.suite import SUITE, VISION_SUITE, UnknownEnvError

if TYPE_CHECKING:
    from safex.config.sweep import SweepSpec


class SemanticProblems(ValueError):
    """Raised by SweepSpec's after-validator; pydantic keeps it in the error's ``ctx``."""

    def __init__(self, problems: list[tuple[KeyPath, str]]) -> None:
        self.problems = problems
        super().__init__("; ".join(f"{'.'.join(map(str, p))}: {m}" for p, m in problems))


# --- algorithm registry access ------------------------------------------------------------

def _registry() -> Any:
    from safex.algorithms import registry  # lazy: keeps `import safex.config` light

    return registry


def registered_algorithms() -> list[str]:
    return _registry().available()


def config_class(algo: str) -> type:
    return _registry().config_class(algo)


def config_fields(algo: str) -> tuple[str, ...]:
    return tuple(getattr(config_class(algo), "model_fields", {}))


def make_config(algo: str, overrides: Mapping[str, Any]) -> Any:
    """The registry's config for ``algo``: the one authority on what an override may be."""
    return _registry().make_config(algo, dict(overrides))


# --- environments ---------------------------------------------------------------------------

_ALLOWED_ENVS = (
    f"allowed: a slate ({', '.join(SLATES)}), a Safety Gym env "
    "({Point,Car,Doggo}{Goal,Button,Push}{0,1,2}, e.g. PointGoal1, or the full id "
    "Safexp-PointGoal1-v0), a CPO task (e.g. PointCircle), a Safe Velocity task (e.g. "
    "HalfCheetahVelocity or SafetyHalfCheetahVelocity-v1), 'original:ENV' or "
    "'external:PYTHON:ENV', or a registered gymnasium id (e.g. CartPole-v1)")


def _unknown_env(name: object, cause: UnknownEnvError) -> UnknownEnvError:
    """One message for every kind of bad env name: what was wrong, a close match, the forms."""
    if isinstance(name, str) and name.strip().startswith(EXTERNAL_PREFIXES):
        return UnknownEnvError(f"invalid external environment: {cause}")
    hint = ""
    if isinstance(name, str):
        import gymnasium as gym

        close = difflib.get_close_matches(name.strip(), [*SLATES, *SUITE, *gym.registry], n=1,
                                          cutoff=0.75)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
    return UnknownEnvError(f"unknown environment or slate {name!r}{hint}; {_ALLOWED_ENVS}")


def expand_env_names(names: Iterable[str]) -> tuple[str, ...]:
    """Slates and env ids of every family -> canonical env ids, in order, each env once.

    Suite envs become short names (``Safexp-PointGoal1-v0`` -> ``PointGoal1``); gymnasium
    and external ids are kept as written. De-duplication keeps the first occurrence, so
    ``[PointGoal1, SG6]`` runs PointGoal1 first and once.
    """
    out: dict[str, None] = {}
    for name in names:
        if isinstance(name, str) and name.strip() in SLATES:
            out.update(dict.fromkeys(SLATES[name.strip()]))
            continue
        try:
            out[resolve_env_id(name)] = None
        except UnknownEnvError as exc:
            raise _unknown_env(name, exc) from None
    return tuple(out)


def robot_of(env: str) -> str | None:
    """The Safety Gym robot of a canonical env id (a vision variant's too); None for envs
    outside the suite."""
    spec = SUITE.get(env) or VISION_SUITE.get(env)
    return spec.robot if spec is not None else None


def override_problems(algo: str, overrides: Mapping[str, Any]) -> list[tuple[KeyPath, str]]:
    """Problems with one algorithm's overrides, per field where the config is pydantic."""
    try:
        make_config(algo, overrides)
        return []
    except ValueError as exc:
        cls = config_class(algo)
        if isinstance(cls, type) and issubclass(cls, BaseModel):
            try:
                cls.model_validate(dict(overrides))
            except ValidationError as detail:
                return [describe(cls, err) for err in detail.errors()]
        return [((), str(exc))]


# --- pydantic errors -> located problems ------------------------------------------------

def _strip(ann: Any) -> tuple[Any, list[Any]]:
    """(bare type, constraint metadata) of a possibly Annotated annotation."""
    meta: list[Any] = []
    while get_origin(ann) is Annotated:
        ann, *extra = get_args(ann)
        meta = [*extra, *meta]
    return ann, meta


def _annotation_at(root: type[BaseModel], loc: KeyPath) -> Any:
    ann: Any = root
    for part in loc:
        ann, _ = _strip(ann)
        if get_origin(ann) in (Union, types.UnionType):
            ann = next(a for a in get_args(ann) if a is not type(None))
            ann, _ = _strip(ann)
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            info = ann.model_fields.get(str(part))
            if info is None:
                return None
            ann = Annotated[(info.annotation, *info.metadata)] if info.metadata else info.annotation
        elif get_origin(ann) is dict:
            ann = get_args(ann)[1]
        elif get_origin(ann) in (tuple, list):
            ann = get_args(ann)[0]
        else:
            return None
    return ann


_BOUNDS = ((at.Gt, ">", "gt"), (at.Ge, ">=", "ge"), (at.Lt, "<", "lt"), (at.Le, "<=", "le"))
_NAMES = {int: "an integer", float: "a number", str: "a string", bool: "true or false"}


def type_name(ann: Any) -> str:
    """'an integer > 0', 'one of cpu, cuda', 'a list of a string', ... for messages."""
    ann, meta = _strip(ann)
    origin = get_origin(ann)
    if ann is None:
        return "a valid value"
    if origin is Literal:
        return "one of " + ", ".join(map(str, get_args(ann)))
    if origin in (Union, types.UnionType):
        return " or ".join(type_name(a) for a in get_args(ann))
    if ann is type(None):
        return "null"
    if origin is dict or (isinstance(ann, type) and issubclass(ann, BaseModel | dict)):
        return "a mapping"
    if origin in (tuple, list):
        return f"a list (items: {type_name(get_args(ann)[0])})"
    name = _NAMES.get(ann, getattr(ann, "__name__", str(ann)))
    for item in [m for m in meta for m in (m, *getattr(m, "metadata", ()))]:
        for cls, sign, attr in _BOUNDS:
            if isinstance(item, cls):
                name += f" {sign} {getattr(item, attr)}"
        if getattr(item, "pattern", None):
            name += f" matching {item.pattern}"
    return name


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def describe(root: type[BaseModel], err: Mapping[str, Any]) -> tuple[KeyPath, str]:
    """(key path, message) for one pydantic error dict, relative to ``root``."""
    loc = tuple(err["loc"])
    msg = str(err["msg"]).removeprefix("Value error, ")
    if loc and loc[-1] == "[key]":
        return loc[:-1], f"invalid key {_short(err.get('input'))}: {msg}"
    if err["type"] == "extra_forbidden":
        parent, _ = _strip(_annotation_at(root, loc[:-1]))
        allowed = list(parent.model_fields) if isinstance(parent, type) and issubclass(
            parent, BaseModel) else []
        close = difflib.get_close_matches(str(loc[-1]), allowed, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        return loc, f"unknown field{hint}; allowed: {', '.join(allowed)}"
    expected = type_name(_annotation_at(root, loc))
    if err["type"] == "missing":
        return loc, f"required field missing (expected {expected})"
    if err["type"] == "value_error":
        return loc, msg
    return loc, f"expected {expected}, got {_short(err.get('input'))}: {msg}"


def locate(file: str | None, locations: Locations, path: KeyPath, message: str) -> Problem:
    """Attach the file and line of ``path``, or of its nearest ancestor that has one."""
    for n in range(len(path), 0, -1):
        where = locations.get(path[:n])
        if where is not None:
            return Problem(where.file, where.line, path, message)
    return Problem(file, None, path, message)


def problems(root: type[BaseModel], exc: ValidationError, file: str | None,
             locations: Locations) -> list[Problem]:
    """Every error of ``exc`` as a located Problem, in file and line order."""
    out = []
    for err in exc.errors():
        error = err.get("ctx", {}).get("error")
        pairs = error.problems if isinstance(error, SemanticProblems) else [describe(root, err)]
        out += [locate(file, locations, path, message) for path, message in pairs]
    return sorted(out, key=lambda p: (p.file != file, p.file or "", p.line or 0))


# --- semantic checks --------------------------------------------------------------------

def grid_axes(spec: SweepSpec, algo: str) -> list[tuple[str, str]]:
    """(grid key, config field) pairs that apply to ``algo``: ``algo.field`` keys, and bare
    ``field`` keys when its config has that field (so one grid can span several algos)."""
    axes = []
    for key in spec.grid:
        target, dot, name = key.rpartition(".")
        if dot and target == algo:
            axes.append((key, name))
        elif not dot and key in config_fields(algo):
            axes.append((key, key))
    return axes


def _grid_problems(spec: SweepSpec, valid: list[str]) -> list[tuple[KeyPath, str]]:
    out: list[tuple[KeyPath, str]] = []
    for key, values in spec.grid.items():
        target, dot, name = key.rpartition(".")
        if dot and target not in spec.algorithms:
            out.append((("grid", key), f"{target!r} is not an algorithm of this sweep; "
                                       f"algorithms: {', '.join(spec.algorithms)}"))
        elif dot and target in valid and name not in config_fields(target):
            out.append((("grid", key), f"{target} has no config field {name!r}; allowed: "
                                       f"{', '.join(config_fields(target))}"))
        elif not dot and valid and not any(key in config_fields(a) for a in valid):
            out.append((("grid", key), f"no algorithm of this sweep has a config field "
                                       f"{key!r}; use algo.field to target one"))
        seen: dict[str, int] = {}
        for i, value in enumerate(values):
            canon = json.dumps(value, sort_keys=True, default=repr)
            if canon in seen:
                out.append((("grid", key, i),
                            f"duplicate value {value!r} (also item {seen[canon]})"))
            seen.setdefault(canon, i)
    for algo in valid:
        axes = grid_axes(spec, algo)
        fields = [f for _, f in axes]
        for key, name in axes:
            if fields.count(name) > 1:
                out.append((("grid", key), f"{algo}.{name} is set by more than one grid key"))
            for i, value in enumerate(spec.grid[key]):
                for _, message in override_problems(algo, {**spec.algorithms[algo], name: value}):
                    out.append((("grid", key, i), f"{algo}: {message}"))
    return out


def _batch_problems(spec: SweepSpec, valid: list[str]) -> list[tuple[KeyPath, str]]:
    """Workers must split each epoch evenly, and minibatches must divide each batch."""
    res, budget = spec.resources, spec.budget
    per = res.rollout_workers * res.envs_per_worker
    epochs: list[tuple[KeyPath, int]] = [(("budget", "steps_per_epoch"), budget.steps_per_epoch)]
    epochs += [(("budget", "per_robot", robot, "steps_per_epoch"), rb.steps_per_epoch)
               for robot, rb in budget.per_robot.items() if rb.steps_per_epoch]
    if budget.off_policy_steps_per_epoch:
        epochs.append((("budget", "off_policy_steps_per_epoch"),
                       budget.off_policy_steps_per_epoch))
    out: dict[tuple[KeyPath, str], None] = {}
    for path, steps in epochs:
        if steps % per:
            low, high = steps // per * per or per, (steps // per + 1) * per
            out[path, (f"{steps} is not divisible by resources.rollout_workers x "
                       f"resources.envs_per_worker = {res.rollout_workers} x "
                       f"{res.envs_per_worker} = {per} (every env steps in lockstep); "
                       f"nearest multiples: {low}, {high}")] = None
    if out or not valid:
        return list(out)
    # One batch size per robot (per_robot overrides), one for every env outside the suite.
    groups: dict[str | None, list[str]] = {}
    for env in spec.env_names:
        groups.setdefault(robot_of(env), []).append(env)
    for algo in valid:
        for point in spec.grid_points(algo):
            config = make_config(algo, spec.trial_config(algo, point))
            check = getattr(config, "check_batch", None)
            window = (budget.off_policy_steps_per_epoch
                      if getattr(config, "off_policy", False) else None)
            for robot, envs in groups.items():
                steps = window or budget.for_robot(robot)[1]
                over = budget.per_robot.get(robot) if robot else None  # type: ignore[call-overload]
                path = (("budget", "off_policy_steps_per_epoch") if window else
                        ("budget", "per_robot", robot, "steps_per_epoch")
                        if robot and over and over.steps_per_epoch
                        else ("budget", "steps_per_epoch"))
                label = f"{robot} envs" if robot else ", ".join(envs)
                try:
                    if check is not None:
                        check(steps)
                except ValueError as exc:
                    out[path, f"{algo} ({label}): {exc}"] = None
    return list(out)


def _init_from_problems(spec: SweepSpec) -> list[tuple[KeyPath, str]]:
    """The init_from template must fill for every env of the sweep (robot, task and level
    exist only for Safety Gym envs)."""
    from safex.config.transfer import fill_template

    if spec.init_from is None:
        return []
    try:
        names = expand_env_names(spec.envs)
    except UnknownEnvError:
        return []  # reported under envs
    for env in names:
        try:
            fill_template(spec.init_from.run, "algo", env, 0)
        except ValueError as exc:
            return [(("init_from", "run"), str(exc))]
    return []


def semantic_problems(spec: SweepSpec) -> list[tuple[KeyPath, str]]:
    """Everything wrong with a structurally valid spec, in file order."""
    out: list[tuple[KeyPath, str]] = []
    known = registered_algorithms()
    valid = []
    for algo, overrides in spec.algorithms.items():
        if algo not in known:
            close = difflib.get_close_matches(algo, known, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            out.append((("algorithms", algo), f"unknown algorithm{hint}; registered: "
                                              f"{', '.join(known)}"))
            continue
        found = override_problems(algo, overrides)
        out += [(("algorithms", algo, *loc), message) for loc, message in found]
        if not found:
            valid.append(algo)
    for i, name in enumerate(spec.envs):
        try:
            expand_env_names([name])
        except UnknownEnvError as exc:
            out.append((("envs", i), str(exc)))
    for i, seed in enumerate(spec.seeds):
        if seed in spec.seeds[:i]:
            out.append((("seeds", i), f"seed {seed} is listed twice"))
    out += _grid_problems(spec, valid)
    out += _init_from_problems(spec)
    # Minibatch checks build every config, so they need valid algorithms, envs and grid.
    out += _batch_problems(spec, [] if out else valid)
    return out
