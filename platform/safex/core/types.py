"""Data contracts between rollout workers, the learner and the driver.

Plain numpy arrays and floats only, so they cross Ray's object store without pickling
code and can be checkpointed without executing anything.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class EpisodeStats:
    """Raw (unnormalised, unscaled) totals of one finished episode."""

    ret: float
    cost: float
    length: int


@dataclass
class Trajectory:
    """One worker's chunk of experience, time-major: arrays are (T, N, ...).

    T steps of N parallel envs. `obs[t]` is the raw observation the action `actions[t]` was
    taken in. An episode that ended by time limit at row t has `truncated[t]` and its last
    observation in `final_obs` (rows listed by `final_index`, flat index t * N + n), so the
    learner can bootstrap from V(final_obs). `terminated` rows get no bootstrap; a physics
    instability is recorded as terminated (an exception is not a time limit). `last_obs`
    (N, D) is the observation after the last row, for bootstrapping unfinished episodes.
    `values_r` / `values_c` are the sampling policy's critic values, for diagnostics; the
    learner recomputes values with its current critics.
    """

    obs: np.ndarray
    actions: np.ndarray
    logp: np.ndarray
    rewards: np.ndarray
    costs: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    values_r: np.ndarray
    values_c: np.ndarray
    final_obs: np.ndarray
    final_index: np.ndarray
    last_obs: np.ndarray
    episodes: list[EpisodeStats] = field(default_factory=list)
    worker_id: int = 0
    chunk_index: int = 0
    policy_version: int = 0

    @property
    def num_steps(self) -> int:
        return int(self.rewards.size)

    @property
    def sort_key(self) -> tuple[int, int]:
        """Learners order chunks by this, so arrival order never changes the numerics."""
        return (self.worker_id, self.chunk_index)


@dataclass(frozen=True)
class UpdateStats:
    """What one learner update did; the driver logs it, nothing reads it back as input.

    `mean_ep_cost` is the J_C that was fed to the multiplier (or CPO's constraint) in this
    update, computed from the trajectories of this batch.
    """

    epoch: int
    loss_pi: float
    loss_v_r: float
    loss_v_c: float
    kl: float
    entropy: float
    clip_frac: float
    explained_var_r: float
    explained_var_c: float
    lagrange: float
    mean_ep_cost: float
    extras: dict[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)
