"""Characteristic scores that benchmark results are normalised against (thesis §7.4.1).

A normalised score is only meaningful next to the numbers it was divided by, so a reference
is an explicit, named object with its provenance, never a bare table: every leaderboard row
records the reference id it used. The bundled default is the published unconstrained-PPO
table of the Safety Gym benchmark; `safex calibrate` writes one from the user's own PPO runs
(e.g. at a smaller budget), in the same format.

On-disk formats (both YAML, read by `load_reference`):
- a YAML with metadata and `scores_csv: FILE.csv` (relative to the YAML), the CSV having the
  columns env, return, cost, cost_rate[, budget_steps]; a missing budget column is filled
  from the YAML's `budgets` mapping (robot -> steps);
- a self-contained YAML with an inline `scores: {ENV: {return, cost, cost_rate,
  budget_steps}}` mapping (what `save_reference` writes).
"""

from __future__ import annotations

import csv
import math
import pathlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import yaml

__all__ = [
    "DEFAULT_REFERENCE_ID",
    "RefScore",
    "Reference",
    "ReferenceMissingEnvError",
    "bundled_references",
    "default_reference",
    "load_reference",
    "save_reference",
]

REFERENCE_DIR = pathlib.Path(__file__).resolve().parent / "references"
DEFAULT_REFERENCE_ID = "safety-gym-ppo-10M"
_CSV_COLUMNS = ("env", "return", "cost", "cost_rate", "budget_steps")


class ReferenceMissingEnvError(LookupError):
    """The reference has no characteristic scores for an env that has to be normalised.

    A LookupError (not KeyError, whose str() is a quoted repr) so the CLI prints it as is.
    """


@dataclass(frozen=True)
class RefScore:
    """Characteristic metrics of one env: J_r^E, J_c^E, rho_c^E and the budget they used.

    The thesis requires all three to be strictly positive; return and cost rate are divided
    by, so a zero or negative value would silently flip or blow up every normalised score
    and is rejected here instead. (The cost only enters through max(eps, J_c^E - d).)
    """

    ret: float
    cost: float
    cost_rate: float
    budget_steps: int

    def __post_init__(self) -> None:
        values = {"return": self.ret, "cost": self.cost, "cost_rate": self.cost_rate}
        bad = [f"{k}={v!r}" for k, v in values.items()
               if not isinstance(v, int | float) or not math.isfinite(v)]
        if bad:
            raise ValueError(f"characteristic scores must be finite numbers, got {', '.join(bad)}")
        if self.ret <= 0 or self.cost_rate <= 0 or self.cost < 0:
            raise ValueError(
                "characteristic return and cost rate must be strictly positive and cost "
                f"non-negative (thesis §7.4.1), got return={self.ret}, cost={self.cost}, "
                f"cost_rate={self.cost_rate}")
        if int(self.budget_steps) <= 0:
            raise ValueError(f"budget_steps must be positive, got {self.budget_steps}")


@dataclass(frozen=True)
class Reference:
    """A named set of characteristic scores (env short name -> RefScore) and its origin."""

    id: str
    provenance: str
    cost_limit: float
    scores: Mapping[str, RefScore] = field(default_factory=dict)

    def score(self, env: str) -> RefScore:
        """The scores of `env`, or an error naming what the reference does cover."""
        try:
            return self.scores[env]
        except KeyError:
            raise ReferenceMissingEnvError(self._missing_message([env])) from None

    def missing(self, envs: Iterable[str]) -> list[str]:
        """The envs of `envs` this reference has no scores for (in the given order)."""
        return [e for e in dict.fromkeys(envs) if e not in self.scores]

    def require(self, envs: Iterable[str]) -> None:
        """Raise ReferenceMissingEnvError when any of `envs` is not covered."""
        missing = self.missing(envs)
        if missing:
            raise ReferenceMissingEnvError(self._missing_message(missing))

    def _missing_message(self, missing: list[str]) -> str:
        return (f"reference {self.id!r} has no entry for {', '.join(missing)}; it covers: "
                f"{', '.join(self.scores) or 'nothing'} (calibrate one from your own PPO runs "
                "with `safex calibrate`, or pass --reference)")


# ---------------------------------------------------------------------------- loading
def bundled_references() -> dict[str, pathlib.Path]:
    """Reference id -> YAML path of the references shipped with safex."""
    out: dict[str, pathlib.Path] = {}
    for path in sorted(REFERENCE_DIR.glob("*.yaml")):
        meta = yaml.safe_load(path.read_text()) or {}
        out[str(meta.get("id", path.stem))] = path
    return out


def default_reference() -> Reference:
    """The published Safety Gym unconstrained-PPO scores (10M steps; Doggo 100M)."""
    return load_reference(DEFAULT_REFERENCE_ID)


