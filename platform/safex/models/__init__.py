"""Policy and value networks (torch). Import cost: torch."""

from safex.models.actor_critic import ActorCritic, Critic, ModelSpec, build_models
from safex.models.bounded_policies import DeterministicActor, QEnsemble, SquashedGaussianActor
from safex.models.encoders import (
    ENCODERS,
    CNNEncoder,
    EncodedPolicy,
    ObsEncoder,
    register_encoder,
)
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
    "ENCODERS",
    "POLICY_FAMILIES",
    "ActorCritic",
    "CNNEncoder",
    "CategoricalActor",
    "Critic",
    "DeterministicActor",
    "EncodedPolicy",
    "GaussianActor",
    "ModelSpec",
    "ObsEncoder",
    "Policy",
    "PolicyInputs",
    "QEnsemble",
    "RecurrentActor",
    "SquashedGaussianActor",
    "build_models",
    "mlp",
    "register_encoder",
    "register_policy",
]
