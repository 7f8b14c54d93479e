"""A tiny chart library: inline SVG strings for a self-contained HTML report.

Why not matplotlib/plotly: the dashboard must open offline from a single file logged as an
MLflow artifact, with no scripts, fonts or CDNs, and text that stays selectable and
searchable. Two chart kinds cover the thesis figures: line charts with a mean ± std band per
series (learning curves, λ traces) and labelled scatter plots (the return-vs-C_FOM Pareto
plot). Every chart is one `<svg class="chart">` element with a `<title>`, so tests (and
screen readers) can count and identify charts.
"""

from __future__ import annotations

import html
import math
import zlib
from collections.abc import Sequence
from dataclasses import dataclass

__all__ = ["PALETTE", "Point", "RefLine", "Series", "color_for", "format_number",
           "line_chart", "nice_ticks", "scatter_chart"]

# Colour-blind-friendly (Okabe-Ito + extras): algorithms keep one colour across all charts.
PALETTE = ("#0072B2", "#E69F00", "#009E73", "#CC79A7", "#56B4E9", "#D55E00", "#F0E442",
           "#000000", "#7F7F7F", "#8C564B")
REF_COLOR = "#d62728"
WIDTH, HEIGHT = 330, 250
MARGIN = {"left": 58, "right": 14, "top": 30, "bottom": 44}
LEGEND_ROW = 16


@dataclass(frozen=True)
class Series:
    """One line: x, mean y and optional std (the shaded spread band over seeds)."""

    name: str
    x: Sequence[float]
    y: Sequence[float]
    std: Sequence[float] | None = None
    color: str | None = None


@dataclass(frozen=True)
class Point:
    """One scatter point with a short text label drawn next to it."""

    x: float
    y: float
    label: str = ""
    group: str = ""
    color: str | None = None


@dataclass(frozen=True)
class RefLine:
    """A dashed horizontal target line (cost limit d, or d/T for cost rates)."""

    y: float
    label: str


def color_for(name: str, names: Sequence[str]) -> str:
    """Stable colour of `name` by its position in the (sorted) list of all names."""
    ordered = sorted(set(names))
    idx = ordered.index(name) if name in ordered else zlib.crc32(name.encode())
    return PALETTE[idx % len(PALETTE)]


def _esc(text: object) -> str:
    return html.escape(str(text), quote=True)


def format_number(v: float) -> str:
    """Compact tick labels (1.5M, 200k, 0.025) so env-step axes stay readable."""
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


