"""`ReplayBuffer`: the off-policy learner's memory of transitions, a fixed-size ring.

Sized in transitions; storage is preallocated numpy (float32 observations and actions, so
its size is known before training starts and `check_fits` can refuse a buffer the machine
cannot hold). A transition is (s, a, r, c, s', done), where `done` is 1 only when the
episode *terminated*: a time-limit truncation keeps done = 0 and s' = the observation it
stopped in, so the targets bootstrap through it (the episode could have gone on).
Minibatches are drawn with the caller's torch generator, so a seeded learner draws the same
rows every run; the state (arrays up to the fill, cursor) is plain arrays for checkpoints.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import torch

__all__ = ["ReplayBuffer", "ReplayBufferTooLarge", "available_memory_bytes",
           "replay_bytes"]

_FIELDS = ("obs", "actions", "rewards", "costs", "next_obs", "done")


class ReplayBufferTooLarge(MemoryError):
    """The configured buffer would not fit in this machine's available memory."""


def replay_bytes(capacity: int, obs_dim: int, action_dim: int) -> int:
    """Bytes of a buffer's arrays: two observations, the action and r, c, done per row."""
    return int(capacity) * 4 * (2 * int(obs_dim) + int(action_dim) + 3)


def available_memory_bytes() -> int | None:
    """MemAvailable of /proc/meminfo (None where there is none: the check is skipped)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


class ReplayBuffer:
    """Ring buffer of `capacity` transitions; the oldest are overwritten once full."""

    def __init__(self, capacity: int, obs_dim: int, action_dim: int) -> None:
        if capacity < 1:
            raise ValueError(f"replay capacity must be >= 1, got {capacity}")
        self.capacity, self.obs_dim, self.action_dim = int(capacity), int(obs_dim), int(action_dim)
        self.obs = np.zeros((capacity, obs_dim), np.float32)
        self.actions = np.zeros((capacity, action_dim), np.float32)
        self.rewards = np.zeros(capacity, np.float32)
        self.costs = np.zeros(capacity, np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), np.float32)
        self.done = np.zeros(capacity, np.float32)
        self.size = 0
        self.cursor = 0

    @staticmethod
    def check_fits(capacity: int, obs_dim: int, action_dim: int, fraction: float = 0.8) -> int:
        """The buffer's bytes; ReplayBufferTooLarge if above `fraction` of free memory."""
        need = replay_bytes(capacity, obs_dim, action_dim)
        free = available_memory_bytes()
        if free is not None and need > fraction * free:
            raise ReplayBufferTooLarge(
                f"replay_size {capacity:,} transitions of a {obs_dim}-dim observation and "
                f"{action_dim}-dim action needs {need / 2**30:.2f} GiB, more than "
                f"{fraction:.0%} of the {free / 2**30:.2f} GiB available here; lower "
                "replay_size")
        return need

    @property
    def nbytes(self) -> int:
        return sum(getattr(self, name).nbytes for name in _FIELDS)

    def __len__(self) -> int:
        return self.size

    def add(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray,
            costs: np.ndarray, next_obs: np.ndarray, done: np.ndarray) -> None:
        """Append rows (B, ...) in order, wrapping around the end."""
        n = len(rewards)
        if n > self.capacity:  # only the newest `capacity` rows would survive
            keep = slice(n - self.capacity, n)
            obs, actions, rewards = obs[keep], actions[keep], rewards[keep]
            costs, next_obs, done = costs[keep], next_obs[keep], done[keep]
            n = self.capacity
        rows = (self.cursor + np.arange(n)) % self.capacity
        self.obs[rows] = obs
        self.actions[rows] = np.asarray(actions, np.float32).reshape(n, self.action_dim)
        self.rewards[rows] = rewards
        self.costs[rows] = costs
        self.next_obs[rows] = next_obs
        self.done[rows] = done
        self.cursor = int((self.cursor + n) % self.capacity)
        self.size = min(self.capacity, self.size + n)

    def sample(self, batch_size: int, generator: torch.Generator,
               device: torch.device | str = "cpu") -> dict[str, torch.Tensor]:
        """`batch_size` rows drawn uniformly with replacement, as float32 tensors."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        idx = torch.randint(self.size, (batch_size,), generator=generator).numpy()
        return {name: torch.from_numpy(getattr(self, name)[idx]).to(device) for name in _FIELDS}

    def state_dict(self) -> dict[str, Any]:
        """The filled rows and the cursor (arrays: `safex.core.checkpoint` stores them)."""
        rows = {name: getattr(self, name)[: self.size].copy() for name in _FIELDS}
        return {"capacity": self.capacity, "size": self.size, "cursor": self.cursor, **rows}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        if int(state["capacity"]) != self.capacity:
            raise ValueError(f"checkpoint's replay buffer holds {state['capacity']} "
                             f"transitions, this one {self.capacity}")
        self.size, self.cursor = int(state["size"]), int(state["cursor"])
        for name in _FIELDS:
            getattr(self, name)[: self.size] = np.asarray(state[name])
