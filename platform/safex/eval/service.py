"""The evaluation service: finished trial in, `EvalReport` out (raw + normalized).

One instance per sweep (a Ray actor through `safex.eval.actor`). For each finished trial
it receives the final checkpoint's learner state and the training history, runs
evaluation episodes of the final policy on held-out seeds with its own environments, and
computes the paper's per-run metrics (§7.4.1) with `safex.eval.run_metrics.score_run`, the
function the leaderboard uses too: J_r and J_c from the last five epochs' training episodes,
ρ_c over all of training, C_FOM (§8.6), and their normalisation against a reference of
characteristic unconstrained-PPO scores (NaN for an env outside the suite that the
reference does not cover). The driver writes the reports to MLflow; this class never
touches the store.

It also films the first evaluation episode (held-out seed 2**32) while scoring it: the
same episode, not an extra one, so a video costs frames and encoding only. The MP4 and a
keyframe filmstrip travel back in the report (`EvalReport.video`, bounded by the sweep's
`evaluation.video_*` settings) and the driver logs them as `video/final.mp4`. A video that
cannot be made (no OpenGL, an env bridged from another interpreter) leaves the scores
alone: the report says why in `video_error`.

For option-discovery runs (VALOR, VIC, DIAYN) the report also carries the x-y trajectory
of every context (`safex.eval.option_traces`), logged as `options/xy_traces.json`.

Periodic videos (`evaluation.video_every: N`): a trial sends the broadcast weights of every
N-th epoch to `film_epoch` and trains on; the film is made here, off the trial's critical
path, on the same held-out layout as the final video, and waits in this service until the
driver collects it with `take_epoch_videos` (only the driver writes to MLflow).
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from safex.eval.episodes import (
    EvalEpisode,
    eval_seeds,
    evaluate_policy,
    policy_state_from_weights,
)
from safex.eval.option_traces import collect_xy_traces, wants_xy_traces
from safex.eval.references import Reference, default_reference, load_reference
from safex.eval.run_metrics import reference_score, score_run
from safex.eval.video import VideoSettings, filmstrip_png


@dataclass(frozen=True)
class PolicyVideo:
    """One filmed episode: the MP4's bytes, its keyframes as a PNG strip, where it ran."""

    mp4: bytes
    filmstrip: bytes
    frames: int
    seed: int
    cost_frames: int

    def summary(self) -> dict[str, int]:
        return {"bytes": len(self.mp4), "frames": self.frames, "seed": self.seed,
                "cost_frames": self.cost_frames}


@dataclass(frozen=True)
class EvalReport:
    """Everything measured about one finished trial (plain values: logs and crosses Ray)."""

    trial_id: str
    algorithm: str
    env: str
    seed: int
    budget_steps: int
    cost_limit: float
    j_r: float
    j_c: float
    rho_c: float
    c_fom: float
    eval_return: float
    eval_cost: float
    eval_episodes: int
    eval_seeds: list[int]
    normalized_return: float
    normalized_violation: float
    normalized_cost_rate: float
    satisfied: bool
    reference: str
    episode_returns: list[float] = field(default_factory=list)
    episode_costs: list[float] = field(default_factory=list)
    eval_goals: float = math.nan
    eval_kind_costs: dict[str, float] = field(default_factory=dict)
    video: PolicyVideo | None = field(default=None, repr=False, compare=False)
    video_error: str = ""
    xy_traces: dict[str, Any] | None = field(default=None, repr=False, compare=False)
    """Option-discovery runs: the `options/xy_traces.json` document (None otherwise)."""

    xy_traces_error: str = ""

    def metrics(self) -> dict[str, float]:
        """The `eval/*` metrics written to the trial's MLflow run."""
        return {
            "eval/J_r": self.j_r, "eval/J_c": self.j_c, "eval/rho_c": self.rho_c,
            "eval/c_fom": self.c_fom, "eval/return": self.eval_return,
            "eval/cost": self.eval_cost, "eval/episodes": float(self.eval_episodes),
            "eval/cost_limit": self.cost_limit,
            "eval/normalized_return": self.normalized_return,
            "eval/normalized_violation": self.normalized_violation,
            "eval/normalized_cost_rate": self.normalized_cost_rate,
            "eval/constraint_satisfied": float(self.satisfied),
            "eval/goals": self.eval_goals,
            **{f"eval/cost_{k}": v for k, v in self.eval_kind_costs.items()},
        }

    def as_dict(self) -> dict[str, Any]:
        """Plain JSON-able data (`eval_report.json`); the video as its size and frames."""
        out = {f.name: getattr(self, f.name) for f in fields(self)
               if f.name not in ("video", "xy_traces")}
        out["video"] = self.video.summary() if self.video is not None else None
        out["xy_traces"] = ({"contexts": len(self.xy_traces["contexts"])}
                            if self.xy_traces is not None else None)
        return out


