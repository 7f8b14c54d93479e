"""What one trial is: `TrialSpec`, and the rule for resuming it from a checkpoint.

It lives in `config` (below orchestration) because sweep expansion produces trial specs and
the trial loop consumes them; orchestration imports config, never the reverse.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

from safex.envs.factory import resolve_env_id


@dataclass(frozen=True)
class TrialSpec:
    """What one trial trains: algorithm, env, seed, budget and per-worker layout."""

    algo: str
    env: str
    seed: int = 0
    total_steps: int = 1_000_000
    steps_per_epoch: int = 30_000
    num_workers: int = 1
    envs_per_worker: int = 10
    config: dict[str, Any] = field(default_factory=dict)
    init_from: str | None = None
    """The source of the starting parameters (`safex.config.transfer`): as the sweep names
    it until the driver resolves it to an MLflow run id (when it has one) or a checkpoint
    path; None trains from scratch."""
    init_parts: tuple[str, ...] = ("policy",)
    """What `init_from` provides: policy, critics, multiplier."""
    init_obs_map: str = "exact"
    """How observations map onto the source's: exact, or by_name (Safety Gym sensors)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "env", resolve_env_id(self.env))
        object.__setattr__(self, "init_parts", tuple(self.init_parts))
        for name in ("total_steps", "steps_per_epoch", "num_workers", "envs_per_worker"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be a positive integer, got {getattr(self, name)}")
        per_epoch = self.num_workers * self.envs_per_worker
        if self.steps_per_epoch % per_epoch:
            raise ValueError(
                f"steps_per_epoch ({self.steps_per_epoch}) must be divisible by "
                f"num_workers x envs_per_worker ({self.num_workers} x {self.envs_per_worker})")

    @property
    def epochs(self) -> int:
        return math.ceil(self.total_steps / self.steps_per_epoch)

    @property
    def steps_per_worker(self) -> int:
        return self.steps_per_epoch // self.num_workers

    def as_dict(self) -> dict[str, Any]:
        """Plain fields; the init_* fields only when the trial starts from a source, so
        checkpoints and MLflow params of ordinary trials are as before (and an older
        checkpoint still resumes)."""
        data = asdict(self)
        if self.init_from is None:
            for key in _INIT_FIELDS:
                data.pop(key)
        return data


_INIT_FIELDS = ("init_from", "init_parts", "init_obs_map")


def check_resumable(saved: Mapping[str, Any], spec: TrialSpec) -> None:
    """A checkpoint continues only the same trial; only its budget may grow."""
    mine = {k: v for k, v in spec.as_dict().items() if k != "total_steps"}
    theirs = {k: v for k, v in dict(saved).items() if k != "total_steps"}
    if _plain(mine) != _plain(theirs):
        diff = sorted(k for k in mine.keys() | theirs.keys()
                      if _plain(mine.get(k)) != _plain(theirs.get(k)))
        raise ValueError(f"checkpoint was written for a different trial (differs in "
                         f"{', '.join(diff)}): checkpoint {dict(saved)}, requested "
                         f"{spec.as_dict()}")


def _plain(value: Any) -> Any:
    """Tuples and lists compare alike (YAML, JSON and checkpoints disagree on them)."""
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    return value
