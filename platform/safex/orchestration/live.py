"""`safex submit`'s live view in a terminal: one row per running trial and an overall bar.

In a TTY the driver shows, redrawn in place (``rich.live``), each running trial's epoch,
steps/s, return, cost against the limit d and λ, above a bar of env steps with the counts
and the ETA of the plain progress line. Anywhere else (CI, ``nohup``, a pipe) it prints that
plain line, as `ProgressCallback` always did; `progress_callback` picks.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from typing import Any, TextIO

from ray import tune
from rich.console import Console, Group
from rich.live import Live
from rich.progress_bar import ProgressBar
from rich.table import Table
from rich.text import Text

from safex.orchestration.callbacks import ProgressCallback, safex_trial_id


def _num(value: Any, fmt: str) -> str:
    try:
        number = float(value)
    except (TypeError, ValueError):
        return "-"
    return format(number, fmt) if math.isfinite(number) else "-"


class LiveView(ProgressCallback):
    """The live table; finished and failed trials leave it with one printed line each."""

    def __init__(self, total_steps: int, epochs: Mapping[str, int],
                 cost_limit: float | None = None, console: Console | None = None) -> None:
        self.console = console or Console(stderr=True)
        super().__init__(total_steps, write=self._say, every_s=0.0)
        self.epochs = dict(epochs)
        self.cost_limit = cost_limit
        self.rows: dict[str, dict[str, Any]] = {}
        self.trials: list[Any] = []
        self._live: Live | None = None

    def _say(self, line: str) -> None:
        """A line above the live table ("[safex]" is text here, not rich markup)."""
        self.console.print(line, markup=False, highlight=False)

    def render(self) -> Group:
        table = Table(expand=False, pad_edge=False, header_style="bold")
        for name, justify in (("trial", "left"), ("epoch", "right"), ("steps/s", "right"),
                              ("return", "right"), ("cost" + (f" (d={self.cost_limit:g})"
                                                              if self.cost_limit is not None
                                                              else ""), "right"),
                              ("λ", "right")):
            table.add_column(name, justify=justify)  # type: ignore[arg-type]
        for tid, row in self.rows.items():
            cost = _num(row.get("train/ep_cost"), ".1f")
            over = (self.cost_limit is not None and cost != "-"
                    and float(cost) > self.cost_limit)
            table.add_row(tid, f"{int(row['epoch']) + 1}/{self.epochs.get(tid, '?')}",
                          _num(row.get("perf/sps"), ",.0f"), _num(row.get("train/ep_ret"), ".2f"),
                          Text(cost, style="red" if over else ""),
                          _num(row.get("lagrange/lambda"), ".3f"))
        line = self._line(self.trials).removeprefix("[safex] ")  # first: it counts resumed trials
        done = sum(self.steps.values())
        bar = ProgressBar(total=max(self.total_steps, 1), completed=min(done, self.total_steps),
                          width=40)
        footer = Table.grid(padding=(0, 1))
        footer.add_row(bar, Text(line))
        return Group(table, footer)

    def _refresh(self) -> None:
        if self._live is not None:
            self._live.update(self.render(), refresh=True)

    def setup(self, **info: Any) -> None:
        self._live = Live(self.render(), console=self.console, refresh_per_second=2,
                          transient=False)
        self._live.start()

    def on_step_begin(self, iteration: int, trials: list[Any], **info: Any) -> None:
        self.trials = trials

    def on_step_end(self, iteration: int, trials: list[Any], **info: Any) -> None:
        super().on_step_end(iteration=iteration, trials=trials, **info)
        self.trials = trials

    def on_trial_result(self, iteration: int, trials: list[Any], trial: Any,
                        result: dict[str, Any], **info: Any) -> None:
        self.trials = trials
        if "epoch" not in result:
            return
        self.steps[safex_trial_id(trial)] = float(result.get("time/env_steps", 0.0))
        if result.get("perf/sps"):
            self.rates[safex_trial_id(trial)] = float(result["perf/sps"])
        self.rows[safex_trial_id(trial)] = dict(result)
        self._refresh()

    def on_trial_complete(self, iteration: int, trials: list[Any], trial: Any,
                          **info: Any) -> None:
        self.trials = trials
        self.rows.pop(safex_trial_id(trial), None)
        self._say(f"[safex] finished {safex_trial_id(trial)}")
        self._refresh()

    def on_trial_error(self, iteration: int, trials: list[Any], trial: Any, **info: Any) -> None:
        self.rows.pop(safex_trial_id(trial), None)
        super().on_trial_error(iteration=iteration, trials=trials, trial=trial, **info)
        self._refresh()

    def on_experiment_end(self, trials: list[Any], **info: Any) -> None:
        self.trials = trials
        self._status = dict(self._last_seen)
        if self._live is not None:
            self._live.update(self.render(), refresh=True)
            self._live.stop()
            self._live = None


def progress_callback(total_steps: int, epochs: Mapping[str, int], cost_limit: float | None,
                      stream: TextIO | None = None, live: bool | None = None,
                      write: Any = None) -> tune.Callback:
    """The live table on a terminal (``live=None``: when ``stream`` is a TTY), else the plain
    progress line."""
    stream = stream or sys.stderr
    if live is None:
        live = stream.isatty()
    if live:
        return LiveView(total_steps, epochs, cost_limit, Console(file=stream))
    return ProgressCallback(total_steps, write=write)
