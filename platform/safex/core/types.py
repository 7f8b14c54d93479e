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


@dataclass(frozen=True)
class EnvShape:
    """What models need to know of an env's spaces (plain values: crosses Ray, checkpoints).

    ``action_kind`` is ``"box"`` (``action_dim`` real dimensions, actions float32 (…, A)) or
    ``"discrete"`` (``action_dim`` choices, actions int64 (…)).

    ``image_shape`` (H, W, C), when not None: the observation ends with a camera image, its
    last H·W·C entries, channels last (row-major (H, W, C)), values in [0, 1] (the Safety Gym
    vision variants). Observations stay flat vectors everywhere (vector env, trajectories,
    normaliser); only models that want pixels (the "cnn" encoder) reshape that block.
    """

    obs_dim: int
    action_kind: str
    action_dim: int
    image_shape: tuple[int, ...] | None = None
    action_bounds: tuple[tuple[float, ...], tuple[float, ...]] | None = field(
        default=None, compare=False)
    """(low, high) of a Box action space with finite bounds, else None. Only bounded policy
    families (the off-policy actors) read it, through their `ModelSpec`; it is left out of
    `as_dict` and of comparisons, so shapes written before it existed still match."""

    def __post_init__(self) -> None:
        if self.action_kind not in ("box", "discrete"):
            raise ValueError(f"action_kind must be 'box' or 'discrete', got {self.action_kind!r}")
        if self.obs_dim < 1 or self.action_dim < 1:
            raise ValueError(f"obs_dim and action_dim must be positive, got {self}")
        if self.image_shape is not None:
            image = tuple(int(n) for n in self.image_shape)  # a list after JSON
            if len(image) != 3 or min(image) < 1 or int(np.prod(image)) > self.obs_dim:
                raise ValueError(f"image_shape must be (H, W, C) within the {self.obs_dim} "
                                 f"observation entries, got {self.image_shape!r}")
            object.__setattr__(self, "image_shape", image)

    @property
    def discrete(self) -> bool:
        return self.action_kind == "discrete"

    def as_dict(self) -> dict[str, Any]:
        """Plain values; without an image, the dict written before `image_shape` existed."""
        values = asdict(self)
        del values["action_bounds"]
        if self.image_shape is None:
            del values["image_shape"]
        return values


@dataclass
class Trajectory:
    """One worker's chunk of experience, time-major: arrays are (T, N, ...).

    T steps of N parallel envs. `obs[t]` is the raw observation the action `actions[t]` was
    taken in (float32 (T, N, A) for Box actions, int64 (T, N) for Discrete). Every row
    where an episode ended (terminated or truncated) has its last observation in
    `final_obs` (rows listed by `final_index`, flat index t * N + n), so the learner can
    bootstrap a time-limit truncation from V(final_obs) and models of the dynamics see
    s' for every row. `terminated` rows get no bootstrap; a physics instability is
    recorded as terminated (an exception is not a time limit). `last_obs` (N, D) is the
    observation after the last row, for bootstrapping unfinished episodes.
    `episode_start[t]` marks rows whose observation is the first of an episode.

    `policy_data` holds what the policy family needs to recompute log-probabilities:
    ``context`` (T, N) int64 for context-conditioned policies, the recurrent state before
    each row (``state_h``/``state_c``, (T, N, H)) for recurrent ones; empty otherwise.
    Values are not here: the learner computes them once per batch with its critics.
    `sample_s` is the worker's own sampling wall time.
    """

    obs: np.ndarray
    actions: np.ndarray
    logp: np.ndarray
    rewards: np.ndarray
    costs: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    final_obs: np.ndarray
    final_index: np.ndarray
    last_obs: np.ndarray
    episode_start: np.ndarray
    episodes: list[EpisodeStats] = field(default_factory=list)
    policy_data: dict[str, np.ndarray] = field(default_factory=dict)
    worker_id: int = 0
    chunk_index: int = 0
    policy_version: int = 0
    sample_s: float = 0.0

    @property
    def num_steps(self) -> int:
        return int(self.rewards.size)

    @property
    def sort_key(self) -> tuple[int, int]:
        """Learners order chunks by this, so arrival order never changes the numerics."""
        return (self.worker_id, self.chunk_index)

    def truncation_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """(positions in final_obs, flat row indices) of the time-limit truncations."""
        rows, cols = np.divmod(self.final_index, self.rewards.shape[1])
        keep = np.flatnonzero(self.truncated[rows, cols]) if self.final_index.size else \
            np.zeros(0, dtype=np.int64)
        return keep, self.final_index[keep]

    def next_obs(self) -> np.ndarray:
        """s' of every row (T, N, D): the next row's obs, `final_obs` where an episode
        ended, `last_obs` after the last row."""
        nxt = np.empty_like(self.obs)
        nxt[:-1] = self.obs[1:]
        nxt[-1] = self.last_obs
        if self.final_index.size:
            rows, cols = np.divmod(self.final_index, self.rewards.shape[1])
            nxt[rows, cols] = self.final_obs
        return nxt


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
