"""Rollout workers: environments plus an inference copy of the policy (no algorithm code)."""

from safex.workers.rollout import RolloutWorker

__all__ = ["RolloutWorker"]