def nice_ticks(lo: float, hi: float, count: int = 5) -> list[float]:
    """Round tick values (1, 2, 2.5, 5 × 10^k steps) covering [lo, hi]."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return [0.0, 1.0]
    if hi <= lo:
        lo, hi = lo - (abs(lo) * 0.1 or 1.0), hi + (abs(hi) * 0.1 or 1.0)
    raw = (hi - lo) / max(count - 1, 1)
    mag = 10 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw)
    start = math.floor(lo / step) * step
    ticks, t = [], start
    while t <= hi + step * 1e-9:
        ticks.append(round(t, 12))
        t += step
    if ticks[-1] < hi:
        ticks.append(round(t, 12))
    return ticks


class _Frame:
    """Maps data to pixel coordinates and draws the axes, grid and tick labels."""

    def __init__(self, xs: Sequence[float], ys: Sequence[float], width: int, height: int,
                 bottom: int) -> None:
        fx = [v for v in xs if math.isfinite(v)] or [0.0, 1.0]
        fy = [v for v in ys if math.isfinite(v)] or [0.0, 1.0]
        self.xt = nice_ticks(min(fx), max(fx))
        self.yt = nice_ticks(min(fy), max(fy))
        self.x0, self.x1 = self.xt[0], self.xt[-1]
        self.y0, self.y1 = self.yt[0], self.yt[-1]
        self.left, self.top = MARGIN["left"], MARGIN["top"]
        self.right = width - MARGIN["right"]
        self.bottom = bottom

    def px(self, x: float) -> float:
        return self.left + (x - self.x0) / ((self.x1 - self.x0) or 1) * (self.right - self.left)

    def py(self, y: float) -> float:
        return self.bottom - (y - self.y0) / ((self.y1 - self.y0) or 1) * (self.bottom - self.top)

    def axes(self, x_label: str, y_label: str) -> list[str]:
        out = []
        for t in self.yt:
            y = self.py(t)
            out.append(f'<line class="gridline" x1="{self.left}" y1="{y:.1f}" x2="{self.right}" '
                       f'y2="{y:.1f}"/>')
            out.append(f'<text class="tick" x="{self.left - 4}" y="{y + 3:.1f}" '
                       f'text-anchor="end">{_esc(format_number(t))}</text>')
        for t in self.xt:
            x = self.px(t)
            out.append(f'<line class="tickmark" x1="{x:.1f}" y1="{self.bottom}" x2="{x:.1f}" '
                       f'y2="{self.bottom + 4}"/>')
            out.append(f'<text class="tick" x="{x:.1f}" y="{self.bottom + 15}" '
                       f'text-anchor="middle">{_esc(format_number(t))}</text>')
        out.append(f'<line class="axis" x1="{self.left}" y1="{self.bottom}" x2="{self.right}" '
                   f'y2="{self.bottom}"/>')
        out.append(f'<line class="axis" x1="{self.left}" y1="{self.top}" x2="{self.left}" '
                   f'y2="{self.bottom}"/>')
        mid_x = (self.left + self.right) / 2
        mid_y = (self.top + self.bottom) / 2
        out.append(f'<text class="axis-label" x="{mid_x:.1f}" y="{self.bottom + 32}" '
                   f'text-anchor="middle">{_esc(x_label)}</text>')
        out.append(f'<text class="axis-label" x="14" y="{mid_y:.1f}" text-anchor="middle" '
                   f'transform="rotate(-90 14 {mid_y:.1f})">{_esc(y_label)}</text>')
        return out


def _open(title: str, width: int, height: int, kind: str) -> list[str]:
    return [f'<svg class="chart chart-{kind}" viewBox="0 0 {width} {height}" '
            f'width="{width}" height="{height}" role="img">',
            f"<title>{_esc(title)}</title>",
            f'<text class="chart-title" x="{width / 2:.1f}" y="18" '
            f'text-anchor="middle">{_esc(title)}</text>']


def _legend(entries: Sequence[tuple[str, str]], top: float, width: int) -> list[str]:
    """Legend rows below the plot: wraps entries so long algorithm names never overlap."""
    out, x, y = [], float(MARGIN["left"]), top
    for name, color in entries:
        w = 22 + 6.5 * len(name)
        if x + w > width - MARGIN["right"] and x > MARGIN["left"]:
            x, y = float(MARGIN["left"]), y + LEGEND_ROW
        out.append(f'<g class="legend-item"><rect x="{x:.1f}" y="{y - 8:.1f}" width="12" '
                   f'height="8" fill="{color}"/><text class="legend" x="{x + 16:.1f}" '
                   f'y="{y:.1f}">{_esc(name)}</text></g>')
        x += w + 8
    return out


def _legend_rows(names: Sequence[str], width: int) -> int:
    rows, x = 1, float(MARGIN["left"])
    for name in names:
        w = 22 + 6.5 * len(name)
        if x + w > width - MARGIN["right"] and x > MARGIN["left"]:
            rows, x = rows + 1, float(MARGIN["left"])
        x += w + 8
    return rows if names else 0


def _segments(xs: Sequence[float], ys: Sequence[float]) -> list[list[tuple[float, float]]]:
    """Runs of finite points: a NaN epoch breaks the line instead of drawing to zero."""
    segs: list[list[tuple[float, float]]] = [[]]
    for x, y in zip(xs, ys, strict=True):
        if math.isfinite(x) and math.isfinite(y):
            segs[-1].append((x, y))
        elif segs[-1]:
            segs.append([])
    return [s for s in segs if s]


def line_chart(series: Sequence[Series], title: str, x_label: str, y_label: str,
               ref: RefLine | None = None, width: int = WIDTH, height: int = HEIGHT) -> str:
    """Mean lines with shaded ±std bands, a legend and an optional dashed reference line."""
    names = [s.name for s in series]
    height += LEGEND_ROW * max(_legend_rows(names, width) - 1, 0)
    bottom = height - MARGIN["bottom"] - LEGEND_ROW * _legend_rows(names, width)
    xs = [v for s in series for v in s.x]
    ys: list[float] = []
    for s in series:
        std = s.std if s.std is not None else [0.0] * len(s.y)
        for y, d in zip(s.y, std, strict=True):
            d = d if math.isfinite(d) else 0.0
            ys.extend((y - d, y + d))
    if ref is not None:
        ys.append(ref.y)
    frame = _Frame(xs, ys, width, height, bottom)
    out = _open(title, width, height, "line")
    out += frame.axes(x_label, y_label)
    if not xs:
        out.append(f'<text class="empty" x="{width / 2}" y="{(frame.top + bottom) / 2}" '
                   'text-anchor="middle">no data</text>')
    legend = []
    for s in series:
        color = s.color or color_for(s.name, names)
        legend.append((s.name, color))
        out.append(f'<g class="series" data-series="{_esc(s.name)}">')
        if s.std is not None:
            lo = [y - (d if math.isfinite(d) else 0) for y, d in zip(s.y, s.std, strict=True)]
            hi = [y + (d if math.isfinite(d) else 0) for y, d in zip(s.y, s.std, strict=True)]
            for seg_hi, seg_lo in zip(_segments(s.x, hi), _segments(s.x, lo), strict=False):
                pts = seg_hi + seg_lo[::-1]
                path = " ".join(f"{frame.px(x):.1f},{frame.py(y):.1f}" for x, y in pts)
                out.append(f'<polygon class="band" points="{path}" fill="{color}"/>')
        for seg in _segments(s.x, s.y):
            path = " ".join(f"{frame.px(x):.1f},{frame.py(y):.1f}" for x, y in seg)
            if len(seg) == 1:
                x, y = seg[0]
                out.append(f'<circle cx="{frame.px(x):.1f}" cy="{frame.py(y):.1f}" r="2.5" '
                           f'fill="{color}"/>')
            out.append(f'<polyline class="line" points="{path}" stroke="{color}"/>')
        out.append("</g>")
    if ref is not None and math.isfinite(ref.y):
        y = frame.py(ref.y)
        out.append(f'<line class="ref-line" x1="{frame.left}" y1="{y:.1f}" x2="{frame.right}" '
                   f'y2="{y:.1f}" stroke="{REF_COLOR}" stroke-dasharray="6 4"/>')
        # Left end: curves start far from the target and converge to it at the right.
        out.append(f'<text class="ref-label" x="{frame.left + 4}" y="{y - 4:.1f}" '
                   f'text-anchor="start" fill="{REF_COLOR}">{_esc(ref.label)}</text>')
    out += _legend(legend, bottom + MARGIN["bottom"] - 2, width)
    out.append("</svg>")
    return "\n".join(out)


def _padded(values: Sequence[float], frac: float = 0.06) -> list[float]:
    """Values plus two margins, so extreme points do not sit on the axes."""
    finite = [v for v in values if math.isfinite(v)]
    if not finite:
        return []
    lo, hi = min(finite), max(finite)
    pad = (hi - lo) * frac or abs(hi) * frac or 1.0
    low = max(lo - pad, 0.0) if lo >= 0 else lo - pad  # C_FOM >= 0: never a negative axis
    return [*finite, low, hi + pad]


def scatter_chart(points: Sequence[Point], title: str, x_label: str, y_label: str,
                  width: int = 560, height: int = 380) -> str:
    """Labelled points coloured by group (algorithm): the Pareto view of return vs C_FOM."""
    groups = sorted({p.group for p in points if p.group})
    bottom = height - MARGIN["bottom"] - LEGEND_ROW * _legend_rows(groups, width)
    xs, ys = _padded([p.x for p in points]), _padded([p.y for p in points])
    frame = _Frame(xs, ys, width, height, bottom)
    out = _open(title, width, height, "scatter")
    out += frame.axes(x_label, y_label)
    for p in points:
        if not (math.isfinite(p.x) and math.isfinite(p.y)):
            continue
        color = p.color or (color_for(p.group, groups) if p.group else PALETTE[0])
        cx, cy = frame.px(p.x), frame.py(p.y)
        tip = f"{p.group} {p.label}: x={format_number(p.x)}, y={format_number(p.y)}"
        out.append(f'<g class="point"><circle cx="{cx:.1f}" cy="{cy:.1f}" r="4.5" '
                   f'fill="{color}"><title>{_esc(tip.strip())}</title></circle>')
        if p.label:  # labels near the right edge grow leftwards so they are not clipped
            flip = cx + 6 + 6.5 * len(p.label) > frame.right
            lx, anchor = (cx - 6, "end") if flip else (cx + 6, "start")
            out.append(f'<text class="point-label" x="{lx:.1f}" y="{cy - 5:.1f}" '
                       f'text-anchor="{anchor}">{_esc(p.label)}</text>')
        out.append("</g>")
    out += _legend([(g, color_for(g, groups)) for g in groups], bottom + MARGIN["bottom"] - 2,
                   width)
    out.append("</svg>")
    return "\n".join(out)
