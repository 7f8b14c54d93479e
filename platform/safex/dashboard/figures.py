"""Matplotlib figures of the dashboard, built from tidy data frames.

Every builder returns a `matplotlib.figure.Figure` made directly (never through pyplot, so
no figure is registered in global state and none leaks between reports or tests) on the
Agg canvas. The same object is rendered twice: to inline SVG for the offline page
(`safex.dashboard.render`) and to PNG in the MLflow run (`MlflowClient.log_figure`).
Builders take plain frames so tests can check what is plotted against the store.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter

__all__ = ["PALETTE", "REF_COLOR", "Chart", "RefLine", "band_figure", "bar_figure",
           "color_map", "format_number", "panels_figure", "scatter_figure",
           "trajectory_figure"]

# Colour-blind-friendly (Okabe-Ito + extras): a series keeps one colour across all charts.
PALETTE = ("#0072B2", "#E69F00", "#009E73", "#CC79A7", "#56B4E9", "#D55E00", "#F0E442",
           "#000000", "#7F7F7F", "#8C564B")
REF_COLOR = "#d62728"
BAND_ALPHA = 0.18
SMALL = (3.7, 2.8)  # inches: four charts fit side by side on a laptop screen
# Small type, no interactive backend; applied while a figure is built (rc values are read
# when artists are created) and restored afterwards.
STYLE = {"font.size": 7.5, "axes.titlesize": 8.5, "axes.labelsize": 7.5,
         "xtick.labelsize": 7, "ytick.labelsize": 7, "legend.fontsize": 6.5,
         "legend.frameon": False, "axes.spines.top": False, "axes.spines.right": False,
         "axes.grid": True, "grid.color": "#eeeeee", "grid.linewidth": 0.6,
         "lines.linewidth": 1.5, "font.family": "sans-serif",
         "font.sans-serif": ["DejaVu Sans"]}


@dataclass(frozen=True)
class RefLine:
    """A dashed horizontal target line (cost limit d, or d/T for cost rates)."""

    y: float
    label: str


@dataclass(frozen=True)
class Chart:
    """One figure of the page: `slug` names its PNG in MLflow and its SVG ids on the page;
    `title` is the SVG's accessible <title>; `kind` becomes a CSS class (chart-line...)."""

    slug: str
    title: str
    figure: Figure
    kind: str = "line"


def format_number(v: float) -> str:
    """Compact numbers (1.5M, 200k, 0.025) so env-step axes and tables stay readable."""
    if not math.isfinite(v):
        return "—"
    a = abs(v)
    if a >= 1e6:
        return f"{v / 1e6:.3g}M"
    if a >= 1e4:
        return f"{v / 1e3:.3g}k"
    if a == 0:
        return "0"
    if a < 1e-3:
        return f"{v:.1e}"
    return f"{v:.4g}"


def color_map(names: Sequence[str]) -> dict[str, str]:
    """A stable colour per name by its position in the sorted distinct names."""
    return {n: PALETTE[i % len(PALETTE)] for i, n in enumerate(sorted(set(names)))}


@contextmanager
def _styled() -> Iterator[None]:
    with matplotlib.rc_context(STYLE):
        yield


def _figure(size: tuple[float, float] = SMALL, rows: int = 1,
            sharex: bool = False) -> tuple[Figure, list[Axes]]:
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)  # Agg explicitly: PNG for MLflow; savefig picks SVG by format
    axes = fig.subplots(rows, 1, sharex=sharex, squeeze=False)[:, 0]
    return fig, list(axes)


def _compact_axes(ax: Axes) -> None:
    fmt = FuncFormatter(lambda v, _pos: format_number(float(v)))
    ax.xaxis.set_major_formatter(fmt)
    ax.yaxis.set_major_formatter(fmt)


def _no_data(ax: Axes) -> None:
    ax.text(0.5, 0.5, "no data", transform=ax.transAxes, ha="center", va="center",
            color="#777777")


def _refs(ax: Axes, refs: Sequence[RefLine]) -> None:
    for ref in refs:
        if math.isfinite(ref.y):
            ax.axhline(ref.y, color=REF_COLOR, linestyle=(0, (6, 4)), linewidth=1.2,
                       label=ref.label, gid="ref-line")


def _need(frame: pd.DataFrame, columns: Sequence[str], what: str) -> None:
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise ValueError(f"{what}: the frame lacks column(s) {', '.join(missing)}; "
                         f"it has {', '.join(map(str, frame.columns)) or 'none'}")


def band_figure(frame: pd.DataFrame, *, title: str, x_label: str, y_label: str,
                center: str = "mean", lo: str | None = "lo", hi: str | None = "hi",
                x: str = "x", series: str = "series", colors: Mapping[str, str] | None = None,
                refs: Sequence[RefLine] = (), dashed: Sequence[str] = (),
                order: Sequence[str] | None = None) -> Figure:
    """One line per series (`center` against `x`) with a shaded band from `lo` to `hi`.

    The learning curves (seed mean ± 1 std) and the chapter-3 medians (interquartile band)
    are both this chart; the caller decides what centre and band mean. Each line carries
    its series name as label, each band the label "<series> band", so tests can find them.
    A NaN point breaks the line (matplotlib leaves a gap) instead of dropping to zero.
    """
    _need(frame, [c for c in (x, center, lo, hi, series) if c], "band_figure")
    names = list(order) if order is not None else sorted(frame[series].unique())
    colors = dict(colors or color_map(names))
    with _styled():
        fig, (ax,) = _figure()
        for name in names:
            part = frame[frame[series] == name].sort_values(x)
            if part.empty:
                continue
            color = colors.get(name, PALETTE[len(colors) % len(PALETTE)])
            xs = part[x].to_numpy(float)
            if lo and hi:
                ax.fill_between(xs, part[lo].to_numpy(float), part[hi].to_numpy(float),
                                color=color, alpha=BAND_ALPHA, linewidth=0,
                                label=f"{name} band")
            ax.plot(xs, part[center].to_numpy(float), color=color, label=name,
                    linestyle="--" if name in dashed else "-",
                    marker="o" if len(part) == 1 else None, markersize=3)
        if frame.empty:
            _no_data(ax)
        _refs(ax, refs)
        _compact_axes(ax)
        ax.set(title=title, xlabel=x_label, ylabel=y_label)
        _legend(ax)
    return fig


