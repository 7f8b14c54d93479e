"""Lagrange-multiplier control rules for constrained RL (thesis chapter 8).

The thesis recasts constrained RL as a dynamical system (eq. 8.11) whose control input
is the penalty coefficient λ and whose measurement is the episodic cost J_C. The classic
Lagrangian update (eq. 8.12) is then *integral* control, which explains its cost
oscillations and overshoot (Fig. 8.1); adding proportional and derivative terms
(Algorithm 6) damps them. Both rules share the :class:`Multiplier` protocol so the
algorithms (PPO-/TRPO-Lagrangian, PID-Lagrangian) can swap them freely.

The multiplier is updated once per iteration from the mean *undiscounted* episodic cost
of that iteration's batch (thesis §8.6/§8.9), before the policy update (Algorithm 5,
lines 7–9), and the policy then ascends the rescaled objective of
:func:`lagrangian_objective_scale`.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = [
    "THESIS_TABLE_8_1",
    "GradientMultiplier",
    "Multiplier",
    "PIDMultiplier",
    "lagrangian_objective_scale",
    "reward_scale_invariance_beta",
]

#: Controller-related hyperparameters of thesis Table 8.1 (PID experiments). "cost_scale"
#: multiplies the cost *objective* in the policy loss (not J_C fed to the controller);
#: "beta_ema" smooths β̂ of §8.7 when it is used.
THESIS_TABLE_8_1: dict[str, float] = {
    "ema_alpha_p": 0.95,
    "ema_alpha_d": 0.9,
    "d_delay": 15,
    "cost_scale": 0.1,
    "beta_ema": 0.9,
}


@runtime_checkable
class Multiplier(Protocol):
    """A penalty-coefficient controller: λ ≥ 0 driven by the measured episodic cost."""

    @property
    def value(self) -> float:
        """Current λ (≥ 0)."""
        ...

    def update(self, mean_ep_cost: float) -> float:
        """Feed this iteration's mean episodic cost J_C; return the new λ."""
        ...

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, state: Mapping[str, Any]) -> None: ...


def _checked_cost(mean_ep_cost: float) -> float:
    j = float(mean_ep_cost)
    if not math.isfinite(j):
        # e.g. no episode finished in the batch: the caller must skip the update instead.
        raise ValueError(f"mean episodic cost must be finite, got {j}")
    return j


def _check_bounds(init: float, max_value: float | None) -> None:
    if init < 0.0:
        raise ValueError("init must be >= 0")
    if max_value is not None and not 0.0 <= init <= max_value:
        raise ValueError("need 0 <= init <= max_value")


class GradientMultiplier:
    """Classic Lagrangian multiplier — integral control, thesis eq. 8.12.

    λ_{k+1} = min(λ_max, max(0, λ_k + lr·(J_C − d))).

    This is exactly one SGD step of size ``lr`` on the loss λ·(d − J_C) (whose gradient in
    λ is d − J_C) followed by projection onto λ ≥ 0 (and λ ≤ λ_max if given): the
    projected sub-gradient method on the dual. ``lr`` is the integral gain K_I.
    """

    def __init__(
        self, cost_limit: float, lr: float, init: float = 0.0, max_value: float | None = None
    ) -> None:
        if lr < 0.0:
            raise ValueError("lr must be >= 0")
        _check_bounds(init, max_value)
        self.cost_limit = float(cost_limit)
        self.lr = float(lr)
        self.max_value = None if max_value is None else float(max_value)
        self._lam = float(init)

    @property
    def value(self) -> float:
        return self._lam

    def update(self, mean_ep_cost: float) -> float:
        lam = max(0.0, self._lam + self.lr * (_checked_cost(mean_ep_cost) - self.cost_limit))
        if self.max_value is not None:
            lam = min(lam, self.max_value)
        self._lam = lam
        return lam

    def state_dict(self) -> dict[str, Any]:
        return {"lam": self._lam}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self._lam = float(state["lam"])


