"""Stop cleanly on Ctrl-C / SIGTERM: every trial at its next safe point, resumable exactly.

A safe point is the end of an epoch with a checkpoint: nothing trained so far is lost and
the MLflow writer has logged exactly the epochs that checkpoint covers. The first signal
raises a flag (a tiny named actor) that each trial reads after every epoch: a trial that
sees it checkpoints that epoch, reports it and goes idle; a trial that starts while the
flag is up reports at once without training. When every running trial is at its safe
point (or ``STOP_GRACE_S`` has passed) the driver ends the Tune run the way Tune's own
interrupt does (its SIGUSR1 handler), which saves the experiment state with those trials
still RUNNING, so ``Tuner.restore`` continues them. A second signal ends the run at once
(trials resume from their last periodic checkpoint); a third raises KeyboardInterrupt.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import ray
from ray import tune

STOP_KEY = "safex_stop"  # in a trial's report: it is at its safe point and idles
STOP_GRACE_S = float(os.environ.get("SAFEX_STOP_GRACE_S", "600"))
SIGNAL_NAMES = {signal.SIGINT: "SIGINT (Ctrl-C)", signal.SIGTERM: "SIGTERM"}


@ray.remote(num_cpus=0)
class StopFlag:
    """Raised once by the driver, read by every trial after each epoch."""

    def __init__(self) -> None:
        self.raised = False

    def raise_flag(self) -> None:
        self.raised = True

    def is_raised(self) -> bool:
        return self.raised


def stop_flag_name(submission_id: str) -> str:
    return f"safex-stop-{submission_id}"


def find_stop_flag(submission_id: str | None) -> Any:
    """The submission's flag, as seen from a trial; None outside a `safex submit` driver."""
    if not submission_id:
        return None
    try:
        return ray.get_actor(stop_flag_name(submission_id))
    except ValueError:
        return None


def flag_raised(flag: Any) -> bool:
    return flag is not None and bool(ray.get(flag.is_raised.remote()))


def exit_code(signum: int | None) -> int:
    """The shell's convention: 128 + the signal number (130 for SIGINT, 143 for SIGTERM)."""
    return 0 if signum is None else 128 + int(signum)


class SweepInterrupt(tune.Callback):
    """The driver side: signal handlers, the stop flag, and when to end the Tune run."""

    def __init__(self, submission_id: str, write: Callable[[str], None],
                 grace_s: float = STOP_GRACE_S) -> None:
        self.flag = StopFlag.options(name=stop_flag_name(submission_id)).remote()
        self.write = write
        self.grace_s = grace_s
        self.signum: int | None = None
        self.count = 0
        self.statuses: dict[str, str] = {}
        self.at_safe_point: set[str] = set()
        self._checkpointing: set[str] = set()
        self._deadline: float | None = None
        self._told = 0
        self._tune_running = False
        self._tune_stopped = False

    # ------------------------------------------------------------------ signals
    @contextlib.contextmanager
    def handling_signals(self) -> Iterator[None]:
        """Our handler for SIGINT and SIGTERM while the block runs (main thread only:
        elsewhere Python cannot install handlers and the caller keeps its own)."""
        if threading.current_thread() is not threading.main_thread():
            yield
            return
        signals = (signal.SIGINT, signal.SIGTERM)
        previous = {s: signal.getsignal(s) for s in signals}
        for s in signals:
            signal.signal(s, self._on_signal)
        try:
            yield
        finally:
            for s, handler in previous.items():
                signal.signal(s, handler)

    def _on_signal(self, signum: int, frame: Any) -> None:
        # Only state changes here: printing or calling Ray from a handler can deadlock.
        self.count += 1
        if self.signum is None:
            self.signum = signum
        if self.count == 2:
            self._stop_tune()
        elif self.count > 2:
            raise KeyboardInterrupt

    def _stop_tune(self) -> None:
        """End the Tune loop through its own interrupt (SIGUSR1, registered by tune.run
        before any callback runs), so it saves its state for `Tuner.restore`."""
        if self._tune_running and not self._tune_stopped:
            self._tune_stopped = True
            os.kill(os.getpid(), signal.SIGUSR1)

    @property
    def interrupted(self) -> bool:
        return self.signum is not None

    # ------------------------------------------------------------------ Tune hooks
    def setup(self, **info: Any) -> None:
        self._tune_running = True
        if self.count >= 2:
            self._stop_tune()

    def _seen(self, trials: list[Any]) -> None:
        for t in trials:
            self.statuses[str(t.config["plan"]["trial_id"])] = str(t.status)

    def on_trial_start(self, iteration: int, trials: list[Any], trial: Any,
                       **info: Any) -> None:
        self._seen(trials)

    def on_trial_result(self, iteration: int, trials: list[Any], trial: Any,
                        result: dict[str, Any], **info: Any) -> None:
        self._seen(trials)
        if result.get(STOP_KEY):
            tid = str(trial.config["plan"]["trial_id"])
            if "epoch" in result:  # safe once Tune has registered its checkpoint
                self._checkpointing.add(tid)
            else:  # started while stopping: nothing to keep
                self.at_safe_point.add(tid)

    def on_checkpoint(self, iteration: int, trials: list[Any], trial: Any, checkpoint: Any,
                      **info: Any) -> None:
        # Tune processes a reported checkpoint a step after its result: only now is it
        # the trial's restore point (and the MLflow writer has logged up to it).
        tid = str(trial.config["plan"]["trial_id"])
        if tid in self._checkpointing:
            self.at_safe_point.add(tid)

    def on_trial_complete(self, iteration: int, trials: list[Any], trial: Any,
                          **info: Any) -> None:
        self._seen(trials)

    def on_trial_error(self, iteration: int, trials: list[Any], trial: Any,
                       **info: Any) -> None:
        self._seen(trials)

    def on_step_begin(self, iteration: int, trials: list[Any], **info: Any) -> None:
        self._seen(trials)

    def _tell_now(self) -> None:
        if self.count >= 2 and self._told < 2:
            self._told = 2
            self.write("[safex] stopping now; trials resume from their last checkpoints")

    def on_experiment_end(self, trials: list[Any], **info: Any) -> None:
        self._tell_now()

    def on_step_end(self, iteration: int, trials: list[Any], **info: Any) -> None:
        self._seen(trials)
        self._tell_now()
        if not self.interrupted or self._tune_stopped:
            return
        name = SIGNAL_NAMES.get(self.signum, f"signal {self.signum}")  # type: ignore[call-overload]
        if self._deadline is None:
            self.flag.raise_flag.remote()
            self._deadline = time.monotonic() + self.grace_s
        running = {tid for tid, status in self.statuses.items() if status == "RUNNING"}
        waiting = running - self.at_safe_point
        if self._told == 0:
            self._told = 1
            self.write(f"[safex] {name}: stopping each running trial at the end of its "
                       f"current epoch, with a checkpoint ({len(waiting)} to wait for); "
                       "send it again to stop at once")
        if not waiting or time.monotonic() > self._deadline:
            if waiting:
                self.write(f"[safex] {len(waiting)} trials did not reach a checkpoint within "
                           f"{self.grace_s:g} s; they resume from their last one")
            self._stop_tune()

    def outcome(self) -> dict[str, list[str]]:
        """Trial ids by what happened: finished, failed, stopped (had started), pending."""
        groups: dict[str, list[str]] = {"finished": [], "failed": [], "stopped": [],
                                        "pending": []}
        kinds = {"TERMINATED": "finished", "ERROR": "failed", "PENDING": "pending"}
        for tid, status in self.statuses.items():
            groups[kinds.get(status, "stopped")].append(tid)
        return groups
