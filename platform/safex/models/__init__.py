"""Policy and value networks (torch). Import cost: torch."""

from safex.models.actor_critic import (
    ActorCritic,
    Critic,
    GaussianActor,
    ModelShape,
    build_models,
    mlp,
)

__all__ = ["ActorCritic", "Critic", "GaussianActor", "ModelShape", "build_models", "mlp"]
