"""Ray shim around `EvaluationService`: one actor per sweep.

It asks for no CPU of its own: evaluation episodes are short next to training, and a
reservation would wait behind the trials that fill a small machine.
"""

from __future__ import annotations

import ray

from safex.eval.service import EvaluationService

EvaluationServiceActor = ray.remote(num_cpus=0, max_restarts=1)(EvaluationService)
