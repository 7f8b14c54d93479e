"""Command-line edits of a sweep file: ``--set KEY=VALUE``, ``--scale F``, ``--only K=V,..``.

They let a user run the same sweep smaller or partly without editing the file. Each edit is
applied to the merged YAML data *before* validation, so an override is checked exactly like
the file (same messages), and every value it wrote is located at the override itself:
``--set budget.total_steps=0: budget.total_steps: expected an integer > 0, got 0``.

Order: every ``--set`` (in the order given), then ``--scale``, then ``--only``. The result
is an ordinary, smaller sweep: trial ids stay those of the full sweep, so a scaled-down run
and the full one address the same trials.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import yaml

from safex.config.yaml_loader import (
    KeyPath,
    Location,
    Locations,
    Problem,
    SafeLineLoader,
    SweepConfigError,
    _plain,
)

__all__ = ["ONLY_KEYS", "SweepOverrides"]

ONLY_KEYS = ("algorithm", "env", "seed")


@dataclass(frozen=True)
class SweepOverrides:
    """What the command line changed; ``fitted`` are the ``--set``s that ``--fit`` chose."""

    sets: tuple[str, ...] = ()
    scale: float | None = None
    only: tuple[str, ...] = ()
    fitted: tuple[str, ...] = ()

    def __bool__(self) -> bool:
        return bool(self.sets or self.scale is not None or self.only or self.fitted)

    def with_fitted(self, fitted: Sequence[str]) -> SweepOverrides:
        return SweepOverrides(self.sets, self.scale, self.only, tuple(fitted))

    def describe(self) -> str:
        """The overrides as a command line would give them (``--fit``'s choices last)."""
        parts = [f"--set {s}" for s in self.sets]
        if self.scale is not None:
            parts.append(f"--scale {self.scale:g}")
        if self.only:
            parts.append("--only " + " ".join(self.only))
        if self.fitted:
            parts.append("--fit (" + ", ".join(self.fitted) + ")")
        return " ".join(parts)

    def args(self) -> list[str]:
        """Arguments that reproduce the user's overrides (not ``--fit``'s) on another host."""
        out = [arg for s in self.sets for arg in ("--set", s)]
        if self.scale is not None:
            out += ["--scale", repr(self.scale)]
        if self.only:
            out += ["--only", *self.only]
        return out

    def as_dict(self) -> dict[str, Any]:
        return {"sets": list(self.sets), "scale": self.scale, "only": list(self.only),
                "fitted": list(self.fitted)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None) -> SweepOverrides:
        data = data or {}
        return cls(tuple(data.get("sets", ())), data.get("scale"), tuple(data.get("only", ())),
                   tuple(data.get("fitted", ())))

    def user_part(self) -> SweepOverrides:
        """The overrides without ``--fit``'s choices (what a user compares on resume)."""
        return SweepOverrides(self.sets, self.scale, self.only)

    # ------------------------------------------------------------------ applying
    def apply(self, data: Any, locations: Locations) -> tuple[Any, Locations]:
        """The edited data and locations; bad overrides raise a located SweepConfigError."""
        if not self:
            return data, locations
        data, locs = copy.deepcopy(data), dict(locations)
        problems: list[Problem] = []
        for expr in self.sets:
            problems += _apply_set(data, locs, expr, f"--set {expr}")
        for expr in self.fitted:
            problems += _apply_set(data, locs, expr, f"--fit ({expr})")
        if self.scale is not None:
            problems += _apply_scale(data, locs, self.scale)
        if self.only:
            problems += _apply_only(data, locs, self.only)
        if problems:
            raise SweepConfigError(problems)
        return data, locs


def _parse_path(key: str) -> KeyPath:
    return tuple(int(p) if p.isdigit() else p for p in key.strip().split("."))


def _apply_set(data: dict[str, Any], locs: Locations, expr: str,
               source: str) -> list[Problem]:
    key, sep, text = expr.partition("=")
    if not sep or not key.strip() or any(not p for p in key.strip().split(".")):
        return [Problem(source, None, (), "expected KEY=VALUE with a dotted KEY into the "
                                          "sweep file, e.g. budget.total_steps=200000")]
    path = _parse_path(key)
    try:
        value = _plain(yaml.load(text, Loader=SafeLineLoader), path, source, {})
    except (yaml.YAMLError, SweepConfigError) as exc:
        return [Problem(source, None, path, f"the value is not plain YAML: {exc}")]
    if path[0] == "algorithms" and len(path) > 2 and path[1] not in (data.get("algorithms")
                                                                      or {}):
        listed = ", ".join(map(str, data.get("algorithms") or {})) or "none"
        return [Problem(source, None, path[:2],
                        f"{path[1]!r} is not an algorithm of this sweep ({listed}); add it "
                        f"with --set algorithms.{path[1]}={{}}")]
    node: Any = data
    for i, part in enumerate(path[:-1]):
        if isinstance(node, dict):
            if node.get(part) is None:
                node[part] = {}
            node = node[part]
        elif isinstance(node, list) and isinstance(part, int) and part < len(node):
            node = node[part]
        else:
            return [Problem(source, None, path[:i + 1], f"cannot set {key.strip()}: "
                                                        f"{'.'.join(map(str, path[:i]))} "
                                                        f"is {node!r}, not a mapping")]
    last = path[-1]
    if isinstance(node, list):
        if not (isinstance(last, int) and last < len(node)):
            return [Problem(source, None, path, f"no item {last} in a list of {len(node)}")]
        node[last] = value
    elif isinstance(node, dict):
        node[last] = value
    else:
        return [Problem(source, None, path, f"cannot set {key.strip()}: its parent is "
                                            f"{node!r}, not a mapping")]
    _relocate(locs, path, value, source)
    return []


def _relocate(locs: Locations, path: KeyPath, value: Any, source: str) -> None:
    """Every location at or under ``path`` now points at the override that wrote it."""
    for old in [p for p in locs if p[:len(path)] == path]:
        del locs[old]
    locs[path] = Location(source, None)
    items = (value.items() if isinstance(value, dict)
             else enumerate(value) if isinstance(value, list) else ())
    for key, item in items:
        _relocate(locs, (*path, key), item, source)


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value > 0


def _apply_scale(data: dict[str, Any], locs: Locations, factor: float) -> list[Problem]:
    """Every total_steps times ``factor``, rounded to whole epochs (at least one); the
    batch (steps_per_epoch) is kept so the algorithm sees the same updates."""
    source = f"--scale {factor:g}"
    if not (isinstance(factor, int | float) and math.isfinite(factor) and factor > 0):
        return [Problem(source, None, (), f"expected a number > 0, got {factor!r}")]
    budget = data.get("budget")
    if not isinstance(budget, dict) or not _is_int(budget.get("total_steps")) \
            or not _is_int(budget.get("steps_per_epoch")):
        return []  # validation reports the budget itself
    base_total, base_epoch = budget["total_steps"], budget["steps_per_epoch"]

    def scaled(total: int, per_epoch: int) -> int:
        return max(1, round(total * factor / per_epoch)) * per_epoch

    per_robot = budget.get("per_robot") if isinstance(budget.get("per_robot"), dict) else {}
    for robot, over in per_robot.items():
        if not isinstance(over, dict):
            continue
        per_epoch = over.get("steps_per_epoch") if _is_int(over.get("steps_per_epoch")) \
            else base_epoch
        total = over.get("total_steps")
        if _is_int(total) or per_epoch != base_epoch:
            # A robot with its own batch but the base total gets an explicit total, so its
            # epochs are rounded to its own batch.
            over["total_steps"] = scaled(total if _is_int(total) else base_total, per_epoch)
            locs[("budget", "per_robot", robot, "total_steps")] = Location(source, None)
    budget["total_steps"] = scaled(base_total, base_epoch)
    locs[("budget", "total_steps")] = Location(source, None)
    return []


def _split_only(token: str) -> tuple[str, list[str]] | None:
    key, sep, values = token.partition("=")
    items = [v.strip() for v in values.split(",") if v.strip()]
    if not sep or key.strip() not in ONLY_KEYS or not items:
        return None
    return key.strip(), items


def _apply_only(data: dict[str, Any], locs: Locations,
                tokens: Sequence[str]) -> list[Problem]:
    """Keep the listed algorithms, envs (slates allowed) and seeds; the rest of the sweep
    (its budgets, resources, grid) is unchanged, so trial ids are those of the full sweep."""
    from safex.config import validation
    from safex.envs.suite import UnknownEnvError

    wanted: dict[str, list[str]] = {}
    for token in tokens:
        parsed = _split_only(token)
        source = f"--only {token}"
        if parsed is None:
            return [Problem(source, None, (), f"expected KEY=V1,V2,... with KEY one of "
                                              f"{', '.join(ONLY_KEYS)}, e.g. algorithm=ppo,cpo")]
        key, items = parsed
        if key in wanted:
            return [Problem(source, None, (), f"{key} is selected twice; list every value "
                                              f"in one {key}=A,B")]
        wanted[key] = items
    out: list[Problem] = []
    if "algorithm" in wanted:
        source = f"--only algorithm={','.join(wanted['algorithm'])}"
        algos = data.get("algorithms") if isinstance(data.get("algorithms"), dict) else {}
        missing = [a for a in wanted["algorithm"] if a not in algos]
        if missing:
            out.append(Problem(source, None, ("algorithms",),
                               f"not in this sweep: {', '.join(missing)}; its algorithms: "
                               f"{', '.join(map(str, algos))}"))
        else:
            data["algorithms"] = {a: v for a, v in algos.items() if a in wanted["algorithm"]}
            _drop_grid_keys(data, locs)
            locs[("algorithms",)] = Location(source, None)
    if "env" in wanted:
        source = f"--only env={','.join(wanted['env'])}"
        try:
            have = validation.expand_env_names(list(data.get("envs") or []))
        except (UnknownEnvError, TypeError):
            have = None  # validation reports the sweep's own env list
        if have is not None:
            try:
                chosen = validation.expand_env_names(wanted["env"])
            except UnknownEnvError as exc:
                return [*out, Problem(source, None, ("envs",), str(exc))]
            out += _keep_chosen(data, locs, "envs", have, chosen, source)
    if "seed" in wanted:
        source = f"--only seed={','.join(wanted['seed'])}"
        seeds = data.get("seeds")
        have_seeds = list(range(seeds)) if _is_int(seeds) else seeds
        if not all(s.lstrip("-").isdigit() for s in wanted["seed"]):
            out.append(Problem(source, None, ("seeds",), "seeds are integers"))
        elif isinstance(have_seeds, list):
            out += _keep_chosen(data, locs, "seeds", have_seeds,
                                [int(s) for s in wanted["seed"]], source)
    return out


def _keep_chosen(data: dict[str, Any], locs: Locations, key: str, have: list[Any],
                 chosen: list[Any], source: str) -> list[Problem]:
    """`data[key]` narrowed to `chosen` (in the sweep's order), or the values it lacks."""
    missing = [v for v in chosen if v not in have]
    if missing:
        return [Problem(source, None, (key,),
                        f"not in this sweep: {', '.join(map(str, missing))}; its {key}: "
                        f"{', '.join(map(str, have))}")]
    data[key] = [v for v in have if v in chosen]
    _relocate(locs, (key,), data[key], source)
    return []


def _drop_grid_keys(data: dict[str, Any], locs: Locations) -> None:
    """Grid keys that no longer apply to a kept algorithm go with the algorithms they
    targeted (the validator would rightly call them stray otherwise)."""
    from safex.config import validation

    grid = data.get("grid")
    if not isinstance(grid, dict):
        return
    algos = list(data["algorithms"])

    def applies(key: str) -> bool:
        target, dot, _ = str(key).rpartition(".")
        if dot:
            return target in algos
        try:
            return any(key in validation.config_fields(a) for a in algos)
        except (KeyError, ValueError, LookupError):
            return True  # an unknown algorithm: validation names it
    for key in [k for k in grid if not applies(k)]:
        del grid[key]
        for old in [p for p in locs if p[:2] == ("grid", key)]:
            del locs[old]
