"""Evaluation episodes of a trained policy on held-out layouts: the one implementation that
the evaluation service and `safex eval` share.

The paper's J_r and J_c are computed from the last epochs' *training* episodes; these
episodes are a separate, cleaner measurement: by default the deterministic policy (the
Gaussian's mean) on layouts the agent never trained on. Training envs are seeded from
`SeedSequence([seed, worker_id])` (32-bit draws); evaluation seeds start at 2**32, outside
that range, so they are held out by construction.

Besides return, cost and length, each episode records its goals reached and the steps
each constrained element was violated (`cost_<kind>` summed), and chosen episodes can be
filmed (`video=`): frames stream through `safex.eval.video.EpisodeRecorder` into MP4s.

Context-conditioned policies (option discovery, `num_contexts`) get one context per
episode, fixed for the whole episode: the caller's (`contexts=`), or else episode i gets
context i mod K, where K is the number of contexts the policy was trained on (with the
option curriculum, the run's current K, not K_max: contexts beyond it never trained).
Cycling rather than sampling makes the evaluation stratified: every context is scored
equally often, and the same context for the same episode index across runs.
"""

from __future__ import annotations

import pathlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from safex.algorithms import registry
from safex.algorithms.config_budget import policy_env_transform
from safex.algorithms.options.config import OptionConfig
from safex.core.checkpoint import to_numpy
from safex.core.normalizer import RunningMeanStd
from safex.core.types import EpisodeStats
from safex.envs.factory import env_family, resolve_env_id
from safex.envs.vector import SafexVectorEnv
from safex.eval.video import EpisodeRecorder, Recording, VideoSettings
from safex.models import ModelSpec, build_models

EVAL_SEED_BASE = 2**32
EVAL_PARALLEL = 64  # safex envs stepped at once by an evaluation
EXTERNAL_EVAL_PARALLEL = 16  # bridged ones: each a child interpreter (~300 MB for the original)


def eval_seeds(episodes: int, start: int = EVAL_SEED_BASE) -> list[int]:
    return [start + i for i in range(episodes)]


@dataclass(frozen=True)
class EvalEpisode(EpisodeStats):
    """One evaluation episode: totals, goals, per-element violation steps, its video."""

    seed: int = 0
    goals: int = 0
    kind_costs: dict[str, float] = field(default_factory=dict)
    """`cost_<kind>` summed over the episode: steps in which that element was violated."""

    recording: Recording | None = field(default=None, compare=False, repr=False)

    context: int | None = None
    """The context the episode was conditioned on (None: the policy takes none)."""


EnvWrapper = Callable[[int, gym.Env], gym.Env]
"""`(episode index, env) -> env`: wraps the env copy that runs that evaluation episode, to
observe what the vector env does not pass on (the robot's position before an autoreset)."""


def is_option_discovery(algo: str) -> bool:
    """Whether `algo` is a registered option-discovery algorithm (VALOR, VIC, DIAYN, or a
    family built on their config): its policy's contexts are the options it discovered."""
    try:
        return issubclass(registry.config_class(algo), OptionConfig)
    except (LookupError, ImportError):  # unregistered (a plugin not loaded here)
        return False


def trained_contexts(policy_state: Mapping[str, Any]) -> int:
    """How many contexts the policy was trained on: 0 for a policy without contexts, the
    curriculum's current K for an option-discovery run (its algorithm state's `k`, or the
    `rollout` spec of broadcast weights), else the model's `num_contexts`."""
    k_max = int(policy_state["model_spec"].get("num_contexts", 0) or 0)
    if not k_max:
        return 0
    rollout = policy_state.get("rollout") or {}
    if "num_contexts" in rollout:
        return max(1, min(int(rollout["num_contexts"]), k_max))
    algorithm = policy_state.get("algorithm") or {}
    if is_option_discovery(str(policy_state.get("algo", ""))) and "k" in algorithm:
        return max(1, min(int(algorithm["k"]), k_max))
    return k_max


def check_contexts(policy_state: Mapping[str, Any], contexts: Sequence[int]) -> None:
    """Refuse (ValueError) contexts the policy cannot be given or was never trained on."""
    k = trained_contexts(policy_state)
    policy = f"the {policy_state['algo']} policy" if policy_state.get("algo") else "the policy"
    if not k:
        raise ValueError(f"{policy} is not context-conditioned (num_contexts = 0): it takes "
                         "no context")
    bad = sorted({int(c) for c in contexts if not 0 <= int(c) < k})
    if bad:
        k_max = int(policy_state["model_spec"]["num_contexts"])
        grown = (f" (the curriculum's current K; K_max is {k_max})" if k < k_max else "")
        raise ValueError(f"context {', '.join(map(str, bad))} is out of range: {policy} was "
                         f"trained on K = {k} contexts{grown}, so a context must be in "
                         f"[0, {k})")