def _legend(ax: Axes) -> None:
    """Legend of lines only (bands share their line's colour), below a crowded plot."""
    handles = [h for h, lab in zip(*ax.get_legend_handles_labels(), strict=True)
               if not lab.endswith(" band")]
    if handles:
        ax.legend(handles=handles, loc="best")


def scatter_figure(frame: pd.DataFrame, *, title: str, x_label: str, y_label: str,
                   colors: Mapping[str, str] | None = None) -> Figure:
    """Labelled points coloured by `group` (columns x, y, label, group): the Pareto plot."""
    _need(frame, ("x", "y", "label", "group"), "scatter_figure")
    groups = sorted(frame["group"].unique())
    colors = dict(colors or color_map(groups))
    with _styled():
        fig, (ax,) = _figure((6.0, 4.2))
        for group in groups:
            part = frame[frame["group"] == group]
            ax.scatter(part["x"], part["y"], s=22, color=colors.get(group), label=group,
                       zorder=3)
            for row in part.itertuples():
                if math.isfinite(row.x) and math.isfinite(row.y):
                    ax.annotate(str(row.label), (row.x, row.y), textcoords="offset points",
                                xytext=(4, 4), fontsize=6.5)
        if frame.empty:
            _no_data(ax)
        if not frame.empty and (frame["x"] >= 0).all():
            ax.set_xlim(left=0)  # C_FOM >= 0: never a negative axis
        _compact_axes(ax)
        ax.set(title=title, xlabel=x_label, ylabel=y_label)
        if groups:
            ax.legend(loc="best")
    return fig


def bar_figure(frame: pd.DataFrame, *, title: str, y_label: str,
               colors: Mapping[str, str] | None = None) -> Figure:
    """One bar per `label` of height `value`, with an `err` whisker when given."""
    _need(frame, ("label", "value"), "bar_figure")
    colors = dict(colors or color_map(frame["label"].tolist()))
    with _styled():
        fig, (ax,) = _figure()
        labels = frame["label"].astype(str).tolist()
        err = frame["err"].to_numpy(float) if "err" in frame else None
        ax.bar(range(len(labels)), frame["value"].to_numpy(float), yerr=err, capsize=3,
               color=[colors.get(lab, PALETTE[0]) for lab in labels])
        ax.set_xticks(range(len(labels)), labels, rotation=30, ha="right")
        ax.grid(axis="x", visible=False)
        if frame.empty:
            _no_data(ax)
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _p: format_number(float(v))))
        ax.set(title=title, ylabel=y_label)
    return fig


def panels_figure(panels: Sequence[tuple[pd.DataFrame, str]], *, title: str,
                  x_label: str) -> Figure:
    """Stacked panels sharing x, each one `y` against `x` (one run's per-iteration
    diagnostics, whose scales differ: log-probabilities, accuracies, counts)."""
    with _styled():
        fig, axes = _figure((SMALL[0], 1.3 + 1.0 * len(panels)), rows=max(len(panels), 1),
                            sharex=True)
        for ax, (frame, y_label) in zip(axes, panels, strict=False):
            _need(frame, ("x", "y"), "panels_figure")
            part = frame.sort_values("x")
            ax.plot(part["x"].to_numpy(float), part["y"].to_numpy(float), color=PALETTE[0],
                    label=y_label)
            if part.empty:
                _no_data(ax)
            _compact_axes(ax)
            ax.set_ylabel(y_label)
        axes[-1].set_xlabel(x_label)
        fig.suptitle(title, fontsize=STYLE["axes.titlesize"])
    return fig


def trajectory_figure(traces: Mapping[str, Sequence[Sequence[float]]], *,
                      title: str) -> Figure:
    """Every context's x-y path in one plane, start marked; colours from a continuous
    map when there are more contexts than the palette has colours (K up to 64)."""
    with _styled():
        fig, (ax,) = _figure((SMALL[0], SMALL[0]))
        names = sorted(traces, key=_context_order)
        cmap: Callable[[float], Any] = matplotlib.colormaps["viridis"]
        for i, name in enumerate(names):
            xy = np.asarray(traces[name], dtype=float).reshape(-1, 2)
            color = (PALETTE[i] if len(names) <= len(PALETTE)
                     else cmap(i / max(len(names) - 1, 1)))
            ax.plot(xy[:, 0], xy[:, 1], color=color, linewidth=1.0, label=f"c = {name}")
            if len(xy):
                ax.plot(xy[:1, 0], xy[:1, 1], "o", color=color, markersize=2.5)
        if not names:
            _no_data(ax)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set(title=title, xlabel="x", ylabel="y")
        if 0 < len(names) <= len(PALETTE):
            ax.legend(loc="best")
    return fig


def _context_order(name: str) -> tuple[int, str]:
    return (int(name), name) if name.isdigit() else (1 << 30, name)
