"""The learner: models, observation statistics and the registered algorithm."""

from safex.learners.learner import Learner

__all__ = ["Learner"]
