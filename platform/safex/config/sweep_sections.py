"""The sections of a sweep file (budget, resources, tracking, evaluation) as validated
models, and what one expanded trial reserves (`TrialResources`, `TrialPlan`).

`safex.config.sweep` builds the whole `SweepSpec` from these; they live apart so that the
file's schema can be read section by section.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    model_validator,
)

from safex.config.trial import TrialSpec

__all__ = [
    "Budget",
    "Evaluation",
    "Listed",
    "PositiveFloat",
    "PositiveInt",
    "Resources",
    "Robot",
    "RobotBudget",
    "Tracking",
    "TrialPlan",
    "TrialResources",
]

Robot = Literal["Point", "Car", "Doggo"]
PositiveInt = Annotated[int, Field(gt=0)]
PositiveFloat = Annotated[float, Field(gt=0)]


def _listed(value: Any) -> Any:
    """YAML gives lists; the frozen spec stores tuples (strict mode would reject lists)."""
    return tuple(value) if isinstance(value, list) else value


def _seeds(value: Any) -> Any:
    if isinstance(value, int) and not isinstance(value, bool):
        if value < 1:
            raise ValueError(f"a seed count n means seeds 0..n-1 and must be >= 1, got {value}")
        return tuple(range(value))
    if isinstance(value, list | tuple):
        return tuple(value)
    raise ValueError(f"expected a list of seeds or a count n (seeds 0..n-1), got {value!r}")


Listed = BeforeValidator(_listed)


class _Model(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", strict=True,
                              use_attribute_docstrings=True)


class RobotBudget(_Model):
    """Budget overrides for every env of one robot (Doggo needs 10× the steps, §7.4.2)."""

    total_steps: PositiveInt | None = None
    """Env steps per trial for this robot; None keeps budget.total_steps."""

    steps_per_epoch: PositiveInt | None = None
    """Env steps per epoch for this robot; None keeps budget.steps_per_epoch."""


class Budget(_Model):
    """How long each trial trains and how big each on-policy batch is."""

    total_steps: PositiveInt
    """Env steps per trial (the paper: 10M, Doggo 100M)."""

    steps_per_epoch: PositiveInt
    """Env steps per epoch = one learner batch (the paper: 30k, Doggo 60k)."""

    per_robot: dict[Robot, RobotBudget] = {}
    """Per-robot overrides, e.g. {Doggo: {total_steps: 100_000_000, steps_per_epoch: 60_000}}."""

    off_policy_steps_per_epoch: PositiveInt | None = None
    """The window of the off-policy algorithms' trials (sac, td3, ...: env steps between
    policy broadcasts, and the logging epoch), which is no batch size and wants to be far
    shorter than an on-policy batch; None keeps steps_per_epoch (per_robot's included)."""

    def for_robot(self, robot: str | None) -> tuple[int, int]:
        """(total_steps, steps_per_epoch) after the robot's overrides (None: an env outside
        the Safety Gym suite, which has no robot and takes the base budget)."""
        over = self.per_robot.get(robot) if robot else None  # type: ignore[call-overload]
        total = over.total_steps if over and over.total_steps else self.total_steps
        per_epoch = over.steps_per_epoch if over and over.steps_per_epoch else self.steps_per_epoch
        return total, per_epoch


class Resources(_Model):
    """Per-trial layout and the sweep's concurrency (what Ray Tune reserves and retries)."""

    rollout_workers: PositiveInt = 1
    """Rollout worker actors per trial."""

    envs_per_worker: PositiveInt = 10
    """Envs each worker steps in lockstep; steps_per_epoch must split evenly over all envs."""

    worker_cpus: PositiveFloat = 1.0
    """CPUs reserved per rollout worker."""

    learner_cpus: PositiveFloat = 1.0
    """CPUs reserved for the learner."""

    learner_device: Literal["cpu", "cuda"] = "cpu"
    """Where the learner updates: cpu, or cuda (reserves one GPU per trial)."""

    max_concurrent_trials: PositiveInt = 1
    """Trials running at once."""

    max_failures: Annotated[int, Field(ge=0)] = 1
    """Tune retries per trial (from its last checkpoint) before the trial counts as failed."""

    custom: dict[Annotated[str, Field(min_length=1)], PositiveFloat] = {}
    """Custom Ray resources each bundle of a trial (learner, every worker) reserves, e.g.
    {sim_node: 0.01}: trials then run only on nodes started with them
    (`ray start --resources '{"sim_node": 1}'`)."""


class Tracking(_Model):
    """Where MLflow records the sweep."""

    uri: Annotated[str, Field(min_length=1)] | None = None
    """MLflow tracking URI; None is MLflow's default (./mlflow.db sqlite in the cwd)."""

    experiment: Annotated[str, Field(min_length=1)] | None = None
    """MLflow experiment; None uses the sweep name."""


class Evaluation(_Model):
    """How trials are scored."""

    cost_limit: Annotated[float, Field(ge=0)] | None = None
    """Cost limit d for scoring; also injected into every algorithm config with a
    cost_limit field the sweep does not set, so training and scoring agree."""

    episodes: PositiveInt = 10
    """Evaluation episodes per checkpoint."""

    video: bool = True
    """Film each finished trial's final policy on a held-out layout (video/final.mp4)."""

    video_width: Annotated[int, Field(ge=16, le=1024)] = 256
    video_height: Annotated[int, Field(ge=16, le=1024)] = 256
    video_frames: Annotated[int, Field(ge=1, le=10_000)] = 300
    """Frames at most (one per env step, from the episode's start)."""

    video_fps: Annotated[int, Field(ge=1, le=120)] = 30
    video_bitrate_kbps: Annotated[int, Field(ge=50, le=50_000)] = 800
    video_camera: Literal["track", "overhead", "vision"] = "track"

    video_every: Annotated[int, Field(ge=0)] = 0
    """Also film the policy every this many epochs (video/epoch_<E>.mp4, same settings),
    off the trial's critical path; 0 (the default) films only the final policy."""

    @model_validator(mode="after")
    def _periodic_needs_video(self) -> Evaluation:
        if self.video_every and not self.video:
            raise ValueError(f"video_every: {self.video_every} films the policy during "
                             "training, but video is false; set video: true or drop "
                             "video_every")
        return self

    def video_settings(self) -> dict[str, Any] | None:
        """`safex.eval.video.VideoSettings` fields, or None with `video: false`."""
        if not self.video:
            return None
        return {"width": self.video_width, "height": self.video_height,
                "max_frames": self.video_frames, "fps": self.video_fps,
                "bitrate_kbps": self.video_bitrate_kbps, "camera": self.video_camera}


@dataclass(frozen=True)
class TrialResources:
    """What one trial reserves: the learner's bundle plus one bundle per rollout worker."""

    cpus: float
    learner_cpus: float
    worker_cpus: float
    num_workers: int
    gpus: float
    learner_device: str
    custom: tuple[tuple[str, float], ...] = ()

    def bundles(self) -> list[dict[str, float]]:
        """Ray placement-group bundles: the learner's CPUs first (shared with the Tune
        function driving the trial, which holds bundle 0), then its GPU in a bundle of its
        own (so the learner actor, not the driver, is given the device), then the workers.
        Custom resources go into every bundle, so every part lands on a node that has them."""
        extra = dict(self.custom)
        gpu = [{"GPU": self.gpus, **extra}] if self.gpus else []
        return [{"CPU": self.learner_cpus, **extra}, *gpu] + [
            {"CPU": self.worker_cpus, **extra} for _ in range(self.num_workers)]


@dataclass(frozen=True)
class TrialPlan:
    """One expanded trial: a stable id, what to train, what to reserve, its grid point."""

    trial_id: str
    spec: TrialSpec
    resources: TrialResources
    grid: dict[str, Any] = field(default_factory=dict)


