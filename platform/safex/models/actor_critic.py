"""The networks an algorithm trains: a policy of some family and separate reward and cost
critics (thesis §7.4.2: separate MLPs), described by one plain `ModelSpec`.

The spec travels with the weights (to rollout workers and evaluation) and in checkpoints,
so every process builds the same architecture without the algorithm's config. Building
draws only from torch's global RNG in a fixed order (policy, reward critic, cost critic),
so it is deterministic under ``torch.manual_seed``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from safex.core.types import EnvShape
from safex.models.encoders import ENCODERS, EncodedPolicy, ObsEncoder
from safex.models.networks import mlp
from safex.models.policies import BOUNDED_FAMILIES, POLICY_FAMILIES, GaussianActor, Policy

__all__ = ["ActorCritic", "Critic", "GaussianActor", "ModelSpec", "build_models", "mlp"]


class Critic(nn.Module):
    """State-value function V(s) (or V(s, c) for context-conditioned policies) → (B,).

    The context enters one-hot: critics need to tell contexts apart, not share features.
    With an `encoder` (its own, never the actor's) the MLP reads the encoder's features.
    """

    def __init__(self, obs_dim: int, hidden_sizes: Sequence[int] = (256, 256),
                 activation: str = "tanh", num_contexts: int = 0,
                 encoder: ObsEncoder | None = None) -> None:
        super().__init__()
        self.num_contexts = int(num_contexts)
        if encoder is not None:  # only then a submodule: MLP critics keep their state_dict
            self.encoder = encoder
            obs_dim = encoder.out_dim
        self.net = mlp(obs_dim + self.num_contexts, 1, hidden_sizes, activation, out_gain=1.0)

    def forward(self, obs: Tensor, context: Tensor | None = None) -> Tensor:
        encoder = self._modules.get("encoder")
        if encoder is not None:
            obs = encoder(obs)
        if self.num_contexts:
            if context is None:
                raise ValueError("this critic is context-conditioned: pass the context")
            obs = _cat_onehot(obs, context, self.num_contexts)
        return self.net(obs).squeeze(-1)


def _cat_onehot(obs: Tensor, context: Tensor, k: int) -> Tensor:
    return torch.cat([obs, F.one_hot(context.long(), k).to(obs.dtype)], dim=-1)


class ActorCritic(nn.Module):
    """The three networks an algorithm trains; separate, so no gradient crosstalk and λ
    changes never disturb the critics (§8.5.1 argues for separate V and V_C)."""

    def __init__(self, actor: Policy, reward_critic: Critic, cost_critic: Critic,
                 spec: ModelSpec | None = None) -> None:
        super().__init__()
        self.actor = actor
        self.reward_critic = reward_critic
        self.cost_critic = cost_critic
        self.spec = spec  # what auxiliary models size themselves from


@dataclass(frozen=True)
class ModelSpec:
    """Everything `build_models` needs: the env's spaces and the architecture fields.

    ``policy`` names a family of `safex.models.policies.POLICY_FAMILIES` ("mlp": Gaussian
    for Box actions, Categorical for Discrete; "lstm": recurrent). ``num_contexts`` > 0
    conditions the policy and critics on a per-episode context id. ``encoder`` names an
    entry of `safex.models.ENCODERS` ("cnn") that the policy and each critic run on the
    observation before their MLPs, or "none"; ``image_shape`` (H, W, C) is the image at the
    end of the observation that a "cnn" encoder reads (empty without one).
    ``action_low``/``action_high``: the Box bounds a bounded family (`BOUNDED_FAMILIES`,
    the off-policy actors) squashes its actions into; empty for every other family.
    """

    obs_dim: int
    action_kind: str
    action_dim: int
    hidden_sizes: tuple[int, ...] = (256, 256)
    activation: str = "tanh"
    log_std_init: float = -0.5
    policy: str = "mlp"
    recurrent_size: int = 64
    num_contexts: int = 0
    context_encoding: str = "onehot"
    context_dim: int = 32
    encoder: str = "none"
    image_shape: tuple[int, ...] = ()
    action_low: tuple[float, ...] = ()
    action_high: tuple[float, ...] = ()

    @classmethod
    def from_config(cls, shape: EnvShape, config: Any) -> ModelSpec:
        """Read the architecture fields of an algorithm config (defaults where absent).

        The config's ``encoder`` "auto" becomes "cnn" when the env's observation ends with
        an image (`EnvShape.image_shape`) and "none" otherwise.
        """
        defaults = cls(shape.obs_dim, shape.action_kind, shape.action_dim)
        fields = {name: getattr(config, name, getattr(defaults, name))
                  for name in ("hidden_sizes", "activation", "log_std_init", "policy",
                               "recurrent_size", "num_contexts", "context_encoding",
                               "context_dim")}
        fields["hidden_sizes"] = tuple(int(h) for h in fields["hidden_sizes"])
        encoder = str(getattr(config, "encoder", "auto"))
        if encoder == "auto":
            encoder = "cnn" if shape.image_shape else "none"
        if encoder != "none":
            if encoder not in ENCODERS:
                raise ValueError(f"unknown encoder {encoder!r}; registered: auto, none, "
                                 f"{', '.join(sorted(ENCODERS))}")
            fields["encoder"] = encoder
            fields["image_shape"] = tuple(shape.image_shape or ())
        if fields["policy"] in BOUNDED_FAMILIES:
            if shape.discrete:
                raise ValueError(f"policy {fields['policy']!r} needs a Box action space")
            low, high = shape.action_bounds or ((-1.0,) * shape.action_dim,
                                                (1.0,) * shape.action_dim)
            fields["action_low"] = tuple(float(x) for x in low)
            fields["action_high"] = tuple(float(x) for x in high)
        return cls(shape.obs_dim, shape.action_kind, shape.action_dim, **fields)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ModelSpec:
        values = dict(data)
        values["hidden_sizes"] = tuple(int(h) for h in values["hidden_sizes"])
        if "image_shape" in values:
            values["image_shape"] = tuple(int(n) for n in values["image_shape"])
        for bound in ("action_low", "action_high"):
            if bound in values:
                values[bound] = tuple(float(x) for x in values[bound])
        return cls(**values)

    def as_dict(self) -> dict[str, Any]:
        """The fields as plain values; a model without an encoder leaves `encoder` and
        `image_shape` out, so its dict (in weights and checkpoints, compared by transfer
        and resume) is the one written before encoders existed."""
        values = asdict(self)
        if self.encoder == "none" and not self.image_shape:
            del values["encoder"], values["image_shape"]
        if not self.action_low:
            del values["action_low"], values["action_high"]
        return values

    @property
    def shape(self) -> EnvShape:
        return EnvShape(self.obs_dim, self.action_kind, self.action_dim,
                        self.image_shape or None)


def build_models(spec: ModelSpec) -> ActorCritic:
    """The policy of ``spec.policy`` and two critics, each behind its own encoder when
    ``spec.encoder`` names one (the policy family then sees the encoder's features)."""
    try:
        family = POLICY_FAMILIES[spec.policy]
    except KeyError:
        raise ValueError(f"unknown policy family {spec.policy!r}; registered: "
                         f"{', '.join(sorted(POLICY_FAMILIES))}") from None
    hidden, act = spec.hidden_sizes, spec.activation
    if spec.encoder == "none":
        actor = family(spec)
        return ActorCritic(actor, Critic(spec.obs_dim, hidden, act, spec.num_contexts),
                           Critic(spec.obs_dim, hidden, act, spec.num_contexts), spec)
    try:
        make_encoder = ENCODERS[spec.encoder]
    except KeyError:
        raise ValueError(f"unknown encoder {spec.encoder!r}; registered: none, "
                         f"{', '.join(sorted(ENCODERS))}") from None
    encoder = make_encoder(spec)
    inner = replace(spec, obs_dim=encoder.out_dim, encoder="none", image_shape=())
    actor = EncodedPolicy(encoder, family(inner))
    critics = [Critic(spec.obs_dim, hidden, act, spec.num_contexts, make_encoder(spec))
               for _ in range(2)]
    return ActorCritic(actor, critics[0], critics[1], spec)