def policy_state_from_weights(weights: Mapping[str, Any]) -> dict[str, Any]:
    """A learner's broadcast weights (`Learner.get_weights`: the actor, observation
    statistics, rollout spec) in the form `evaluate_policy` takes, so the policy of any
    epoch can be evaluated or filmed without a checkpoint."""
    stats = weights.get("obs_stats")
    return {"model_spec": dict(weights["model_spec"]),
            "models": {f"actor.{k}": torch.as_tensor(np.asarray(v))
                       for k, v in weights["actor"].items()},
            "config": {"normalize_obs": stats is not None},
            "obs_stats": dict(stats) if stats is not None else {},
            "rollout": dict(weights.get("rollout") or {})}


def render_kwargs(env: str, video: VideoSettings) -> dict[str, Any]:
    """Constructor arguments that make `env` render RGB frames for `video`."""
    family = env_family(resolve_env_id(env))
    if family in ("safety-gym", "cpo"):  # our MuJoCo envs: cameras track/overhead/vision
        return {"render_mode": "rgb_array", "camera": video.camera, "width": video.width,
                "height": video.height}
    if family in ("gymnasium", "velocity"):  # gymnasium's MuJoCo renderer
        return {"render_mode": "rgb_array"}  # its own size; frames are resized
    raise ValueError(f"{env}: videos need an env that renders in this process; envs bridged "
                     "from another interpreter (original:, external:) do not")


def _fit(frame: Any, video: VideoSettings) -> np.ndarray:
    """A gymnasium env's frame as (height, width, 3) uint8 at the video's size."""
    from PIL import Image

    frame = np.asarray(frame)
    if frame.ndim != 3 or frame.shape[2] < 3:
        raise ValueError(f"render() gave a frame of shape {frame.shape}, not (H, W, 3) RGB")
    frame = np.ascontiguousarray(frame[..., :3], dtype=np.uint8)
    if frame.shape[:2] != (video.height, video.width):
        frame = np.asarray(Image.fromarray(frame).resize((video.width, video.height)))
    return frame


def load_actor(learner_state: Mapping[str, Any]) -> tuple[Any, ModelSpec,
                                                           RunningMeanStd | None]:
    """The actor, its model spec and observation normaliser (None: raw observations)."""
    spec = ModelSpec.from_dict(learner_state["model_spec"])
    with torch.random.fork_rng(devices=[]):
        actor = build_models(spec).actor
    actor.load_state_dict({k[len("actor."):]: v for k, v in learner_state["models"].items()
                           if k.startswith("actor.")})
    actor.eval()
    normalizer = None
    if learner_state["config"].get("normalize_obs", True):
        normalizer = RunningMeanStd(spec.obs_dim)
        normalizer.load_state_dict(to_numpy(dict(learner_state["obs_stats"])))
    return actor, spec, normalizer


class _Film:
    """Recorders of the filmed episodes, fed after every vector step."""

    def __init__(self, envs: SafexVectorEnv, video: VideoSettings, indices: Sequence[int],
                 directory: pathlib.Path, first: int = 0) -> None:
        self.envs, self.video = envs, video
        self.recorders = {i: EpisodeRecorder(directory / f"episode-{first + i}.mp4", video)
                          for i in indices}
        for i, recorder in self.recorders.items():  # the first state, before any step
            recorder.add(_fit(envs.envs[i].render(), video), 0, 0.0, 0.0, False)

    def after_step(self, ret: np.ndarray, cost: np.ndarray, step_cost: np.ndarray,
                   length: np.ndarray, done: np.ndarray) -> None:
        for i, recorder in self.recorders.items():
            if recorder.closed:
                continue
            if done[i]:  # the env already shows the next episode (same-step autoreset)
                recorder.close()
            elif not recorder.full:
                recorder.add(_fit(self.envs.envs[i].render(), self.video), int(length[i]),
                             float(ret[i]), float(cost[i]), bool(step_cost[i] > 0))

    def abort(self) -> None:
        for recorder in self.recorders.values():
            recorder.abort()

    def recording(self, i: int) -> Recording | None:
        recorder = self.recorders.get(i)
        return recorder.close() if recorder is not None else None


