"""Ray shim around `Learner`: the same class, as an actor."""

from __future__ import annotations

import ray

from safex.learners.learner import Learner

LearnerActor = ray.remote(max_restarts=0)(Learner)
