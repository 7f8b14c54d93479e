"""The learner: models, observation statistics (or a replay buffer) and the registered
algorithm. `make_learner` picks the class an algorithm's family trains with."""

from __future__ import annotations

from typing import Any

from safex.learners.learner import Learner

__all__ = ["Learner", "is_off_policy", "learner_class", "make_learner"]


def is_off_policy(algo: str) -> bool:
    """Whether `algo` learns from a replay buffer (its config class says `off_policy`)."""
    from safex.algorithms import registry

    return bool(getattr(registry.config_class(algo), "off_policy", False))


def learner_class(algo: str) -> type:
    """`Learner` (on-policy batches) or `OffPolicyLearner` (replay): one constructor."""
    if is_off_policy(algo):
        from safex.learners.offpolicy import OffPolicyLearner

        return OffPolicyLearner
    return Learner


def make_learner(algo: str, *args: Any, **kwargs: Any) -> Any:
    """The learner for `algo`, built with `Learner`'s arguments."""
    return learner_class(algo)(algo, *args, **kwargs)
