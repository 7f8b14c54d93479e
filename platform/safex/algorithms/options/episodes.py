"""Complete episodes cut from time-major worker chunks, and VALOR's decoder input.

Option discovery scores whole trajectories, so every episode must lie inside one chunk
column: the trainer checks that the rows per env of a chunk are a multiple of the episode
length. An episode's states are its T observations plus the final one (from `final_obs`),
so s_0 … s_T.

VALOR's decoder sees N = 11 equally spaced states and the N − 1 differences between
consecutive ones (thesis §4.8.2). The spacing for T not a multiple of 10 is unconfirmed;
we take s_{⌊i·T/10 + ½⌋}, i = 0 … 10 (for T = 65: 0, 7, 13, 20, 26, 33, 39, 46, 52, 59, 65).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from safex.core.types import Trajectory

__all__ = ["Episode", "complete_episodes", "spaced_indices", "valor_deltas"]


@dataclass(frozen=True)
class Episode:
    """One finished episode of a chunk: env column, rows [start, stop), its context and
    states s_0 … s_T (T + 1, D)."""

    column: int
    start: int
    stop: int
    context: int
    states: np.ndarray


def complete_episodes(chunk: Trajectory) -> list[Episode]:
    """Every episode that starts and ends inside the chunk, column by column."""
    horizon, n = chunk.rewards.shape
    done = chunk.terminated | chunk.truncated
    contexts = chunk.policy_data.get("context")
    final = {int(i): k for k, i in enumerate(chunk.final_index)}
    episodes = []
    for col in range(n):
        start = None
        for t in range(horizon):
            if chunk.episode_start[t, col]:
                start = t
            if done[t, col] and start is not None:
                last = chunk.final_obs[final[t * n + col]]
                states = np.concatenate([chunk.obs[start:t + 1, col], last[None]])
                context = int(contexts[start, col]) if contexts is not None else 0
                episodes.append(Episode(col, start, t + 1, context, states))
                start = None
    return episodes


def spaced_indices(length: int, points: int = 11) -> np.ndarray:
    """⌊i·T/(N−1) + ½⌋ for i = 0 … N−1: N indices into s_0 … s_T, both ends included."""
    i = np.arange(points)
    return np.floor(i * length / (points - 1) + 0.5).astype(np.int64)


def valor_deltas(states: np.ndarray, points: int = 11) -> np.ndarray:
    """The N − 1 differences between consecutive spaced states (N − 1, D)."""
    picked = states[spaced_indices(len(states) - 1, points)]
    return np.diff(picked, axis=0)
