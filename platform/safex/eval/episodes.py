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
from safex.models import ModelShape, build_models

EVAL_SEED_BASE = 2**32


def eval_seeds(episodes: int) -> list[int]:
    return [EVAL_SEED_BASE + i for i in range(episodes)]


@torch.no_grad()
def evaluate_policy(env: str, learner_state: Mapping[str, Any], episodes: int,
                    seeds: Sequence[int] | None = None) -> list[EpisodeStats]:
    """Run `episodes` full episodes (one per seed, in parallel) with the mean action."""
    if episodes < 1:
        raise ValueError(f"evaluation needs at least one episode, got {episodes}")
    torch.set_num_threads(1)
    seeds = list(seeds) if seeds is not None else eval_seeds(episodes)
    config = learner_state["config"]
    envs = SafexVectorEnv(env, len(seeds))
    obs, _ = envs.reset(seed=[int(s) for s in seeds])
    obs_dim = int(learner_state["obs_dim"])
    models = build_models(obs_dim, int(learner_state["act_dim"]),
                          ModelShape(tuple(config["hidden_sizes"]), str(config["activation"])))
    models.load_state_dict(learner_state["models"])
    models.eval()
    stats = RunningMeanStd(obs_dim)
    stats.load_state_dict(to_numpy(dict(learner_state["obs_stats"])))
    normalize = config.get("normalize_obs", True)

    finished: dict[int, EpisodeStats] = {}
    while len(finished) < len(seeds):
        x = stats.normalize(obs.astype(np.float32)) if normalize else obs.astype(np.float32)
        action = models.actor(torch.from_numpy(x)).numpy()
        obs, _, _, _, info = envs.step(action)
        if "episode" in info:
            for i in np.flatnonzero(info["_episode"]):
                finished.setdefault(int(i), EpisodeStats(float(info["episode"]["r"][i]),
                                                         float(info["episode"]["c"][i]),
                                                         int(info["episode"]["l"][i])))
    return [finished[i] for i in range(len(seeds))]
