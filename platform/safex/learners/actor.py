"""Ray shims around the learners: the same classes, as actors."""

from __future__ import annotations

from typing import Any

import ray

from safex.learners import learner_class
from safex.learners.learner import Learner
from safex.learners.offpolicy import OffPolicyLearner

LearnerActor = ray.remote(max_restarts=0)(Learner)
OffPolicyLearnerActor = ray.remote(max_restarts=0)(OffPolicyLearner)


def learner_actor(algo: str) -> Any:
    """The actor class that trains `algo`."""
    return OffPolicyLearnerActor if learner_class(algo) is OffPolicyLearner else LearnerActor
