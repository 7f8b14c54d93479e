"""Ray shim around `RolloutWorker`: the same class, as an actor.

Restarts are Ray's (`max_restarts`); the trial driver restores a restarted worker to the
state it had at the start of the epoch, so a crash costs time, not data.
"""

from __future__ import annotations

import ray

from safex.workers.rollout import RolloutWorker

RolloutWorkerActor = ray.remote(max_restarts=3, max_task_retries=0)(RolloutWorker)
