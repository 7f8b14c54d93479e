"""Ray shim around `EvaluationService`: one actor per sweep.

It asks for no CPU of its own: evaluation episodes are short next to training, and a
reservation would wait behind the trials that fill a small machine. In exchange it runs
niced: scoring and filming a finished trial is background work, so on a machine the
trials fill, the OS gives the trials' processes the CPU first and the service the rest
(measured in benchmarks/video_overhead.py: the training rate with videos on).

The driver names the actor after its submission (`evaluator_name`), the way the stop flag
is named, so a trial can reach it without a handle in its (pickled) config.
"""

from __future__ import annotations

import os
from typing import Any

import ray

from safex.eval.service import EvaluationService

NICENESS = 10


class NicedEvaluationService(EvaluationService):
    """`EvaluationService` in a process that yields the CPU to training."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        os.nice(NICENESS)  # the actor owns its worker process: only it is affected
        super().__init__(*args, **kwargs)


EvaluationServiceActor = ray.remote(num_cpus=0, max_restarts=1)(NicedEvaluationService)


def evaluator_name(submission_id: str) -> str:
    """The Ray name of a submission's evaluation service: trials find it by this name to
    send it their periodic videos (`evaluation.video_every`)."""
    return f"safex-eval-{submission_id}"


def find_evaluator(submission_id: str | None) -> Any:
    """The submission's evaluation service, as seen from a trial; None when there is none
    (outside a `safex submit` driver)."""
    if not submission_id:
        return None
    try:
        return ray.get_actor(evaluator_name(submission_id))
    except ValueError:
        return None
