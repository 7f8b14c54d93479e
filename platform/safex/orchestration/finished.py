"""Which trials of a sweep its experiment already holds finished (`submit --skip-finished`).

A benchmark run in parts, or continued on a fresh machine from an imported results record
(`safex import`), must not train a finished trial again. A trial counts as finished when
the experiment has a FINISHED run with its trial id and the same params: the TrialSpec and
the fully resolved algorithm config. The rollout-worker count is left out of the
comparison: `--fit` sets it per machine, and the batch (steps per epoch) is the same.
"""

from __future__ import annotations

from dataclasses import dataclass

from safex.config.sweep import SweepSpec
from safex.eval.tracking import finished_trial_params
from safex.orchestration.callbacks import trial_params

LAYOUT_PARAMS = frozenset({"num_workers"})


@dataclass(frozen=True)
class FinishedTrials:
    same: tuple[str, ...]
    """Finished with the same settings: skipped."""
    changed: dict[str, tuple[str, ...]]
    """Finished with other settings (trial id -> the params that differ): run again."""


def finished_trials(spec: SweepSpec) -> FinishedTrials:
    done = finished_trial_params(spec.tracking.uri, spec.experiment)
    same, changed = [], {}
    for plan in spec.expand():
        have = done.get(plan.trial_id)
        if have is None:
            continue
        want = trial_params(plan.spec.as_dict())
        differ = tuple(sorted(k for k in (have.keys() | want.keys()) - LAYOUT_PARAMS
                              if have.get(k) != want.get(k)))
        if differ:
            changed[plan.trial_id] = differ
        else:
            same.append(plan.trial_id)
    return FinishedTrials(tuple(same), changed)