class PIDMultiplier:
    """PID-controlled Lagrange multiplier — thesis Algorithm 6 with the §8.5.2 smoothing.

    Per update k, with measured cost J_k and limit d (α_p, α_d the EMA coefficients,
    n = ``d_delay``; all states start at 0 as in Algorithm 6 lines 2–3):

    * Δ_k = J_k − d                                          (Alg. 6 line 6)
    * P_k = α_p·P_{k−1} + (1 − α_p)·Δ_k                       (EMA of Δ, §8.5.2)
    * S_k = α_d·S_{k−1} + (1 − α_d)·J_k                       (EMA of J_C, §8.5.2)
    * D_k = (S_k − S_{k−n})₊, S_{k−n} := 0 for k < n          (Alg. 6 line 7, n-step delay)
    * I_k = clip(I_{k−1} + K_I·Δ_k, 0, λ_max)                  (Alg. 6 line 8)
    * λ_k = clip(K_P·P_k + I_k + K_D·D_k, 0, λ_max)            (Alg. 6 line 9)

    The integral is stored pre-multiplied by K_I (I here = K_I·I of Algorithm 6). For a
    constant K_I ≥ 0 that is the same controller, since K_I·(I + Δ)₊ = (K_I·I + K_I·Δ)₊, but
    it lets ``init`` seed λ directly and makes K_P = K_D = 0 reproduce
    :class:`GradientMultiplier` bit for bit (the thesis: "setting K_P = K_D = 0 recovers
    the traditional Lagrangian method"). Clipping I at λ_max is anti-windup: the integral
    never stores more penalty than λ can express. D is projected with (·)₊ so it "acts
    against increases in cost but does not impede decreases": it can only raise λ.

    α = 0 disables smoothing and d_delay = 1 gives the literal one-step difference, so
    ``PIDMultiplier(..., d_delay=1, ema_alpha_p=0, ema_alpha_d=0)`` is Algorithm 6 verbatim.
    Defaults α_p = 0.95, α_d = 0.9, d_delay = 15 are the thesis Table 8.1 values.
    """

    def __init__(
        self,
        cost_limit: float,
        kp: float,
        ki: float,
        kd: float,
        d_delay: int = 15,
        ema_alpha_p: float = 0.95,
        ema_alpha_d: float = 0.9,
        init: float = 0.0,
        max_value: float | None = None,
    ) -> None:
        if min(kp, ki, kd) < 0.0:
            raise ValueError("K_P, K_I, K_D must be >= 0 (Algorithm 6 line 1)")
        if d_delay < 1:
            raise ValueError("d_delay must be >= 1")
        if not (0.0 <= ema_alpha_p < 1.0 and 0.0 <= ema_alpha_d < 1.0):
            raise ValueError("EMA coefficients must lie in [0, 1)")
        _check_bounds(init, max_value)
        self.cost_limit = float(cost_limit)
        self.kp, self.ki, self.kd = float(kp), float(ki), float(kd)
        self.d_delay = int(d_delay)
        self.ema_alpha_p = float(ema_alpha_p)
        self.ema_alpha_d = float(ema_alpha_d)
        self.max_value = None if max_value is None else float(max_value)
        self._integral = float(init)
        self._p = 0.0  # smoothed Δ
        self._cost_ema = 0.0  # smoothed J_C
        # S_{k-n}, ..., S_{k-1}; zeros stand for "J_C,prev ← 0" of Algorithm 6 line 3.
        self._history: deque[float] = deque([0.0] * self.d_delay, maxlen=self.d_delay)
        self._lam = float(init)
        self.last_terms: dict[str, float] = {"p": 0.0, "i": self._integral, "d": 0.0}

    @property
    def value(self) -> float:
        return self._lam

    def _clip(self, x: float) -> float:
        x = max(0.0, x)
        return x if self.max_value is None else min(x, self.max_value)

    def update(self, mean_ep_cost: float) -> float:
        j = _checked_cost(mean_ep_cost)
        delta = j - self.cost_limit
        a_p, a_d = self.ema_alpha_p, self.ema_alpha_d
        self._p = a_p * self._p + (1.0 - a_p) * delta
        self._cost_ema = a_d * self._cost_ema + (1.0 - a_d) * j
        d_term = max(0.0, self._cost_ema - self._history[0])
        self._history.append(self._cost_ema)
        self._integral = self._clip(self._integral + self.ki * delta)
        self._lam = self._clip(self.kp * self._p + self._integral + self.kd * d_term)
        self.last_terms = {"p": self._p, "i": self._integral, "d": d_term}
        return self._lam

    def state_dict(self) -> dict[str, Any]:
        return {
            "lam": self._lam,
            "integral": self._integral,
            "p": self._p,
            "cost_ema": self._cost_ema,
            "history": list(self._history),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        history = [float(h) for h in state["history"]]
        if len(history) != self.d_delay:
            raise ValueError(f"history has {len(history)} entries, d_delay is {self.d_delay}")
        self._lam = float(state["lam"])
        self._integral = float(state["integral"])
        self._p = float(state["p"])
        self._cost_ema = float(state["cost_ema"])
        self._history = deque(history, maxlen=self.d_delay)


def lagrangian_objective_scale(lam: float) -> float:
    """1/(1+λ): Algorithm 5 line 12 ascends (∇L̂ − λ∇L̂_C)/(1+λ).

    The rescale does not move the optimum but keeps the step a convex combination of the
    reward and cost gradients (eq. 8.13 with u = λ/(1+λ)), so a large λ cannot blow up the
    policy step. Use as ``scale * (A_r − λ·A_c)``.
    """
    if lam < 0.0:
        raise ValueError("λ must be >= 0")
    return 1.0 / (1.0 + float(lam))


def _global_norm(grad: Any) -> float:
    """L2 norm of an array/tensor or of a sequence of them (per-parameter gradients)."""
    if hasattr(grad, "detach"):  # torch tensor, without importing torch here
        grad = grad.detach().cpu().numpy()
    if isinstance(grad, np.ndarray) or np.isscalar(grad):
        return float(np.linalg.norm(np.ravel(np.asarray(grad, dtype=np.float64))))
    if isinstance(grad, Iterable):
        return math.sqrt(sum(_global_norm(g) ** 2 for g in grad))
    raise TypeError(f"cannot take the norm of {type(grad).__name__}")


def reward_scale_invariance_beta(grad_reward: Any, grad_cost: Any, eps: float = 1e-12) -> float:
    """β∇ = ‖∇_θ J‖ / ‖∇_θ J_C‖ (thesis §8.7, eq. 8.14).

    Multiplying the cost gradient by β∇ (eq. 8.13) makes reward and cost contribute equal
    magnitudes at λ = 1, so controller gains stop depending on the reward scale. Accepts
    flat vectors or sequences of per-parameter gradients (numpy or torch); ``eps`` guards
    a vanishing cost gradient (no cost signal ⇒ a huge but finite β).
    """
    return _global_norm(grad_reward) / max(_global_norm(grad_cost), eps)
