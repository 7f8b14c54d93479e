"""`safex train`: one trial in this process, with checkpoints and resume."""

from __future__ import annotations

import json
import math
import pathlib
import sys
from collections.abc import Callable
from typing import Any

from safex.core.checkpoint import load_checkpoint, save_checkpoint
from safex.orchestration.trial import TrialRunner, TrialSpec, format_epoch

CHECKPOINT = "checkpoint.pt"


def train_local(spec: TrialSpec, out_dir: pathlib.Path, resume: bool = False,
                checkpoint_every: int = 5, log: Callable[[str], None] | None = None,
                device: str = "cpu", init: Any = None,
                sampler: str = "thread") -> TrialRunner:
    """Train until the budget is spent; checkpoint every few epochs and at the end.

    With `resume`, the run continues from `out_dir/checkpoint.pt` exactly where it stopped
    (same data stream, same updates) as if it had never been interrupted. `init` (a
    `transfer.InitState`, for `spec.init_from`) is written into a fresh run's learner
    before its first epoch; a resumed run has it in its checkpoint already. `sampler`
    says where the rollout workers step (`LocalExecutor`); the data are the same either way.
    The CLI asks for "process"; the library default "thread" also sees envs and policy
    families the caller registered at runtime.
    """
    log = log or (lambda line: print(line, flush=True))
    if checkpoint_every < 1:
        raise ValueError(f"checkpoint_every must be >= 1, got {checkpoint_every}")
    out_dir = pathlib.Path(out_dir)
    ckpt = out_dir / CHECKPOINT
    if ckpt.exists() and not resume:
        raise FileExistsError(f"{ckpt} exists: pass --resume to continue it, or choose "
                              "another --out")
    runner = TrialRunner(spec, device=device, sampler=sampler)
    if resume:
        try:  # a refused checkpoint must not leave the sampler child running
            runner.load_state_dict(load_checkpoint(ckpt))
        except BaseException:
            runner.shutdown()
            raise
        log(f"resumed {ckpt} at epoch {runner.epoch}/{spec.epochs}")
    elif init is not None:
        from safex.orchestration.transfer import apply_init

        try:
            apply_init(runner, init)
        except BaseException:
            runner.shutdown()
            raise
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "spec.json").write_text(json.dumps(spec.as_dict(), indent=2) + "\n")
    log(f"training {spec.algo} on {spec.env} (seed {spec.seed}): {spec.epochs} epochs of "
        f"{spec.steps_per_epoch} steps, {spec.envs_per_worker} envs")
    try:
        while not runner.done:
            metrics = runner.run_epoch()
            log(format_epoch(metrics, spec.epochs))
            if runner.done or runner.epoch % checkpoint_every == 0:
                save_checkpoint(ckpt, runner.state_dict())
                _write_progress(out_dir, runner)
    finally:
        runner.shutdown()
    log(f"done: checkpoint {ckpt}")
    return runner


def _write_progress(out_dir: pathlib.Path, runner: TrialRunner) -> None:
    """progress.jsonl: one metrics dict per epoch (NaN written as null)."""
    lines = [json.dumps({k: (None if isinstance(v, float) and math.isnan(v) else v)
                         for k, v in m.items()}) for m in runner.history]
    tmp = out_dir / "progress.jsonl.tmp"
    tmp.write_text("\n".join(lines) + "\n")
    tmp.replace(out_dir / "progress.jsonl")


if __name__ == "__main__":  # pragma: no cover
    sys.exit("use `safex train`")
