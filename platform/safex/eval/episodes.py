"""Evaluation episodes of a trained policy on held-out layouts.

The paper's J_r and J_c are computed from the last epochs' *training* episodes; these
episodes are a separate, cleaner measurement: the deterministic policy (the Gaussian's
mean) on layouts the agent never trained on. Training envs are seeded from
`SeedSequence([seed, worker_id])` (32-bit draws); evaluation seeds start at 2**32, outside
that range, so they are held out by construction.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch

from safex.core.checkpoint import to_numpy
from safex.core.normalizer import RunningMeanStd
from safex.core.types import EpisodeStats
from safex.envs.vector import SafexVectorEnv
from safex.models import ModelSpec, build_models

EVAL_SEED_BASE = 2**32


def eval_seeds(episodes: int) -> list[int]:
    return [EVAL_SEED_BASE + i for i in range(episodes)]


@torch.no_grad()
def evaluate_policy(env: str, learner_state: Mapping[str, Any], episodes: int,
                    seeds: Sequence[int] | None = None) -> list[EpisodeStats]:
    """Run `episodes` full episodes (one per seed, in parallel) with the deterministic
    policy: the Gaussian's mean, the Categorical's most likely action; recurrent policies
    carry their state, context-conditioned ones get a context drawn per episode."""
    if episodes < 1:
        raise ValueError(f"evaluation needs at least one episode, got {episodes}")
    torch.set_num_threads(1)
    seeds = list(seeds) if seeds is not None else eval_seeds(episodes)
    spec = ModelSpec.from_dict(learner_state["model_spec"])
    envs = SafexVectorEnv(env, len(seeds))
    obs, _ = envs.reset(seed=[int(s) for s in seeds])
    with torch.random.fork_rng(devices=[]):
        actor = build_models(spec).actor
    actor.load_state_dict({k[len("actor."):]: v for k, v in learner_state["models"].items()
                           if k.startswith("actor.")})
    actor.eval()
    normalizer = None
    if learner_state["config"].get("normalize_obs", True):
        normalizer = RunningMeanStd(spec.obs_dim)
        normalizer.load_state_dict(to_numpy(dict(learner_state["obs_stats"])))
    generator = torch.Generator().manual_seed(int(seeds[0]))
    n = len(seeds)
    state = actor.initial_state(n)
    starts = np.ones(n, dtype=bool)
    context = torch.zeros(n, dtype=torch.int64)

    finished: dict[int, EpisodeStats] = {}
    while len(finished) < n:
        x = obs.astype(np.float32)
        if normalizer is not None:
            x = normalizer.normalize(x)
        if spec.num_contexts and starts.any():
            context[torch.from_numpy(starts)] = torch.randint(
                spec.num_contexts, (int(starts.sum()),), generator=generator)
        keep = torch.from_numpy(~starts).float().unsqueeze(-1)
        state = {k: v * keep for k, v in state.items()}
        result = actor.act(torch.from_numpy(x), generator, deterministic=True,
                           context=context if spec.num_contexts else None, state=state)
        state = result.state
        obs, _, term, trunc, info = envs.step(result.action.numpy())
        starts = term | trunc
        if "episode" in info:
            for i in np.flatnonzero(info["_episode"]):
                finished.setdefault(int(i), EpisodeStats(float(info["episode"]["r"][i]),
                                                         float(info["episode"]["c"][i]),
                                                         int(info["episode"]["l"][i])))
    return [finished[i] for i in range(n)]
