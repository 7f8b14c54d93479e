"""Policy families: feed-forward Gaussian and Categorical, recurrent (LSTM), and any of them
conditioned on a per-episode context.

A family is a `Policy` module built from a `ModelSpec` (see `actor_critic`). What the loop
needs from every family:

* `act(obs, generator, ...)` for rollouts: one action per env, its log-probability and the
  next recurrent state, drawing noise only from the worker's generator;
* `distribution(inputs)` for the learner: the action distribution of every row of a batch
  view (`PolicyInputs`), with per-row `log_prob` / `entropy` (`safex.models.distributions`);
* `initial_state(n)`: the recurrent state of fresh episodes (empty for feed-forward ones).

Recurrent policies see whole sequences: `PolicyInputs.obs` is (T, S, D) with the state
before the first row and the rows where an episode starts (the state is zeroed there), and
the distribution's rows come out in (t, s) order. New families register with
`register_policy(name, builder)` and are chosen by the algorithm config's `policy` field.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch.distributions import Categorical, Distribution

from safex.models.distributions import diagonal_gaussian
from safex.models.networks import mlp

if TYPE_CHECKING:
    from safex.models.actor_critic import ModelSpec

__all__ = [
    "BOUNDED_FAMILIES",
    "POLICY_FAMILIES",
    "ActResult",
    "CategoricalActor",
    "ContextEncoder",
    "GaussianActor",
    "Policy",
    "PolicyInputs",
    "RecurrentActor",
    "register_policy",
]

_LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))


@dataclass
class PolicyInputs:
    """What a policy reads for a set of rows.

    Feed-forward: ``obs`` (B, D), ``context`` (B,) or None. Recurrent: ``obs`` (T, S, D),
    ``context`` (T, S) or None, ``episode_start`` (T, S) bool and ``state`` the recurrent
    state before row 0 ({name: (S, H)}).
    """

    obs: Tensor
    context: Tensor | None = None
    episode_start: Tensor | None = None
    state: dict[str, Tensor] | None = None


@dataclass
class ActResult:
    action: Tensor
    logp: Tensor
    state: dict[str, Tensor]


class ContextEncoder(nn.Module):
    """Context id → features: one-hot (K) or a learned embedding (``dim``)."""

    def __init__(self, num_contexts: int, encoding: str, dim: int) -> None:
        super().__init__()
        if encoding not in ("onehot", "embedding"):
            raise ValueError(f"context_encoding must be 'onehot' or 'embedding', got {encoding!r}")
        self.num_contexts = int(num_contexts)
        self.embedding = nn.Embedding(num_contexts, dim) if encoding == "embedding" else None
        self.out_dim = int(dim) if self.embedding is not None else self.num_contexts

    def forward(self, context: Tensor) -> Tensor:
        if self.embedding is not None:
            return self.embedding(context.long())
        return F.one_hot(context.long(), self.num_contexts).float()


def _with_context(encoder: ContextEncoder | None, obs: Tensor, context: Tensor | None) -> Tensor:
    if encoder is None:
        return obs
    if context is None:
        raise ValueError("this policy is context-conditioned: the inputs need a context")
    return torch.cat([obs, encoder(context)], dim=-1)


class Policy(nn.Module):
    """Base of every family: feed-forward unless `recurrent` is set."""

    # Subclasses set `self.context_encoder` (a module or None) in __init__; a class-level
    # default would shadow the registered submodule (nn.Module keeps those in _modules).
    recurrent = False

    def initial_state(self, n: int) -> dict[str, Tensor]:
        return {}

    def distribution(self, inputs: PolicyInputs | Tensor) -> Distribution:
        raise NotImplementedError

    def act(self, obs: Tensor, generator: torch.Generator, *, context: Tensor | None = None,
            state: dict[str, Tensor] | None = None, deterministic: bool = False) -> ActResult:
        raise NotImplementedError

    def log_prob(self, obs: Tensor | PolicyInputs, act: Tensor) -> Tensor:
        """log π(a|s) per row → (B,)."""
        return self.distribution(obs).log_prob(act)


def _inputs(inputs: PolicyInputs | Tensor) -> PolicyInputs:
    return inputs if isinstance(inputs, PolicyInputs) else PolicyInputs(inputs)


class GaussianActor(Policy):
    """π(a|s) = N(μ_θ(s), diag σ²) with a learned, state-independent log σ (§6.11.2)."""

    def __init__(self, obs_dim: int, act_dim: int, hidden_sizes: Sequence[int] = (256, 256),
                 activation: str = "tanh", log_std_init: float = -0.5,
                 context_encoder: ContextEncoder | None = None) -> None:
        super().__init__()
        in_dim = obs_dim + (context_encoder.out_dim if context_encoder is not None else 0)
        self.mean_net = mlp(in_dim, act_dim, hidden_sizes, activation, out_gain=0.01)
        self.log_std = nn.Parameter(torch.full((int(act_dim),), float(log_std_init)))
        self.context_encoder = context_encoder

    def forward(self, obs: Tensor, context: Tensor | None = None) -> Tensor:
        """The mean action (deterministic policy for evaluation)."""
        return self.mean_net(_with_context(self.context_encoder, obs, context))

    def distribution(self, inputs: PolicyInputs | Tensor) -> Distribution:
        x = _inputs(inputs)
        return diagonal_gaussian(self(x.obs, x.context), self.log_std.exp())

    def sample(self, obs: Tensor, generator: torch.Generator,
               context: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """(a ~ π(·|s), log π(a|s)) for acting, bit-identical to `distribution(obs)`'s
        `mean + stddev·N(0, 1)` and `log_prob`. Rollouts call this once per env step;
        skipping the `Normal` object saves about a fifth of the inference time at batch 10.
        """
        mean = self(obs, context)
        std = self.log_std.exp()
        action = mean + std * torch.randn(mean.shape, generator=generator)
        # Normal.log_prob's own expression (log of exp(log σ), not log σ), term for term.
        logp = -((action - mean) ** 2) / (2 * std**2) - std.log() - _LOG_SQRT_2PI
        return action, logp.sum(-1)

    def act(self, obs: Tensor, generator: torch.Generator, *, context: Tensor | None = None,
            state: dict[str, Tensor] | None = None, deterministic: bool = False) -> ActResult:
        if deterministic:
            mean = self(obs, context)
            return ActResult(mean, torch.zeros(mean.shape[0]), {})
        action, logp = self.sample(obs, generator, context)
        return ActResult(action, logp, {})


def _categorical_act(logits: Tensor, generator: torch.Generator,
                     deterministic: bool) -> tuple[Tensor, Tensor]:
    dist = Categorical(logits=logits, validate_args=False)
    if deterministic:
        action = logits.argmax(-1)
    else:
        action = torch.multinomial(dist.probs, 1, generator=generator).squeeze(-1)
    return action, dist.log_prob(action)


class CategoricalActor(Policy):
    """π(a|s) = softmax(logits_θ(s)) over `n` discrete actions."""

    def __init__(self, obs_dim: int, n: int, hidden_sizes: Sequence[int] = (64, 64),
                 activation: str = "tanh",
                 context_encoder: ContextEncoder | None = None) -> None:
        super().__init__()
        in_dim = obs_dim + (context_encoder.out_dim if context_encoder is not None else 0)
        self.logits_net = mlp(in_dim, n, hidden_sizes, activation, out_gain=0.01)
        self.context_encoder = context_encoder

    def forward(self, obs: Tensor, context: Tensor | None = None) -> Tensor:
        return self.logits_net(_with_context(self.context_encoder, obs, context))

    def distribution(self, inputs: PolicyInputs | Tensor) -> Distribution:
        x = _inputs(inputs)
        return Categorical(logits=self(x.obs, x.context), validate_args=False)

    def act(self, obs: Tensor, generator: torch.Generator, *, context: Tensor | None = None,
            state: dict[str, Tensor] | None = None, deterministic: bool = False) -> ActResult:
        action, logp = _categorical_act(self(obs, context), generator, deterministic)
        return ActResult(action, logp, {})


class RecurrentActor(Policy):
    """LSTM(recurrent_size) over (obs, context), then an MLP and a Gaussian or Categorical
    head. The state is zeroed where an episode starts, in rollouts and in the learner alike,
    so recomputed log-probabilities equal the sampled ones."""

    recurrent = True

    def __init__(self, obs_dim: int, shape_kind: str, act_dim: int, recurrent_size: int,
                 hidden_sizes: Sequence[int], activation: str, log_std_init: float,
                 context_encoder: ContextEncoder | None = None) -> None:
        super().__init__()
        in_dim = obs_dim + (context_encoder.out_dim if context_encoder is not None else 0)
        self.context_encoder = context_encoder
        self.cell = nn.LSTMCell(in_dim, recurrent_size)
        self.hidden = int(recurrent_size)
        self.discrete = shape_kind == "discrete"
        self.head = mlp(recurrent_size, act_dim, hidden_sizes, activation, out_gain=0.01)
        self.log_std = None if self.discrete else nn.Parameter(
            torch.full((int(act_dim),), float(log_std_init)))

    def initial_state(self, n: int) -> dict[str, Tensor]:
        return {"h": torch.zeros(n, self.hidden), "c": torch.zeros(n, self.hidden)}

    def _step(self, x: Tensor, state: dict[str, Tensor]) -> tuple[Tensor, dict[str, Tensor]]:
        h, c = self.cell(x, (state["h"], state["c"]))
        return h, {"h": h, "c": c}

    def _dist(self, out: Tensor) -> Distribution:
        if self.discrete:
            return Categorical(logits=out, validate_args=False)
        assert self.log_std is not None
        return diagonal_gaussian(out, self.log_std.exp())

    def distribution(self, inputs: PolicyInputs | Tensor) -> Distribution:
        x = _inputs(inputs)
        if x.obs.ndim != 3 or x.episode_start is None or x.state is None:
            raise ValueError("a recurrent policy needs (T, S, D) sequences with episode_start "
                             "and the initial state")
        feats = _with_context(self.context_encoder, x.obs, x.context)
        state = x.state
        outs = []
        for t in range(feats.shape[0]):
            keep = (~x.episode_start[t]).float().unsqueeze(-1)
            state = {k: v * keep for k, v in state.items()}
            h, state = self._step(feats[t], state)
            outs.append(h)
        hidden = torch.stack(outs).reshape(-1, self.hidden)
        return self._dist(self.head(hidden))

    def act(self, obs: Tensor, generator: torch.Generator, *, context: Tensor | None = None,
            state: dict[str, Tensor] | None = None, deterministic: bool = False) -> ActResult:
        """One step; `state` must already be zeroed for envs whose episode just started."""
        state = state if state is not None else self.initial_state(obs.shape[0])
        h, new_state = self._step(_with_context(self.context_encoder, obs, context), state)
        out = self.head(h)
        if self.discrete:
            action, logp = _categorical_act(out, generator, deterministic)
        elif deterministic:
            action, logp = out, torch.zeros(out.shape[0])
        else:
            dist = self._dist(out)
            base = dist.base_dist  # type: ignore[attr-defined]
            action = base.loc + base.scale * torch.randn(base.loc.shape, generator=generator)
            logp = dist.log_prob(action)
        return ActResult(action, logp, new_state)


def _context(spec: ModelSpec) -> ContextEncoder | None:
    if spec.num_contexts <= 0:
        return None
    return ContextEncoder(spec.num_contexts, spec.context_encoding, spec.context_dim)


def _mlp_policy(spec: ModelSpec) -> Policy:
    if spec.action_kind == "discrete":
        return CategoricalActor(spec.obs_dim, spec.action_dim, spec.hidden_sizes,
                                spec.activation, _context(spec))
    return GaussianActor(spec.obs_dim, spec.action_dim, spec.hidden_sizes, spec.activation,
                         spec.log_std_init, _context(spec))


def _lstm_policy(spec: ModelSpec) -> Policy:
    return RecurrentActor(spec.obs_dim, spec.action_kind, spec.action_dim, spec.recurrent_size,
                          spec.hidden_sizes, spec.activation, spec.log_std_init, _context(spec))


POLICY_FAMILIES: dict[str, Callable[[Any], Policy]] = {"mlp": _mlp_policy, "lstm": _lstm_policy}
#: Families whose actions stay inside the env's Box bounds (their `ModelSpec` carries them).
BOUNDED_FAMILIES: set[str] = set()


def register_policy(name: str, builder: Callable[[Any], Policy], bounded: bool = False) -> None:
    """Add a policy family (`builder(spec: ModelSpec) -> Policy`); names are never reused.
    `bounded`: the family squashes actions into the action bounds, which `ModelSpec` then
    records (`action_low`, `action_high`)."""
    if name in POLICY_FAMILIES:
        raise ValueError(f"policy family {name!r} is already registered")
    POLICY_FAMILIES[name] = builder
    if bounded:
        BOUNDED_FAMILIES.add(name)