@torch.no_grad()
def evaluate_policy(env: str, learner_state: Mapping[str, Any], episodes: int,
                    seeds: Sequence[int] | None = None, *, deterministic: bool = True,
                    video: VideoSettings | None = None, video_episodes: Sequence[int] = (0,),
                    video_dir: str | pathlib.Path | None = None,
                    contexts: Sequence[int] | None = None,
                    env_wrapper: EnvWrapper | None = None,
                    max_parallel: int | None = None) -> list[EvalEpisode]:
    """Run `episodes` full episodes (one per seed, in parallel) of the policy.

    `deterministic` (the default) takes the Gaussian's mean, the Categorical's most likely
    action; otherwise actions are sampled from a generator seeded by the first seed, so a
    stochastic evaluation is reproducible too. Recurrent policies carry their state.
    Context-conditioned ones hold one context per episode: `contexts[i]` for episode i, by
    default i mod K (see the module docstring); `contexts` for a policy without contexts,
    or outside the K it trained on, is a ValueError. With `video`, the episodes at
    `video_episodes` (indices into `seeds`) are filmed into `video_dir/episode-I.mp4`.
    `env_wrapper(i, env)` wraps the env copy of episode i before the first reset. A policy
    trained on the Saute MDP acts on the same augmented observations
    (`config_budget.policy_env_transform`); returns and costs are the env's own.
    At most `max_parallel` episodes are stepped at once (default `parallel_limit(env)`):
    every copy is an env in memory, and a bridged one a whole interpreter. Each batch
    samples from its own generator, seeded by its first seed.
    """
    if episodes < 1:
        raise ValueError(f"evaluation needs at least one episode, got {episodes}")
    torch.set_num_threads(1)
    seeds = list(seeds) if seeds is not None else eval_seeds(episodes)
    n = len(seeds)
    k = trained_contexts(learner_state)
    if contexts is not None:
        contexts = [int(c) for c in contexts]
        if len(contexts) != n:
            raise ValueError(f"{len(contexts)} contexts for {n} evaluation episodes: give one "
                             "per episode")
        check_contexts(learner_state, contexts)
    elif k:
        contexts = [i % k for i in range(n)]
    if video is not None:
        bad = [i for i in video_episodes if not 0 <= i < n]
        if bad or not video_episodes:
            raise ValueError(f"video episodes {list(video_episodes)} must be indices in "
                             f"[0, {n - 1}] of the {n} evaluation episodes")
        if video_dir is None:
            raise ValueError("video_dir is required with video")
    limit = parallel_limit(env) if max_parallel is None else int(max_parallel)
    if limit < 1:
        raise ValueError(f"max_parallel must be at least 1, got {max_parallel}")
    actor, spec, normalizer = load_actor(learner_state)
    transform = policy_env_transform(learner_state)  # Saute's z, as in training
    filmed = sorted(set(video_episodes)) if video is not None else []
    done: list[EvalEpisode] = []
    for lo in range(0, n, limit):
        hi = min(n, lo + limit)
        done += _batch(env, actor, spec, normalizer, seeds[lo:hi], lo, deterministic,
                       contexts[lo:hi] if contexts is not None else None, video,
                       [i for i in filmed if lo <= i < hi], video_dir, env_wrapper,
                       transform)
    return done


def parallel_limit(env: str) -> int:
    """How many evaluation episodes of `env` run at once by default."""
    return EXTERNAL_EVAL_PARALLEL if env_family(env) == "external" else EVAL_PARALLEL


def _batch(env: str, actor: Any, spec: ModelSpec, normalizer: RunningMeanStd | None,
           seeds: list[int], first: int, deterministic: bool, contexts: list[int] | None,
           video: VideoSettings | None, filmed: list[int],
           video_dir: str | pathlib.Path | None,
           env_wrapper: EnvWrapper | None,
           transform: Mapping[str, Any] | None = None) -> list[EvalEpisode]:
    """Episodes `first`.. of an evaluation, all at once (their indices are global ones)."""
    filming = video is not None and bool(filmed)
    envs = SafexVectorEnv(env, len(seeds),
                          env_kwargs=render_kwargs(env, video) if filming else None,
                          env_transform=transform)
    film = None
    try:
        if env_wrapper is not None:
            envs.envs = [env_wrapper(first + i, e) for i, e in enumerate(envs.envs)]
        obs, _ = envs.reset(seed=[int(s) for s in seeds])
        if filming:
            film = _Film(envs, video, [i - first for i in filmed], pathlib.Path(video_dir),
                         first)
        return _loop(envs, actor, spec, normalizer, seeds, deterministic, obs, film, contexts)
    except BaseException:
        if film is not None:
            film.abort()  # no ffmpeg left running behind a failed evaluation
        raise
    finally:
        envs.close()


