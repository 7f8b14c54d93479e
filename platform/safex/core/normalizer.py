"""Running mean/variance normaliser (observation normalisation, Table 8.1: "True").

Statistics are *exact* (count starts at 0, no pseudo-count prior), so that statistics
gathered by several rollout workers can be combined with the parallel-variance formula
(Chan, Golub & LeVeque) and give the same mean/var/count as one process that saw all the
data. ``epsilon`` therefore only guards the division in :meth:`normalize`.

Distributed pattern: each worker accumulates its *own* samples in a fresh
``RunningMeanStd`` while acting with a frozen copy of the learner's statistics
(:meth:`RunningMeanStd.frozen`); the learner merges the worker statistics and broadcasts
a new frozen copy. Merging a worker that started from a copy of the global statistics
would count that data twice.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["RunningMeanStd"]


class RunningMeanStd:
    """Exact running mean and (population) variance over the leading batch axis."""

    def __init__(
        self, shape: int | tuple[int, ...] = (), epsilon: float = 1e-4, clip: float = 10.0
    ) -> None:
        self.shape: tuple[int, ...] = (shape,) if isinstance(shape, int) else tuple(shape)
        if epsilon <= 0.0 or clip <= 0.0:
            raise ValueError("epsilon and clip must be positive")
        self.epsilon = float(epsilon)
        self.clip = float(clip)
        self.mean: NDArray[np.float64] = np.zeros(self.shape, dtype=np.float64)
        # var = 1 before any data so normalize() starts as (almost) the identity.
        self.var: NDArray[np.float64] = np.ones(self.shape, dtype=np.float64)
        self.count: float = 0.0
        # Set only on frozen copies (see `frozen`): their std, computed once.
        self._frozen_std: NDArray[np.float64] | None = None

    # -- accumulation -------------------------------------------------------------------
    def update(self, batch: ArrayLike) -> None:
        """Fold a batch of shape ``(B, *shape)`` (or a single sample ``shape``) in."""
        self._check_mutable()
        x = np.asarray(batch, dtype=np.float64)
        if x.shape == self.shape:
            x = x[None]
        if x.shape[1:] != self.shape:
            raise ValueError(f"batch shape {x.shape} does not end in {self.shape}")
        if x.shape[0] == 0:
            return
        self._combine(x.mean(axis=0), x.var(axis=0), float(x.shape[0]))

    def merge(self, other: RunningMeanStd | Mapping[str, Any]) -> None:
        """Fold in statistics of *disjoint* data (another instance or its ``state_dict``)."""
        self._check_mutable()
        stats = other.state_dict() if isinstance(other, RunningMeanStd) else other
        mean = np.asarray(stats["mean"], dtype=np.float64)
        var = np.asarray(stats["var"], dtype=np.float64)
        if mean.shape != self.shape or var.shape != self.shape:
            raise ValueError(f"statistics of shape {mean.shape} cannot merge into {self.shape}")
        count = float(stats["count"])
        if count > 0.0:
            self._combine(mean, var, count)

    def _combine(self, b_mean: NDArray, b_var: NDArray, b_count: float) -> None:
        # Chan et al.: M2 = M2_a + M2_b + δ²·n_a·n_b/n with M2 = var·count.
        n_a, n = self.count, self.count + b_count
        delta = b_mean - self.mean
        new_mean = self.mean + delta * (b_count / n)
        m2 = self.var * n_a + b_var * b_count + delta**2 * (n_a * b_count / n)
        # asarray keeps 0-d statistics as arrays (numpy arithmetic returns scalars there).
        self.mean = np.asarray(new_mean, dtype=np.float64)
        self.var = np.asarray(m2 / n, dtype=np.float64)
        self.count = n

    # -- use ----------------------------------------------------------------------------
    @property
    def std(self) -> NDArray[np.float64]:
        return np.sqrt(self.var + self.epsilon)

    def normalize(self, x: ArrayLike) -> NDArray[np.floating]:
        """(x − mean)/sqrt(var + ε), clipped to ±clip; keeps float32 inputs float32."""
        arr = np.asarray(x)
        # A frozen copy acts once per env step: its std is computed once, in `frozen`.
        std = self._frozen_std if self._frozen_std is not None else self.std
        out = np.asarray(arr - self.mean)  # a writable array even for 0-d statistics
        out /= std
        np.clip(out, -self.clip, self.clip, out=out)
        dtype = arr.dtype if np.issubdtype(arr.dtype, np.floating) else np.float64
        return out.astype(dtype, copy=False)

    __call__ = normalize

    def frozen(self) -> RunningMeanStd:
        """Independent read-only copy for inference workers (update/merge/load raise)."""
        twin = copy.deepcopy(self)
        twin._frozen_std = twin.std
        twin._frozen_std.setflags(write=False)
        twin.mean.setflags(write=False)
        twin.var.setflags(write=False)
        return twin

    @property
    def is_frozen(self) -> bool:
        return self._frozen_std is not None

    # -- persistence --------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Plain numpy/float values (picklable, checkpoint- and Ray-friendly)."""
        return {
            "mean": self.mean.copy(),
            "var": self.var.copy(),
            "count": float(self.count),
            "epsilon": self.epsilon,
            "clip": self.clip,
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self._check_mutable()
        mean = np.array(state["mean"], dtype=np.float64)
        var = np.array(state["var"], dtype=np.float64)
        if mean.shape != self.shape or var.shape != self.shape:
            raise ValueError(f"state of shape {mean.shape} does not match {self.shape}")
        self.mean, self.var, self.count = mean, var, float(state["count"])
        self.epsilon = float(state.get("epsilon", self.epsilon))
        self.clip = float(state.get("clip", self.clip))

    def _check_mutable(self) -> None:
        if self.is_frozen:
            raise RuntimeError("this RunningMeanStd is a frozen copy; update the learner's one")

    def __repr__(self) -> str:
        return f"RunningMeanStd(shape={self.shape}, count={self.count:g}, frozen={self.is_frozen})"
