"""DDPG, TD3 and SAC, with an optional cost critic and multiplier: one gradient step shape.

Each step draws a minibatch from the replay buffer and, in order: the critics' TD targets
from the target networks (`next_action_value`: what a' and V(s') mean per method); one
Adam step of the reward critics (and the cost critic Q_C); every `policy_delay` steps, one
actor step on the method's objective (`actor_loss`) penalised by λ·Q_C for the constrained
variants, SAC's temperature step, and the Polyak updates of the targets. The multiplier
moves once per window (`end_window`), from the window's mean Q_C(s, π(s)) or the mean cost
of its finished episodes (`multiplier_input`).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from typing import Any

import torch
from torch import Tensor, nn

from safex.algorithms.base import NonFiniteLossError
from safex.algorithms.offpolicy.config import OffPolicyConfig, SACConfig, TD3Config
from safex.algorithms.offpolicy.losses import (
    lagrangian_actor_loss,
    polyak_update,
    sac_temperature_loss,
    smoothed_action,
    td_target,
)
from safex.core.multipliers import GradientMultiplier, Multiplier, PIDMultiplier
from safex.core.replay import ReplayBuffer
from safex.models import ModelSpec, QEnsemble

__all__ = ["DDPG", "SAC", "TD3", "OffPolicyActorCritic"]


@contextmanager
def _frozen(module: nn.Module) -> Iterator[None]:
    """No gradients into `module`'s parameters (the critics during the actor's step)."""
    params = list(module.parameters())
    for p in params:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p in params:
            p.requires_grad_(True)


def make_multiplier(config: Any, cost_gamma: float) -> Multiplier | None:
    """The config's multiplier, its limit on the scale of what it measures; None when
    the config is unconstrained."""
    if not config.constrained:
        return None
    limit = (config.q_cost_limit(cost_gamma) if config.multiplier_input == "cost_critic"
             else config.cost_limit)
    if hasattr(config, "kp"):
        return PIDMultiplier(limit, config.kp, config.ki, config.kd, d_delay=config.d_delay,
                             ema_alpha_p=config.ema_alpha_p, ema_alpha_d=config.ema_alpha_d,
                             init=config.lambda_init, max_value=config.lambda_max)
    return GradientMultiplier(limit, config.lagrangian_lr, config.lambda_init,
                              config.lambda_max)


class OffPolicyActorCritic:
    """Shared machinery: critics, targets, optimisers, the step loop, the multiplier."""

    off_policy = True
    num_critics = 2

    def __init__(self, config: OffPolicyConfig, actor: Any, spec: ModelSpec, seed: int,
                 device: torch.device | None = None) -> None:
        self.config, self.actor = config, actor
        self.device = device or torch.device("cpu")
        self.generator = torch.Generator().manual_seed(int(seed) + 104_729)
        hidden, act = tuple(config.hidden_sizes), config.activation
        obs_dim, act_dim = spec.obs_dim, spec.action_dim
        self.q_r = QEnsemble(obs_dim, act_dim, hidden, act, self.num_critics).to(self.device)
        self.q_r_target = copy.deepcopy(self.q_r)
        self.q_c = (QEnsemble(obs_dim, act_dim, hidden, act, 1).to(self.device)
                    if config.constrained else None)
        self.q_c_target = copy.deepcopy(self.q_c)
        self.actor_target = copy.deepcopy(actor) if self.uses_actor_target else None
        self.actor_opt = torch.optim.Adam(actor.parameters(), lr=config.actor_lr)
        self.q_r_opt = torch.optim.Adam(self.q_r.parameters(), lr=config.critic_lr)
        self.q_c_opt = (torch.optim.Adam(self.q_c.parameters(), lr=config.critic_lr)
                        if self.q_c is not None else None)
        self.multiplier = make_multiplier(config, config.cost_gamma)
        self.updates = 0
        self._window: dict[str, list[float]] = {}

    uses_actor_target = True
    policy_delay = 1

    # ------------------------------------------------------------------ method hooks
    def next_action_value(self, next_obs: Tensor) -> tuple[Tensor, Tensor]:
        """(a' in [-1, 1] units, the entropy term subtracted from min Q'(s', a'))."""
        raise NotImplementedError

    def actor_loss(self, obs: Tensor) -> tuple[Tensor, Tensor, dict[str, float]]:
        """(the reward part of the actor's loss, a = π(s) in units, diagnostics)."""
        raise NotImplementedError

    def after_actor_step(self, obs: Tensor) -> dict[str, float]:
        return {}

    @property
    def lam(self) -> float:
        return 0.0 if self.multiplier is None else self.multiplier.value

    def _noise(self, shape: torch.Size) -> Tensor:
        return torch.randn(shape, generator=self.generator).to(self.device)

    # ------------------------------------------------------------------ one step
    def _optimise(self, opt: torch.optim.Optimizer, loss: Tensor, module: nn.Module,
                  name: str) -> float:
        """One Adam step on `loss`; a non-finite loss stops before the step, so the
        parameters are never corrupted."""
        value = float(loss.detach())
        if not math.isfinite(value):
            raise NonFiniteLossError(f"non-finite {name} at gradient step {self.updates}",
                                     {name: value, "updates": float(self.updates)})
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if self.config.max_grad_norm is not None:
            nn.utils.clip_grad_norm_(module.parameters(), self.config.max_grad_norm)
        opt.step()
        return value

    def step(self, batch: Mapping[str, Tensor]) -> dict[str, float]:
        """One gradient step on a minibatch (obs, actions in env units, r, c, s', done)."""
        cfg = self.config
        obs, next_obs, done = batch["obs"], batch["next_obs"], batch["done"]
        unit = self.actor.to_unit(batch["actions"])
        with torch.no_grad():
            next_action, entropy_term = self.next_action_value(next_obs)
            v_next = self.q_r_target(next_obs, next_action).min(dim=0).values - entropy_term
            y_r = td_target(batch["rewards"], done, v_next, cfg.gamma)
            if self.q_c_target is not None:
                y_c = td_target(batch["costs"], done,
                                self.q_c_target(next_obs, next_action)[0], cfg.cost_gamma)
        q_r = self.q_r(obs, unit)
        loss_q_r = ((q_r - y_r) ** 2).mean(dim=1).sum()
        stats = {"loss_v_r": self._optimise(self.q_r_opt, loss_q_r, self.q_r, "loss_q_r"),
                 "q_r": float(q_r.detach().mean())}
        if self.q_c is not None:
            q_c = self.q_c(obs, unit)[0]
            loss_q_c = ((q_c - y_c) ** 2).mean()
            assert self.q_c_opt is not None
            stats.update(loss_v_c=self._optimise(self.q_c_opt, loss_q_c, self.q_c, "loss_q_c"),
                         q_c=float(q_c.detach().mean()))
        if self.updates % self.policy_delay == 0:
            with _frozen(self.q_r), _frozen(self.q_c) if self.q_c is not None else _noop():
                loss_r, action, extra = self.actor_loss(obs)
                loss = loss_r
                if self.q_c is not None:
                    cost_q = self.q_c(obs, action)[0]
                    loss = lagrangian_actor_loss(loss_r, cost_q, self.lam)
                    stats["q_c_pi"] = float(cost_q.detach().mean())
                stats["loss_pi"] = self._optimise(self.actor_opt, loss, self.actor, "loss_pi")
            stats.update(**extra, **self.after_actor_step(obs))
            self._update_targets()
        self.updates += 1
        return stats

    def _update_targets(self) -> None:
        tau = self.config.tau
        polyak_update(self.q_r_target, self.q_r, tau)
        if self.q_c is not None:
            polyak_update(self.q_c_target, self.q_c, tau)
        if self.actor_target is not None:
            polyak_update(self.actor_target, self.actor, tau)

    # ------------------------------------------------------------------ windows
    def train(self, buffer: ReplayBuffer, num_updates: int) -> None:
        """`num_updates` gradient steps on minibatches of `buffer`; statistics kept for
        `end_window`."""
        for _ in range(num_updates):
            stats = self.step(buffer.sample(self.config.batch_size, self.generator, self.device))
            for key, value in stats.items():
                self._window.setdefault(key, []).append(value)

    def end_window(self, mean_ep_cost: float) -> dict[str, float]:
        """The window's mean statistics; the multiplier's step (after any actor step)."""
        window, self._window = self._window, {}
        stats = {k: sum(v) / len(v) for k, v in window.items()}
        if self.multiplier is not None:
            measured = (stats.get("q_c_pi") if self.config.multiplier_input == "cost_critic"
                        else mean_ep_cost)
            if measured is not None and math.isfinite(measured) and window:
                self.multiplier.update(measured)
            stats["multiplier_input"] = math.nan if measured is None else float(measured)
        stats["lagrange"] = self.lam
        return stats

    # ------------------------------------------------------------------ checkpoints
    def _modules(self) -> dict[str, Any]:
        named = {"q_r": self.q_r, "q_r_target": self.q_r_target, "q_c": self.q_c,
                 "q_c_target": self.q_c_target, "actor_target": self.actor_target,
                 "actor_opt": self.actor_opt, "q_r_opt": self.q_r_opt,
                 "q_c_opt": self.q_c_opt}
        return {k: v for k, v in named.items() if v is not None}

    def state_dict(self) -> dict[str, Any]:
        state: dict[str, Any] = {k: v.state_dict() for k, v in self._modules().items()}
        state.update(generator=self.generator.get_state(), updates=self.updates)
        if self.multiplier is not None:
            state["multiplier"] = self.multiplier.state_dict()
        return state

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        for key, module in self._modules().items():
            module.load_state_dict(state[key])
        self.generator.set_state(state["generator"])
        self.updates = int(state["updates"])
        if self.multiplier is not None:
            self.multiplier.load_state_dict(state["multiplier"])


@contextmanager
def _noop() -> Iterator[None]:
    yield


class DDPG(OffPolicyActorCritic):
    """One critic; the target actor's action at s' (Lillicrap et al. 2016, eq. 5-6)."""

    num_critics = 1

    def __init__(self, config: OffPolicyConfig, actor: Any, spec: ModelSpec, seed: int,
                 device: torch.device | None = None) -> None:
        super().__init__(config, actor, spec, seed, device)
        with torch.no_grad():
            actor.explore_std.fill_(float(config.explore_noise))  # type: ignore[attr-defined]
        if isinstance(config, TD3Config):
            self.policy_delay = int(config.policy_delay)

    def next_action_value(self, next_obs: Tensor) -> tuple[Tensor, Tensor]:
        assert self.actor_target is not None
        return self.actor_target.unit_action(next_obs), torch.zeros((), device=self.device)

    def actor_loss(self, obs: Tensor) -> tuple[Tensor, Tensor, dict[str, float]]:
        action = self.actor.unit_action(obs)
        return -self.q_r(obs, action)[0].mean(), action, {}


class TD3(DDPG):
    """Twin critics with the minimum in the target, target policy smoothing, and the actor
    and targets updated every `policy_delay` critic steps (Fujimoto et al. 2018, Alg. 1)."""

    num_critics = 2

    def next_action_value(self, next_obs: Tensor) -> tuple[Tensor, Tensor]:
        assert self.actor_target is not None
        cfg = self.config
        mean = self.actor_target.unit_action(next_obs)
        noise = self._noise(mean.shape) * cfg.target_noise  # type: ignore[attr-defined]
        return (smoothed_action(mean, noise, cfg.noise_clip),  # type: ignore[attr-defined]
                torch.zeros((), device=self.device))


class SAC(OffPolicyActorCritic):
    """Soft actor-critic with twin critics and a learned temperature (Haarnoja et al.
    2018b): targets use the current policy at s' and the soft value; no target actor."""

    uses_actor_target = False

    def __init__(self, config: SACConfig, actor: Any, spec: ModelSpec, seed: int,
                 device: torch.device | None = None) -> None:
        super().__init__(config, actor, spec, seed, device)
        self.log_alpha = torch.tensor(math.log(config.alpha_init), device=self.device,
                                      requires_grad=config.auto_alpha)
        self.alpha_opt = (torch.optim.Adam([self.log_alpha], lr=config.alpha_lr)
                          if config.auto_alpha else None)
        self.target_entropy = (float(config.target_entropy) if config.target_entropy
                               is not None else -float(spec.action_dim))
        self._last_logp: Tensor | None = None

    @property
    def alpha(self) -> float:
        return float(self.log_alpha.detach().exp())

    def next_action_value(self, next_obs: Tensor) -> tuple[Tensor, Tensor]:
        action, logp = self.actor.rsample(next_obs, self.generator)
        return action, self.alpha * logp

    def actor_loss(self, obs: Tensor) -> tuple[Tensor, Tensor, dict[str, float]]:
        action, logp = self.actor.rsample(obs, self.generator)
        q = self.q_r(obs, action).min(dim=0).values
        self._last_logp = logp
        loss = (self.log_alpha.detach().exp() * logp - q).mean()
        return loss, action, {"entropy": float(-logp.detach().mean())}

    def after_actor_step(self, obs: Tensor) -> dict[str, float]:
        if self.alpha_opt is not None and self._last_logp is not None:
            loss = sac_temperature_loss(self.log_alpha, self._last_logp, self.target_entropy)
            self.alpha_opt.zero_grad(set_to_none=True)
            loss.backward()
            self.alpha_opt.step()
        self._last_logp = None
        return {"alpha": self.alpha}

    def _modules(self) -> dict[str, Any]:
        named = super()._modules()
        if self.alpha_opt is not None:
            named["alpha_opt"] = self.alpha_opt
        return named

    def state_dict(self) -> dict[str, Any]:
        return {**super().state_dict(), "log_alpha": self.log_alpha.detach().clone()}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        super().load_state_dict(state)
        with torch.no_grad():
            self.log_alpha.copy_(torch.as_tensor(state["log_alpha"]))
