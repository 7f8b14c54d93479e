"""Policy and value networks (torch). Import cost: torch."""

from safex.models.actor_critic import ActorCritic, Critic, ModelSpec, build_models
from safex.models.networks import mlp
from safex.models.policies import (
    POLICY_FAMILIES,
    CategoricalActor,
    GaussianActor,
    Policy,
    PolicyInputs,
    RecurrentActor,
    register_policy,
)

__all__ = [
    "POLICY_FAMILIES",
    "ActorCritic",
    "CategoricalActor",
    "Critic",
    "GaussianActor",
    "ModelSpec",
    "Policy",
    "PolicyInputs",
    "RecurrentActor",
    "build_models",
    "mlp",
    "register_policy",
]