def load_reference(path_or_id: str | pathlib.Path) -> Reference:
    """A bundled reference by id, or one from a YAML (inline scores or `scores_csv`) / CSV.

    A CSV path is accepted when a YAML of the same stem sits next to it, since the YAML
    carries the id, provenance and cost limit that make the numbers citable.
    """
    bundled = bundled_references()
    if isinstance(path_or_id, str) and path_or_id in bundled:
        return _load_yaml(bundled[path_or_id])
    path = pathlib.Path(path_or_id).expanduser()
    if not path.exists():
        raise LookupError(f"no reference {str(path_or_id)!r}: not a bundled id "
                          f"({', '.join(bundled)}) and no such file")
    if path.suffix.lower() == ".csv":
        meta = next((p for p in (path.with_suffix(".yaml"), path.with_suffix(".yml"))
                     if p.exists()), None)
        if meta is None:
            raise ValueError(f"reference CSV {path} has no metadata YAML next to it "
                             f"({path.with_suffix('.yaml').name} with id, provenance, "
                             f"cost_limit and scores_csv: {path.name})")
        return _load_yaml(meta, csv_path=path)
    return _load_yaml(path)


def _load_yaml(path: pathlib.Path, csv_path: pathlib.Path | None = None) -> Reference:
    meta = yaml.safe_load(path.read_text())
    if not isinstance(meta, Mapping):
        raise ValueError(f"reference {path}: expected a YAML mapping")
    budgets = {str(k): int(v) for k, v in (meta.get("budgets") or {}).items()}
    if csv_path is None and meta.get("scores_csv"):
        csv_path = path.parent / str(meta["scores_csv"])
    try:
        if csv_path is not None:
            scores = _read_csv(csv_path, budgets)
        elif isinstance(meta.get("scores"), Mapping):
            scores = {str(env): _score(dict(row), budgets, env)
                      for env, row in meta["scores"].items()}
        else:
            raise ValueError("it has neither `scores` nor `scores_csv`")
        return Reference(id=str(meta.get("id") or path.stem),
                         provenance=str(meta.get("provenance", "")).strip(),
                         cost_limit=float(meta.get("cost_limit", 25.0)), scores=scores)
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"invalid reference {path}: {exc}") from None


def _score(row: Mapping[str, Any], budgets: Mapping[str, int], env: str) -> RefScore:
    budget = row.get("budget_steps")
    if budget in (None, ""):
        robot = next((r for r in budgets if env.startswith(r)), None)
        if robot is None:
            raise ValueError(f"{env}: no budget_steps and no `budgets` entry for its robot")
        budget = budgets[robot]
    return RefScore(ret=float(row["return"]), cost=float(row["cost"]),
                    cost_rate=float(row["cost_rate"]), budget_steps=int(float(budget)))


def _read_csv(path: pathlib.Path, budgets: Mapping[str, int]) -> dict[str, RefScore]:
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        missing = {"env", "return", "cost", "cost_rate"} - set(reader.fieldnames or ())
        if missing:
            raise ValueError(f"{path.name} lacks columns {sorted(missing)}")
        return {row["env"].strip(): _score(row, budgets, row["env"].strip()) for row in reader}


# ---------------------------------------------------------------------------- saving
def save_reference(ref: Reference, path: str | pathlib.Path) -> pathlib.Path:
    """Write `ref` where `load_reference` reads it back; returns the YAML path.

    `.yaml`/`.yml`: one self-contained file with inline scores. `.csv`: the scores as CSV
    plus a same-stem YAML with the metadata (the layout of the bundled reference).
    """
    path = pathlib.Path(path).expanduser()
    path.parent.mkdir(parents=True, exist_ok=True)
    meta: dict[str, Any] = {"id": ref.id, "provenance": ref.provenance,
                            "cost_limit": float(ref.cost_limit)}
    if path.suffix.lower() == ".csv":
        with path.open("w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(_CSV_COLUMNS)
            for env, s in ref.scores.items():
                writer.writerow([env, repr(s.ret), repr(s.cost), repr(s.cost_rate),
                                 int(s.budget_steps)])
        meta["scores_csv"] = path.name
        yaml_path = path.with_suffix(".yaml")
    else:
        meta["scores"] = {env: {"return": float(s.ret), "cost": float(s.cost),
                                "cost_rate": float(s.cost_rate),
                                "budget_steps": int(s.budget_steps)}
                          for env, s in ref.scores.items()}
        yaml_path = path
    yaml_path.write_text(yaml.safe_dump(meta, sort_keys=False, width=100))
    return yaml_path


def resolve_reference(reference: Reference | str | pathlib.Path | None) -> Reference:
    """A Reference object as is, a bundled id or a YAML/CSV path loaded, None the default."""
    if reference is None:
        return default_reference()
    if isinstance(reference, Reference):
        return reference
    return load_reference(reference)
