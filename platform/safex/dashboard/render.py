"""A matplotlib figure as an inline `<svg>` element of the offline page.

Matplotlib writes a standalone SVG document; inlining it needs four fixes. The XML prolog
and DOCTYPE go. Ids (`figure_1`, clip paths, markers) repeat in every figure, so each
figure's ids and the `#id` references to them get the chart's own prefix. The stylesheet
matplotlib puts inside (`*{...}`) would apply to the whole page, so it is scoped to the
chart. The root gets `class="chart chart-KIND"` and a `<title>` (tests and screen readers
identify charts by it). Text stays `<text>` in a generic sans-serif font (selectable,
searchable, no font files); `url(#...)` and `href="#..."` only point inside the chart.
"""

from __future__ import annotations

import html
import io
import re

import matplotlib

from safex.dashboard.figures import Chart

__all__ = ["chart_svg", "figure_svg"]

# Text as <text> (no glyph paths), DejaVu Sans then the browser's generic sans-serif;
# a fixed hash salt so the same data gives the same page.
_SVG_RC = {"svg.fonttype": "none", "svg.hashsalt": "safex-dashboard", "svg.image_inline": True,
           "font.sans-serif": ["DejaVu Sans"]}
_NO_METADATA = {"Creator": None, "Date": None, "Format": None, "Type": None}
_ID = re.compile(r'\bid="([^"]+)"')
_REF = re.compile(r'(url\(#|href="#)([^")]+)')


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_-]+", "-", text).strip("-") or "chart"


def figure_svg(figure: matplotlib.figure.Figure, *, title: str, prefix: str,
               kind: str = "line") -> str:
    """The `<svg class="chart ...">` markup of one figure; ids prefixed with `prefix`.

    Freezes the figure's layout (its layout engine becomes "none") once drawn.
    """
    buf = io.StringIO()
    with matplotlib.rc_context(_SVG_RC):
        figure.savefig(buf, format="svg", metadata=_NO_METADATA)
    # The constrained layout is solved now; freeze it so the PNG for MLflow does not
    # solve it again (about half of a figure's drawing time).
    figure.set_layout_engine("none")
    text = buf.getvalue()
    start = text.find("<svg")
    if start < 0:
        raise ValueError("matplotlib wrote no <svg> element")
    text = text[start:]
    pre = _slug(prefix) + "-"
    ids = set(_ID.findall(text))
    text = _ID.sub(lambda m: f'id="{pre}{m.group(1)}"', text)
    text = _REF.sub(lambda m: m.group(1) + (pre + m.group(2) if m.group(2) in ids
                                            else m.group(2)), text)
    text = text.replace("<style type=\"text/css\">*{", f"<style type=\"text/css\">#{pre}root *{{",
                        1)
    head_end = text.index(">") + 1
    head = text[:head_end].replace("<svg ", f'<svg class="chart chart-{_slug(kind)}" '
                                   f'id="{pre}root" role="img" ', 1)
    return f"{head}\n<title>{html.escape(title, quote=False)}</title>{text[head_end:]}"


def chart_svg(chart: Chart) -> str:
    """`figure_svg` of a dashboard chart, prefixed by its (page-unique) slug."""
    return figure_svg(chart.figure, title=chart.title, prefix=chart.slug, kind=chart.kind)