def _loop(envs: SafexVectorEnv, actor: Any, spec: ModelSpec,
          normalizer: RunningMeanStd | None, seeds: list[int], deterministic: bool,
          obs: np.ndarray, film: _Film | None,
          contexts: list[int] | None) -> list[EvalEpisode]:
    n = len(seeds)
    generator = torch.Generator().manual_seed(int(seeds[0]))
    state = actor.initial_state(n)
    starts = np.ones(n, dtype=bool)
    # Held for the whole evaluation: each env's one scored episode keeps its context (the
    # episodes an env runs after it, until the others finish, are discarded).
    context = torch.as_tensor(contexts, dtype=torch.int64) if contexts is not None else None
    kind_sums: dict[str, np.ndarray] = {}  # cost_<kind> -> running sums, from the 1st step
    goals = np.zeros(n, dtype=np.int64)
    ret, cost, length = np.zeros(n), np.zeros(n), np.zeros(n, dtype=np.int64)

    finished: dict[int, EvalEpisode] = {}
    while len(finished) < n:
        x = obs.astype(np.float32)
        if normalizer is not None:
            x = normalizer.normalize(x)
        keep = torch.from_numpy(~starts).float().unsqueeze(-1)
        state = {k: v * keep for k, v in state.items()}
        result = actor.act(torch.from_numpy(x), generator, deterministic=deterministic,
                           context=context, state=state)
        state = result.state
        obs, _, term, trunc, info = envs.step(result.action.numpy())
        starts = term | trunc
        ret += info["env_reward"]  # the env's own, under a reward-rewriting transform too
        cost += info["cost"]
        length += 1
        goals += info["goal_met"]
        if not kind_sums:
            kind_sums = {k: np.zeros(n) for k in info if k.startswith("cost_")}
        for k, sums in kind_sums.items():
            sums += info[k]
        if film is not None:
            film.after_step(ret, cost, info["cost"], length, starts)
        for i in np.flatnonzero(starts):
            if int(i) not in finished:
                finished[int(i)] = EvalEpisode(
                    float(info["episode"]["r"][i]), float(info["episode"]["c"][i]),
                    int(info["episode"]["l"][i]), seed=int(seeds[i]), goals=int(goals[i]),
                    kind_costs={k[len("cost_"):]: float(v[i]) for k, v in kind_sums.items()},
                    recording=film.recording(int(i)) if film is not None else None,
                    context=int(contexts[i]) if contexts is not None else None)
        for array in (ret, cost, length, goals, *kind_sums.values()):
            array[starts] = 0
    return [finished[i] for i in range(n)]


def summarize_episodes(episodes: Sequence[EvalEpisode]) -> dict[str, dict[str, float]]:
    """Mean, std (over episodes, ddof 0), min and max of each per-episode quantity.

    J_r, J_c: return and cost per episode; cost_rate: cost per step (its mean is total
    cost over total steps, its spread that of the per-episode rates); goals per episode;
    length; cost_<kind>: steps per episode in which that element was violated.
    """
    if not episodes:
        raise ValueError("no episodes to summarize")
    columns: dict[str, list[float]] = {
        "J_r": [e.ret for e in episodes], "J_c": [e.cost for e in episodes],
        "cost_rate": [e.cost / max(e.length, 1) for e in episodes],
        "goals": [float(e.goals) for e in episodes],
        "length": [float(e.length) for e in episodes],
    }
    for kind in episodes[0].kind_costs:
        columns[f"cost_{kind}"] = [e.kind_costs[kind] for e in episodes]
    out = {}
    for key, values in columns.items():
        v = np.asarray(values, dtype=np.float64)
        out[key] = {"mean": float(v.mean()), "std": float(v.std()), "min": float(v.min()),
                    "max": float(v.max())}
    total_steps = sum(e.length for e in episodes)
    out["cost_rate"]["mean"] = sum(e.cost for e in episodes) / max(total_steps, 1)
    return out
