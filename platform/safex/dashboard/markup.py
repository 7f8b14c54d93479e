"""HTML pieces shared by the page's sections: escaping, numbers, tables, chart rows.

A `Section` is what every view returns: its HTML and the charts in it, so the report can
both inline the charts and log the same figures to MLflow.
"""

from __future__ import annotations

import html
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import pandas as pd

from safex.dashboard.figures import Chart, format_number
from safex.dashboard.render import chart_svg

__all__ = ["Section", "charts_row", "esc", "fmt", "table"]


@dataclass
class Section:
    """One `<h2>` part of the page: id (its anchor), heading, body HTML, its charts."""

    id: str
    heading: str
    body: str
    charts: list[Chart] = field(default_factory=list)

    def html(self) -> str:
        return f'<h2 id="{esc(self.id)}">{esc(self.heading)}</h2>\n{self.body}'


def esc(text: object) -> str:
    return html.escape(str(text), quote=True)


def fmt(value: Any) -> str:
    """A table cell: yes/no, 3 decimals below 1000, compact (1.5M) above, — for missing."""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if value is None or value is pd.NA:
        return "—"
    if isinstance(value, float | int):
        if isinstance(value, float) and not math.isfinite(value):
            return "—"
        if isinstance(value, float) and abs(value) < 1000:
            return f"{value:.3f}"
        return format_number(float(value))
    return str(value)


def table(df: pd.DataFrame, columns: Sequence[tuple[str, str]], cls: str) -> str:
    """A plain HTML table; `spread_<col>` columns, when present, are shown as ± values."""
    cols = [(c, h) for c, h in columns if c in df.columns]
    head = "".join(f"<th>{esc(h)}</th>" for _, h in cols)
    rows = []
    for _, row in df.iterrows():
        cells = []
        for c, _h in cols:
            text = esc(fmt(row[c]))
            spread = row.get(f"spread_{c}")
            if isinstance(spread, float) and math.isfinite(spread):
                text += f' <span class="spread">± {spread:.3f}</span>'
            cells.append(f"<td>{text}</td>")
        rows.append(f'<tr class="row">{"".join(cells)}</tr>')
    return (f'<table class="{esc(cls)}"><thead><tr>{head}</tr></thead>'
            f'<tbody>{"".join(rows)}</tbody></table>')


def charts_row(charts: Sequence[Chart]) -> str:
    """Charts side by side, wrapping on narrow screens."""
    return f'<div class="charts">{"".join(chart_svg(c) for c in charts)}</div>'
