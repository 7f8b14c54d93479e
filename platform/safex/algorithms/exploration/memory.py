"""The dynamics model's replay memory: a FIFO ring of steps (thesis §3.7.4, spec §4.4).

Each slot holds one step's observation, action and a terminal flag. A transition starts at
every non-terminal slot: (s_i, a_i, s_{i+1}). Chunks arrive time-major (T, N); each env's
column is stored in order and its last row, and every row where an episode ended, are
flagged terminal (the next slot belongs to another episode or another column), as the
chapter's code flags the last step of each path. Sampling draws uniformly among the slots
where a transition starts, never the newest slot.

The memory is bounded in bytes (`max_bytes`: larger capacities are refused up front) and
lives in RAM up to `ram_bytes`; a bigger one is backed by `numpy.memmap` files in
`directory` (a temporary one by default), so a 5,000,000-step memory need not fit in RAM.
"""

from __future__ import annotations

import pathlib
import tempfile
from collections.abc import Mapping
from typing import Any

import numpy as np

from safex.core.types import Trajectory

__all__ = ["ReplayMemory"]


class ReplayMemory:
    """Capacity-bounded FIFO of (obs, action, terminal) steps."""

    def __init__(self, capacity: int, obs_dim: int, action_shape: tuple[int, ...],
                 action_dtype: np.dtype, max_bytes: int, ram_bytes: int,
                 directory: str | None = None) -> None:
        self.capacity, self.obs_dim = int(capacity), int(obs_dim)
        self.action_shape, self.action_dtype = tuple(action_shape), np.dtype(action_dtype)
        row = 4 * obs_dim + self.action_dtype.itemsize * int(np.prod(action_shape)) + 1
        self.nbytes = row * self.capacity
        if self.capacity < 2:
            raise ValueError(f"replay memory capacity must be >= 2 steps, got {capacity}")
        if self.nbytes > max_bytes:
            raise ValueError(f"replay memory of {self.capacity:,} steps needs "
                             f"{self.nbytes:,} bytes, above memory_max_bytes={max_bytes:,}")
        self.on_disk = self.nbytes > ram_bytes
        self.directory = None
        if self.on_disk:
            self.directory = pathlib.Path(directory or tempfile.mkdtemp(prefix="safex-replay-"))
            self.directory.mkdir(parents=True, exist_ok=True)
        self.obs = self._array("obs", (self.capacity, obs_dim), np.float32)
        self.actions = self._array("actions", (self.capacity, *self.action_shape),
                                   self.action_dtype)
        self.terminal = self._array("terminal", (self.capacity,), np.bool_)
        self.size = 0
        self.head = 0  # next slot to write

    def _array(self, name: str, shape: tuple[int, ...], dtype: Any) -> np.ndarray:
        if self.directory is None:
            return np.zeros(shape, dtype=dtype)
        return np.memmap(self.directory / f"{name}.bin", dtype=dtype, mode="w+", shape=shape)

    def add_chunk(self, chunk: Trajectory) -> None:
        """Every step of a chunk, env column by env column."""
        horizon, n = chunk.rewards.shape
        done = chunk.terminated | chunk.truncated
        actions = chunk.actions.reshape(horizon, n, *self.action_shape)
        for env in range(n):
            terminal = done[:, env].copy()
            terminal[-1] = True
            self._write(chunk.obs[:, env], actions[:, env], terminal)

    def _write(self, obs: np.ndarray, actions: np.ndarray, terminal: np.ndarray) -> None:
        count = len(obs)
        if count > self.capacity:  # only the newest `capacity` steps can stay
            obs, actions, terminal = obs[-self.capacity:], actions[-self.capacity:], \
                terminal[-self.capacity:]
            count = self.capacity
        slots = (self.head + np.arange(count)) % self.capacity
        self.obs[slots] = obs
        self.actions[slots] = actions
        self.terminal[slots] = terminal
        self.head = int((self.head + count) % self.capacity)
        self.size = min(self.capacity, self.size + count)

    def _starts(self) -> np.ndarray:
        """Slots where a transition starts: filled, not terminal, not the newest."""
        newest = (self.head - 1) % self.capacity
        filled = np.arange(self.size) if self.size < self.capacity else np.arange(self.capacity)
        ok = ~np.asarray(self.terminal[filled]) & (filled != newest)
        return filled[ok]

    def sample(self, count: int, rng: np.random.Generator
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`count` transitions (s, a, s′) drawn uniformly (all of them when fewer exist)."""
        starts = self._starts()
        if starts.size == 0:
            raise ValueError("the replay memory holds no complete transition yet")
        picked = starts if starts.size <= count else \
            np.sort(rng.choice(starts, size=count, replace=False))
        nxt = (picked + 1) % self.capacity
        return (np.asarray(self.obs[picked]), np.asarray(self.actions[picked]),
                np.asarray(self.obs[nxt]))

    def state_dict(self) -> dict[str, Any]:
        """Filled slots (in slot order) and the counters: a resume samples the same data."""
        keep = slice(0, self.size)
        return {"obs": np.asarray(self.obs[keep]).copy(),
                "actions": np.asarray(self.actions[keep]).copy(),
                "terminal": np.asarray(self.terminal[keep]).copy(),
                "size": self.size, "head": self.head}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        size = int(state["size"])
        self.obs[:size] = np.asarray(state["obs"])
        self.actions[:size] = np.asarray(state["actions"])
        self.terminal[:size] = np.asarray(state["terminal"])
        self.size, self.head = size, int(state["head"])
