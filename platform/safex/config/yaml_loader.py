"""Safe YAML loading that remembers where every key came from, plus ``extends:`` merging.

Experiment files are shared and reviewed like code, so loading one must never run code:
the loader is a ``yaml.SafeLoader`` subclass, and any language-specific tag
(``!!python/object/apply:os.system``) is rejected with a located error. It also records the
line of every mapping key and list item, so a validation error deep inside a merged,
multi-file sweep can still say ``experiments/x.yaml:12: algorithms.ppo.cost_limt: ...``.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

__all__ = [
    "KeyPath",
    "Locations",
    "Problem",
    "SafeLineLoader",
    "SweepConfigError",
    "dotted",
    "load_with_extends",
    "load_yaml",
]

KeyPath = tuple[str | int, ...]


@dataclass(frozen=True)
class Problem:
    """One located complaint: file, 1-based line (None when unknown), key path, message."""

    file: str | None
    line: int | None
    path: KeyPath
    message: str

    def __str__(self) -> str:
        where = self.file or "<sweep>"
        if self.line is not None:
            where += f":{self.line}"
        key = dotted(self.path)
        return f"{where}: {key}: {self.message}" if key else f"{where}: {self.message}"


class SweepConfigError(ValueError):
    """A sweep file is invalid; ``str()`` is one ``file:line: key.path: message`` per problem.

    A ValueError so generic input-validation handlers catch it; ``problems`` keeps the parts
    for tools that want to point at the exact spot (editors, CI annotations).
    """

    def __init__(self, problems: Iterable[Problem]) -> None:
        self.problems = tuple(problems)
        super().__init__("\n".join(str(p) for p in self.problems))


@dataclass(frozen=True)
class Location:
    """Where a value came from: a file and line, or a command-line override (line None)."""

    file: str
    line: int | None


Locations = dict[KeyPath, Location]


def dotted(path: KeyPath) -> str:
    return ".".join(str(part) for part in path)


class _LineDict(dict):
    """A mapping as loaded, plus the line of the mapping and of each of its keys."""

    line: int
    key_lines: dict[Any, int]


class _LineList(list):
    line: int
    item_lines: list[int]


class SafeLineLoader(yaml.SafeLoader):
    """SafeLoader that records key/item lines, rejects duplicate keys and reads ``1e-3``.

    PyYAML follows YAML 1.1, where ``1e-3`` (no dot) is a *string*; sweep files write grid
    values that way, so a YAML 1.2-style float resolver is added for this loader only.
    """


SafeLineLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def _construct_map(loader: SafeLineLoader, node: yaml.MappingNode) -> Any:
    data = _LineDict()
    yield data
    key_lines: dict[Any, int] = {}
    for key_node, _ in node.value:
        if key_node.tag == "tag:yaml.org,2002:merge":  # `<<: *base` may be overridden
            continue
        key = loader.construct_object(key_node)
        if not isinstance(key, str | int | float | bool | None):
            continue  # unhashable or odd keys: construct_mapping reports them below
        if key in key_lines:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r} (first on line {key_lines[key]})",
                key_node.start_mark)
        key_lines[key] = key_node.start_mark.line + 1
    data.update(loader.construct_mapping(node))  # flattens `<<`, checks hashability
    data.line, data.key_lines = node.start_mark.line + 1, key_lines


def _construct_seq(loader: SafeLineLoader, node: yaml.SequenceNode) -> Any:
    data = _LineList()
    yield data
    data.extend(loader.construct_sequence(node))
    data.line = node.start_mark.line + 1
    data.item_lines = [item.start_mark.line + 1 for item in node.value]


SafeLineLoader.add_constructor("tag:yaml.org,2002:map", _construct_map)
SafeLineLoader.add_constructor("tag:yaml.org,2002:seq", _construct_seq)


MAX_NODES = 100_000  # far beyond any sweep; stops alias bombs ("billion laughs")


def _plain(value: Any, path: KeyPath, file: str, locs: Locations,
           active: frozenset[int] = frozenset()) -> Any:
    """Strip the line-tracking containers, recording each key's location under its path.

    Aliases are expanded into independent copies, so a self-referencing alias or one that
    multiplies into millions of nodes is refused instead of hanging the loader.
    """
    if not isinstance(value, _LineDict | _LineList):
        return value
    if id(value) in active:
        raise SweepConfigError([Problem(file, value.line, path, "recursive YAML alias")])
    if len(locs) > MAX_NODES:
        raise SweepConfigError([Problem(file, value.line, path,
                                        f"more than {MAX_NODES} nodes after alias expansion")])
    active = active | {id(value)}
    if isinstance(value, _LineDict):
        out = {}
        for key, item in value.items():
            locs[(*path, key)] = Location(file, value.key_lines.get(key, value.line))
            out[key] = _plain(item, (*path, key), file, locs, active)
        return out
    for i, line in enumerate(value.item_lines):
        locs[(*path, i)] = Location(file, line)
    return [_plain(item, (*path, i), file, locs, active) for i, item in enumerate(value)]


def load_yaml(path: Path, text: str | None = None) -> tuple[Any, Locations]:
    """Parse one file safely; returns plain data and the location of every key and item."""
    file = str(path)
    try:
        text = path.read_text(encoding="utf-8") if text is None else text
    except OSError as exc:
        raise SweepConfigError([Problem(file, None, (), f"cannot read file: {exc}")]) from None
    try:
        raw = yaml.load(text, Loader=SafeLineLoader)
    except yaml.constructor.ConstructorError as exc:
        mark = exc.problem_mark
        message = exc.problem or str(exc)
        if "could not determine a constructor" in message:
            message = (f"{message}; only plain YAML (mappings, lists, strings, numbers, "
                       "booleans, null) is allowed: tags such as !!python/object are "
                       "rejected and never executed")
        raise SweepConfigError(
            [Problem(file, mark.line + 1 if mark else None, (), message)]) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        message = getattr(exc, "problem", None) or str(exc)
        raise SweepConfigError(
            [Problem(file, mark.line + 1 if mark else None, (), f"invalid YAML: {message}")]
        ) from None
    locs: Locations = {}
    return _plain(raw, (), file, locs), locs


def _deep_merge(base: Any, over: Any) -> Any:
    """Mappings merge key by key (later wins); anything else, lists included, is replaced."""
    if isinstance(base, Mapping) and isinstance(over, Mapping):
        out = dict(base)
        for key, value in over.items():
            out[key] = _deep_merge(base[key], value) if key in base else value
        return out
    return over


def _exists(data: Any, path: KeyPath) -> bool:
    for part in path:
        if isinstance(data, Mapping) and part in data:
            data = data[part]
        elif isinstance(data, list) and isinstance(part, int) and part < len(data):
            data = data[part]
        else:
            return False
    return True


def load_with_extends(path: Path | str, _stack: tuple[Path, ...] = ()) -> tuple[Any, Locations]:
    """Load ``path`` after merging the files its ``extends:`` names (relative to it).

    Bases merge in the order listed, then the file itself on top. A file that (transitively)
    extends itself is an error naming the whole chain; a diamond (two bases sharing one) is
    fine. The returned data no longer contains ``extends``.
    """
    path = Path(path)
    resolved = path.resolve()
    data, locs = load_yaml(path)
    if not isinstance(data, dict):
        kind = "an empty file" if data is None else type(data).__name__
        raise SweepConfigError([Problem(str(path), 1, (), f"expected a mapping, got {kind}")])
    if "extends" not in data:
        return data, locs
    extends = data.pop("extends")
    here = locs.get(("extends",))
    line = here.line if here else None
    names = [extends] if isinstance(extends, str) else extends
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise SweepConfigError([Problem(str(path), line, ("extends",),
                                        "expected a file path or a list of file paths")])
    merged: Any = {}
    merged_locs: Locations = {}
    for i, name in enumerate(names):
        base = path.parent / name
        item_line = locs.get(("extends", i), here)
        where = item_line.line if item_line else line
        chain = (*_stack, resolved)
        if base.resolve() in chain:
            cycle = " -> ".join(str(p) for p in (*chain, base.resolve()))
            raise SweepConfigError([Problem(str(path), where, ("extends",),
                                            f"extends cycle: {cycle}")])
        if not base.is_file():
            raise SweepConfigError([Problem(str(path), where, ("extends",),
                                            f"base file {str(base)!r} does not exist")])
        base_data, base_locs = load_with_extends(base, chain)
        merged = _deep_merge(merged, base_data)
        merged_locs.update(base_locs)
    merged = _deep_merge(merged, data)
    merged_locs.update({p: loc for p, loc in locs.items() if p[:1] != ("extends",)})
    return merged, {p: loc for p, loc in merged_locs.items() if _exists(merged, p)}
