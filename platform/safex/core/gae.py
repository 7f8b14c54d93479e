"""Generalized Advantage Estimation (GAE-λ) for time-major vectorised rollouts.

One function serves both the reward and the cost channel: constrained algorithms
(PPO-/TRPO-Lagrangian, CPO, PID-Lagrangian) need A_r and A_c from separate critics, and
often with different λ (the CPO experiments use λ_C^GAE ≠ λ^GAE, thesis §6.11.2), so the
channel is just "which rewards/values you pass".

Bootstrap contract
------------------
Rollouts are stored time-major, shape ``(T, N, ...)``: T steps of N parallel envs that
auto-reset. Row ``t`` holds the transition (obs_t, a_t, r_t, obs_{t+1}). The value of the
*next* observation is normally ``values[t + 1]``, but that row belongs to a different
episode (or does not exist) in three situations:

* ``terminated[t]``: obs_{t+1} is a true terminal state, its value is 0 by definition.
* ``truncated[t]`` (time limit, not terminal): the episode could have gone on, so the next
  value is V(final_obs_t) and the caller must pass it in ``bootstrap_values[t]``.
* ``t == T - 1`` and the step is not an episode end: the rollout stopped mid-episode; the
  caller must pass V(obs after the last step) in ``bootstrap_values[T - 1]``.

``bootstrap_values`` is read **only** on truncation rows and on a non-terminated final
row; every other entry is ignored (it may be 0 or even NaN). If a step is both terminated
and truncated (gymnasium allows it), termination wins: the true terminal has value 0.
After any episode end the recursion restarts, so nothing leaks across episodes.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["discounted_gae"]


def discounted_gae(
    rewards: ArrayLike,
    values: ArrayLike,
    bootstrap_values: ArrayLike,
    terminated: ArrayLike,
    truncated: ArrayLike,
    gamma: float,
    lam: float,
) -> tuple[NDArray[np.floating], NDArray[np.floating]]:
    """GAE-λ advantages and λ-returns for a ``(T, N, ...)`` rollout.

    δ_t = r_t + γ·V_next(t) − V(obs_t), A_t = δ_t + γλ·(1 − done_t)·A_{t+1}, A_T = 0,
    where V_next(t) follows the bootstrap contract of the module docstring and
    done_t = terminated_t ∨ truncated_t. Returns ``(advantages, returns)`` with
    ``returns = advantages + values`` (the critic target).

    Computed in float64 (long horizons with γ≈1 accumulate rounding) and returned in the
    floating dtype of the inputs.
    """
    if not (0.0 <= gamma <= 1.0 and 0.0 <= lam <= 1.0):
        raise ValueError(f"gamma and lam must lie in [0, 1], got {gamma=}, {lam=}")
    r = np.asarray(rewards)
    v = np.asarray(values)
    bv = np.asarray(bootstrap_values)
    term = np.asarray(terminated, dtype=bool)
    trunc = np.asarray(truncated, dtype=bool)
    shapes = {a.shape for a in (r, v, bv, term, trunc)}
    if len(shapes) != 1:
        raise ValueError(f"all inputs must share one (T, N, ...) shape, got {sorted(shapes)}")
    if r.ndim == 0 or r.shape[0] == 0:
        raise ValueError("inputs need a non-empty leading time axis")
    out_dtype = np.result_type(r.dtype, v.dtype, bv.dtype, np.float32)

    r64 = r.astype(np.float64)
    v64 = v.astype(np.float64)
    bv64 = bv.astype(np.float64)
    T = r64.shape[0]

    # Next-state value per row: V(obs_{t+1}) by default, bootstrap on truncation and on the
    # final row, 0 on termination. np.where never propagates NaNs from unused entries.
    next_v = np.empty_like(v64)
    next_v[:-1] = v64[1:]
    next_v[-1] = bv64[-1]
    next_v = np.where(trunc, bv64, next_v)
    next_v = np.where(term, 0.0, next_v)

    deltas = r64 + gamma * next_v - v64
    carry = (~(term | trunc)).astype(np.float64) * (gamma * lam)

    adv = np.empty_like(v64)
    last = np.zeros_like(v64[0])
    for t in range(T - 1, -1, -1):
        last = deltas[t] + carry[t] * last
        adv[t] = last
    ret = adv + v64
    return adv.astype(out_dtype, copy=False), ret.astype(out_dtype, copy=False)
