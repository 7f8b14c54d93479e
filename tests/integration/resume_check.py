"""One check for "a resumed run continues bit for bit", shared by the loop's tests."""

from __future__ import annotations

import pathlib

from safex.config.trial import TrialSpec
from safex.core.checkpoint import load_checkpoint, save_checkpoint
from safex.orchestration.trial import TrialRunner


def without_perf(metrics: dict[str, float]) -> dict[str, float]:
    return {k: v for k, v in metrics.items() if not k.startswith("perf/")}


def resumed_after(spec: TrialSpec, epochs: int, tmp_path: pathlib.Path) -> TrialRunner:
    """A runner that trained `epochs` epochs, was checkpointed, dropped and restored from
    the file; the caller runs the next epoch and compares it with an uninterrupted run."""
    interrupted = TrialRunner(spec)
    for _ in range(epochs):
        interrupted.run_epoch()
    save_checkpoint(tmp_path / "resume.pt", interrupted.state_dict())
    interrupted.shutdown()
    resumed = TrialRunner(spec)
    resumed.load_state_dict(load_checkpoint(tmp_path / "resume.pt"))
    return resumed
