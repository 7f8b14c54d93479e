"""Sweep files: one YAML describes algorithms × grid points × envs × seeds, checked up front.

A sweep runs for days on a cluster, so every mistake that can be found from the file alone
(a typo in a key, an unknown algorithm or env, an override the algorithm rejects, a batch
the workers cannot split evenly) is reported before anything starts, each as
``file:line: dotted.key: what is wrong; what is allowed``. ``SweepSpec.expand`` then turns
the spec into ``TrialPlan``s in a fixed order with stable, readable ids, so reruns and
resumes address the same trials.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Annotated, Any

from pydantic import (
    BeforeValidator,
    Field,
    PrivateAttr,
    ValidationError,
    model_validator,
)

from safex.config import validation as _checks
from safex.config.overrides import SweepOverrides
from safex.config.sweep_sections import (
    Budget,
    Evaluation,
    Listed,
    PositiveInt,
    Resources,
    RobotBudget,
    Tracking,
    TrialPlan,
    TrialResources,
    _Model,
    _seeds,
)
from safex.config.transfer import InitFrom, as_init_from, fill_template
from safex.config.trial import TrialSpec
from safex.config.yaml_loader import Locations, SweepConfigError, load_with_extends
from safex.core.uris import redact_uri

__all__ = [
    "Budget", "Evaluation", "Resources", "RobotBudget", "SweepSpec", "Tracking", "TrialPlan",
    "TrialResources", "load_sweep", "plan_summary", "tracking_target",
]

class SweepSpec(_Model):
    """A validated sweep; build it with ``load_sweep`` (or ``from_dict``) to get located errors."""

    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9_.-]+$")]
    """Sweep name, also the default MLflow experiment; letters, digits, '_', '.', '-'."""

    algorithms: Annotated[
        dict[str, Annotated[dict[str, Any], BeforeValidator(lambda v: {} if v is None else v)]],
        Field(min_length=1),
    ]
    """Registry key -> config overrides ({} or null for the defaults), run in file order."""

    envs: Annotated[tuple[str, ...], Listed, Field(min_length=1)]
    """Slates (SG6, SG18, ...), Safety Gym envs (PointGoal1, Safexp-PointGoal1-v0), external
    envs ('original:ENV', 'external:PYTHON:ENV') or any registered gymnasium id (CartPole-v1)."""

    seeds: Annotated[tuple[Annotated[int, Field(ge=0)], ...], BeforeValidator(_seeds),
                     Field(min_length=1)]
    """Seeds to run, or a count n meaning 0..n-1."""

    budget: Budget
    """Steps per trial and per epoch."""

    resources: Resources = Resources()
    """Per-trial layout and sweep concurrency."""

    tracking: Tracking = Tracking()
    """MLflow target."""

    evaluation: Evaluation = Evaluation()
    """Scoring settings."""

    checkpoint_every: PositiveInt = 5
    """Checkpoint every this many epochs (and at the end)."""

    init_from: Annotated[InitFrom, BeforeValidator(as_init_from)] | None = None
    """Start every trial from another trial's final parameters (transfer, thesis §7.5):
    {run: TEMPLATE, parts: [policy, critics, multiplier], obs_map: exact|by_name}, or a
    string RUN (policy only); see `safex.config.transfer`. None trains from scratch."""

    grid: dict[str, Annotated[tuple[Any, ...], Listed, Field(min_length=1)]] = Field(
        default_factory=dict)
    """Config field (or algo.field) -> values, crossed per algorithm that has the field."""

    _source: str | None = PrivateAttr(None)
    _overrides: SweepOverrides = PrivateAttr(default_factory=SweepOverrides)
    _raw: tuple[Any, Locations] | None = PrivateAttr(None)  # the file's data, for reapply
    _source_path: str | None = PrivateAttr(None)
    _skipped: frozenset[str] = PrivateAttr(default_factory=frozenset)  # see `without`

    @classmethod
    def from_dict(cls, data: Any, file: str | None = None,
                  locations: Locations | None = None) -> SweepSpec:
        """Validate plain data; every problem becomes a located SweepConfigError."""
        try:
            spec = cls.model_validate(data)
        except ValidationError as exc:
            raise SweepConfigError(_checks.problems(cls, exc, file, locations or {})) from None
        spec._source = file
        return spec

    @model_validator(mode="after")
    def _semantics(self) -> SweepSpec:
        problems = _checks.semantic_problems(self)
        if problems:
            raise _checks.SemanticProblems(problems)
        return self

    @property
    def source(self) -> str | None:
        return self._source

    @property
    def source_path(self) -> str | None:
        """The file's absolute path, fixed when it was read (the cwd may go away later)."""
        return self._source_path

    @property
    def overrides(self) -> SweepOverrides:
        """The command-line edits this spec was built with (empty: the file as written)."""
        return self._overrides

    def reapply(self, overrides: SweepOverrides) -> SweepSpec:
        """The same file with other overrides, without reading it again (a Ray job's
        working directory may be gone by the time ``--fit`` asks)."""
        if self._raw is None:
            raise ValueError("reapply needs a spec made by load_sweep")
        data, locations = self._raw
        spec = _build(data, locations, self._source, overrides)
        spec._source_path, spec._skipped = self._source_path, self._skipped
        return spec

    def without(self, trial_ids: Iterable[str]) -> SweepSpec:
        """The same sweep less these trials (`submit --skip-finished`: trials a store
        already holds finished); `expand` leaves them out, `skipped` lists them."""
        spec = self.model_copy()  # private attributes (source, overrides, raw data) included
        spec._skipped = frozenset(trial_ids)
        return spec

    @property
    def skipped(self) -> tuple[str, ...]:
        return tuple(sorted(self._skipped))

    def file_data(self) -> Any:
        """The sweep file as merged (``extends:`` resolved), before any override."""
        if self._raw is None:
            return self.model_dump(mode="json")
        return copy.deepcopy(self._raw[0])

    @property
    def env_names(self) -> tuple[str, ...]:
        """The envs to run, slates expanded, as canonical ids (suite envs by short name)."""
        return _checks.expand_env_names(self.envs)

    @property
    def experiment(self) -> str:
        return self.tracking.experiment or self.name

    def grid_points(self, algo: str) -> list[dict[str, Any]]:
        """The grid points that apply to ``algo`` ([{}] when none do), in file order."""
        axes = _checks.grid_axes(self, algo)
        values = [self.grid[key] for key, _ in axes]
        return [{f: v for (_, f), v in zip(axes, combo, strict=True)}
                for combo in itertools.product(*values)]

    def trial_config(self, algo: str, point: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """User overrides, then the grid point, then evaluation.cost_limit if still unset."""
        config = {**copy.deepcopy(self.algorithms[algo]), **copy.deepcopy(dict(point or {}))}
        limit = self.evaluation.cost_limit
        if limit is not None and "cost_limit" not in config \
                and "cost_limit" in _checks.config_fields(algo):
            config["cost_limit"] = limit
        return config

    def expand(self) -> list[TrialPlan]:
        """Trials ordered algorithms (file order) × grid points × envs × seeds."""
        res = self.resources
        resources = TrialResources(
            cpus=res.learner_cpus + res.rollout_workers * res.worker_cpus,
            learner_cpus=res.learner_cpus, worker_cpus=res.worker_cpus,
            num_workers=res.rollout_workers, gpus=1.0 if res.learner_device == "cuda" else 0.0,
            learner_device=res.learner_device, custom=tuple(sorted(res.custom.items())))
        plans = []
        for algo in self.algorithms:
            window = (self.budget.off_policy_steps_per_epoch
                      if _off_policy(algo) else None)
            for point in self.grid_points(algo):
                suffix = f"-{_point_hash(point)}" if point else ""
                for env in self.env_names:
                    total, per_epoch = self.budget.for_robot(_checks.robot_of(env))
                    per_epoch = window or per_epoch
                    for seed in self.seeds:
                        spec = TrialSpec(
                            algo=algo, env=env, seed=seed, total_steps=total,
                            steps_per_epoch=per_epoch, num_workers=res.rollout_workers,
                            envs_per_worker=res.envs_per_worker,
                            config=self.trial_config(algo, point),
                            **self._init_fields(algo, env, seed, suffix))
                        plans.append(TrialPlan(f"{algo}-{_id_part(env)}-s{seed}{suffix}",
                                               spec, resources, dict(point)))
        return [p for p in plans if p.trial_id not in self._skipped]

    def _init_fields(self, algo: str, env: str, seed: int, suffix: str) -> dict[str, Any]:
        """A trial's init_* TrialSpec fields: the source as named (the driver resolves it)."""
        init = self.init_from
        if init is None:
            return {}
        return {"init_from": fill_template(init.run, algo, _id_part(env), seed, suffix),
                "init_parts": init.parts, "init_obs_map": init.obs_map}

    def resolved(self) -> dict[str, Any]:
        """The fully resolved sweep as plain data (MLflow params, ``resolved.yaml``).

        Envs are expanded to short names, seeds to a list, the experiment is filled in and
        each algorithm's overrides include the injected cost limit; loading the result as a
        sweep file yields the same plan.
        """
        data = self.model_dump(mode="json")
        data["algorithms"] = {algo: self.trial_config(algo) for algo in self.algorithms}
        data["envs"] = list(self.env_names)
        data["tracking"]["experiment"] = self.experiment
        return data


def _id_part(env: str) -> str:
    """An env id as it may appear in a trial id (a directory name and an MLflow run name).

    Suite names and plain gymnasium ids (CartPole-v1) are kept; ids with other characters
    (``ALE/Pong-v5``, ``external:/usr/bin/python3:Foo-v0``) are cleaned, shortened and given
    a hash of the original so two ids never clean to the same part.
    """
    clean = re.sub(r"[^A-Za-z0-9_.-]+", "_", env).strip("_")
    if clean == env:
        return env
    return f"{clean[-40:].strip('_')}-{hashlib.sha1(env.encode()).hexdigest()[:6]}"


def _point_hash(point: Mapping[str, Any]) -> str:
    """Short, process-independent hash of a grid point (sha1 of canonical JSON)."""
    text = json.dumps(point, sort_keys=True, separators=(",", ":"), default=repr)
    return hashlib.sha1(text.encode()).hexdigest()[:6]


def load_sweep(path: str | Path, overrides: SweepOverrides | None = None) -> SweepSpec:
    """Read, merge (``extends:``), apply command-line ``overrides`` and validate a sweep
    file; writes nothing anywhere. Problems an override causes are located at it."""
    data, locations = load_with_extends(path)
    spec = _build(data, locations, str(path), overrides or SweepOverrides())
    spec._source_path = str(Path(path).resolve())
    return spec


def _build(data: Any, locations: Locations, file: str | None,
           overrides: SweepOverrides) -> SweepSpec:
    edited, edited_locations = overrides.apply(data, locations)
    spec = SweepSpec.from_dict(edited, file, edited_locations)
    spec._overrides, spec._raw = overrides, (data, locations)
    return spec


def tracking_target(spec: SweepSpec) -> str:
    uri = (redact_uri(spec.tracking.uri) if spec.tracking.uri
           else f"sqlite:///{Path.cwd() / 'mlflow.db'} (MLflow default)")
    return f"MLflow {uri}, experiment {spec.experiment!r}"


def plan_summary(spec: SweepSpec, max_rows: int | None = None) -> str:
    """A human-readable plan: header, one row per trial (elided past max_rows), totals."""
    plans = spec.expand()
    res = spec.resources
    grid_counts = {len(spec.grid_points(a)) for a in spec.algorithms}
    lines = [
        f"sweep {spec.name}" + (f" ({spec.source})" if spec.source else ""),
        f"trials: {len(plans)} = {len(spec.algorithms)} algorithms"
        + (f" (grid points: {'/'.join(map(str, sorted(grid_counts)))})"
           if spec.grid else "")
        + f" x {len(spec.env_names)} envs x {len(spec.seeds)} seeds",
        f"tracking: {tracking_target(spec)}",
        f"concurrency: {res.max_concurrent_trials} trials at once, "
        f"max_failures {res.max_failures}, learner on {res.learner_device}, "
        f"checkpoint every {spec.checkpoint_every} epochs",
    ]
    if spec.overrides:
        lines.insert(1, f"overrides (command line): {spec.overrides.describe()}")
    if spec.init_from is not None:
        init = spec.init_from
        lines.append(f"init_from: {init.run} ({', '.join(init.parts)}; obs_map "
                     f"{init.obs_map}), resolved when the sweep is submitted")
    header = ("trial id", "algo", "env", "seed", "steps", "epochs", "workers×envs", "CPUs")
    rows = [(p.trial_id, p.spec.algo, p.spec.env, str(p.spec.seed),
             f"{p.spec.total_steps:,}", str(p.spec.epochs),
             f"{p.spec.num_workers}×{p.spec.envs_per_worker}", f"{p.resources.cpus:g}")
            + ((json.dumps(p.grid),) if spec.grid else ()) for p in plans]
    if spec.grid:
        header += ("grid",)
    if max_rows is not None and len(rows) > max_rows:
        head = max(max_rows // 2, 1)
        elided = ("...",) * len(header)
        rows = [*rows[:head], elided, *rows[len(rows) - (max_rows - head):]]
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    for row in [header, tuple("-" * w for w in widths), *rows]:
        lines.append("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip())
    total = sum(p.spec.total_steps for p in plans)
    lines.append(f"total env steps: {total:,}")
    return "\n".join(lines)


def _off_policy(algo: str) -> bool:
    """Whether `algo` trains from a replay buffer (its config class says so); unknown keys
    are validation's to report."""
    from safex.algorithms import registry

    try:
        return bool(getattr(registry.config_class(algo), "off_policy", False))
    except LookupError:
        return False