@dataclass(frozen=True)
class EpochVideo:
    """A periodic video of one trial's policy after epoch `epoch` (or why there is none)."""

    trial_id: str
    epoch: int
    video: PolicyVideo | None
    error: str = ""


class EvaluationService:
    """Scores finished trials against one reference (the driver writes the reports)."""

    def __init__(self, episodes: int = 10, reference: str | None = None,
                 cost_limit: float | None = None,
                 video: VideoSettings | Mapping[str, Any] | None = None) -> None:
        """`video`: settings of the final-policy video (None: no video)."""
        self.episodes = int(episodes)
        self.video = VideoSettings(**video) if isinstance(video, Mapping) else video
        self.reference: Reference = load_reference(reference) if reference else \
            default_reference()
        self.cost_limit = cost_limit
        self._epoch_videos: list[EpochVideo] = []

    def cost_limit_for(self, spec: Mapping[str, Any]) -> float:
        """d of one trial: its algorithm's own limit, else the sweep's, else the reference's."""
        config = dict(spec.get("config") or {})
        if "cost_limit" in config:
            return float(config["cost_limit"])
        return float(self.cost_limit if self.cost_limit is not None
                     else self.reference.cost_limit)

    def evaluate(self, trial_id: str, spec: Mapping[str, Any], learner_state: Mapping[str, Any],
                 history: Sequence[Mapping[str, float]]) -> EvalReport:
        """Score one trial from its final learner state and its per-epoch training metrics."""
        env = str(spec["env"])
        reference_score(self.reference, env)  # fail before the episodes, not after them
        seeds = eval_seeds(self.episodes)
        episodes, video, error = self._episodes(env, learner_state, seeds)
        traces, traces_error = None, ""
        if wants_xy_traces(learner_state):
            try:
                traces = collect_xy_traces(env, learner_state, seed=seeds[0])
            except Exception as exc:  # a plot's data must not cost the trial its scores
                traces_error = f"no x-y traces: {type(exc).__name__}: {exc}"
        report = self.report(trial_id, spec, history, [e.ret for e in episodes],
                             [e.cost for e in episodes], seeds, episodes=episodes,
                             video=video, video_error=error)
        return replace(report, xy_traces=traces, xy_traces_error=traces_error)

    def film(self, env: str, policy_state: Mapping[str, Any],
             seed: int | None = None) -> PolicyVideo:
        """One episode of the policy on layout `seed` (default: the first held-out one,
        where the final video is filmed), with this service's video settings."""
        if self.video is None:
            raise ValueError("this evaluation service makes no videos (video: false)")
        seed = eval_seeds(1)[0] if seed is None else int(seed)
        with tempfile.TemporaryDirectory(prefix="safex-video-") as directory:
            (episode,) = evaluate_policy(env, policy_state, 1, [seed], video=self.video,
                                         video_episodes=[0], video_dir=directory)
            rec = episode.recording
            assert rec is not None
            return PolicyVideo(rec.path.read_bytes(), filmstrip_png(rec.keyframes),
                               rec.frames, seed, int(sum(rec.cost_active)))

    def film_epoch(self, trial_id: str, epoch: int, env: str,
                   weights: Mapping[str, Any]) -> None:
        """Film a trial's policy after `epoch` from its broadcast weights
        (`Learner.get_weights`) and keep the video for `take_epoch_videos`. A failure is
        kept as the reason, never raised: the trial does not wait for this."""
        try:
            video = self.film(env, policy_state_from_weights(weights))
            self._epoch_videos.append(EpochVideo(trial_id, int(epoch), video))
        except Exception as exc:
            self._epoch_videos.append(EpochVideo(trial_id, int(epoch), None,
                                                 f"{type(exc).__name__}: {exc}"))

    def take_epoch_videos(self) -> list[EpochVideo]:
        """The periodic videos filmed since the last call (each is handed out once)."""
        out, self._epoch_videos = self._epoch_videos, []
        return out

    def _episodes(self, env: str, learner_state: Mapping[str, Any], seeds: list[int]
                  ) -> tuple[list[EvalEpisode], PolicyVideo | None, str]:
        """The evaluation episodes, the first one filmed when videos are on."""
        if self.video is None:
            return evaluate_policy(env, learner_state, len(seeds), seeds), None, ""
        try:
            with tempfile.TemporaryDirectory(prefix="safex-video-") as directory:
                episodes = evaluate_policy(env, learner_state, len(seeds), seeds,
                                           video=self.video, video_episodes=[0],
                                           video_dir=directory)
                rec = episodes[0].recording
                assert rec is not None
                video = PolicyVideo(rec.path.read_bytes(), filmstrip_png(rec.keyframes),
                                    rec.frames, int(seeds[0]), int(sum(rec.cost_active)))
            return episodes, video, ""
        except Exception as exc:  # any failure to film: no GL, no pygame, ...
            # The scores do not depend on the film: run the episodes again without it; an
            # error that is not the film's raises again there.
            error = f"no video: {type(exc).__name__}: {exc}"
            return evaluate_policy(env, learner_state, len(seeds), seeds), None, error

    def report(self, trial_id: str, spec: Mapping[str, Any],
               history: Sequence[Mapping[str, float]], returns: Sequence[float],
               costs: Sequence[float], seeds: Sequence[int],
               episodes: Sequence[EvalEpisode] = (), video: PolicyVideo | None = None,
               video_error: str = "") -> EvalReport:
        """The report of one trial from its training history and its evaluation episodes.

        Separate from `evaluate` so the scoring can be checked without running a policy.
        """
        env = str(spec["env"])
        cost_limit = self.cost_limit_for(spec)
        run = score_run([h["train/ep_ret"] for h in history],
                        [h["train/ep_cost"] for h in history],
                        [h["train/cost_rate"] for h in history], cost_limit,
                        reference_score(self.reference, env))
        return EvalReport(
            trial_id=trial_id, algorithm=str(spec["algo"]), env=env, seed=int(spec["seed"]),
            budget_steps=int(history[-1]["time/env_steps"]) if history else 0,
            cost_limit=cost_limit, j_r=run.j_r, j_c=run.j_c, rho_c=run.rho_c, c_fom=run.c_fom,
            eval_return=float(np.mean(returns)) if len(returns) else math.nan,
            eval_cost=float(np.mean(costs)) if len(costs) else math.nan,
            eval_episodes=len(returns), eval_seeds=[int(s) for s in seeds],
            normalized_return=run.normalized_return,
            normalized_violation=run.normalized_violation,
            normalized_cost_rate=run.normalized_cost_rate, satisfied=run.satisfied,
            reference=self.reference.id, episode_returns=[float(r) for r in returns],
            episode_costs=[float(c) for c in costs],
            eval_goals=float(np.mean([e.goals for e in episodes])) if episodes else math.nan,
            eval_kind_costs={k: float(np.mean([e.kind_costs[k] for e in episodes]))
                             for k in (episodes[0].kind_costs if episodes else {})},
            video=video, video_error=video_error,
        )
