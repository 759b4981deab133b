"""Self-contained HTML reports: figures embedded as base64 PNG, tables from dicts. No external assets."""
from __future__ import annotations

import base64
import html
import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

__all__ = ["Section", "figure_to_data_uri", "table_html", "write_report"]


def figure_to_data_uri(fig, /, *, dpi: int = 110) -> str:
    """Render a matplotlib figure to a ``data:image/png;base64,...`` URI (and close it).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    dpi : int, keyword-only
        Resolution of the PNG.
    """
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight", metadata={"Software": None})
    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def table_html(rows: Sequence[Sequence], /, *, header: Sequence[str] | None = None, fmt: str = "{:.4g}") -> str:
    """An HTML table; floats formatted with ``fmt``; cells escaped.

    Parameters
    ----------
    rows : sequence of sequence
        Cells, row by row.
    header : sequence of str, keyword-only
        Column headings.
    fmt : str, keyword-only
        Format of float cells.
    """

    def cell(x):
        if isinstance(x, float):
            return html.escape(fmt.format(x))
        return html.escape(str(x))

    out = ["<table>"]
    if header:
        out.append("<tr>" + "".join(f"<th>{html.escape(str(h))}</th>" for h in header) + "</tr>")
    for r in rows:
        out.append("<tr>" + "".join(f"<td>{cell(c)}</td>" for c in r) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


@dataclass
class Section:
    """One report section: a heading, HTML paragraphs/tables, and figures (matplotlib Figure objects)."""

    heading: str
    body_html: str = ""
    figures: list = field(default_factory=list)
    captions: list = field(default_factory=list)


_CSS = """body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:0.5em 0}td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}
th{background:#eee}img{max-width:100%;border:1px solid #ddd}figure{margin:1em 0}figcaption{font-size:90%;color:#555}
.pass{color:#060;font-weight:bold}.fail{color:#a00;font-weight:bold}"""


#: Inline check run by the browser once the page has loaded: every ``<img>`` must have decoded (naturalWidth > 0).
#: It sets ``data-figures="ok"`` (or ``"failed"``) and ``data-figures-count`` on ``<body>`` — what the headless-
#: browser test reads from ``chromium --dump-dom``.
_RENDER_CHECK = """<script>
window.addEventListener("load", function () {
  var imgs = Array.prototype.slice.call(document.images);
  var bad = imgs.filter(function (im) { return !(im.complete && im.naturalWidth > 0); });
  document.body.setAttribute("data-figures", bad.length === 0 ? "ok" : "failed");
  document.body.setAttribute("data-figures-count", String(imgs.length));
  document.body.setAttribute("data-figures-failed", String(bad.length));
});
</script>"""


def write_report(path, /, *, title: str, sections: Sequence[Section], intro_html: str = "") -> Path:
    """Write one self-contained HTML file (figures embedded) and return its path.

    The page carries a small inline script that, on load, marks ``<body data-figures="ok">`` when every figure
    decoded (``"failed"`` otherwise) — a browser-level check that the report renders.

    Parameters
    ----------
    path : str or Path
        The HTML file (parents created).
    title : str, keyword-only
    sections : sequence of Section, keyword-only
    intro_html : str, keyword-only
        HTML placed under the title.
    """
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
        intro_html,
    ]
    for s in sections:
        parts.append(f"<h2>{html.escape(s.heading)}</h2>")
        parts.append(s.body_html)
        for i, fig in enumerate(s.figures):
            cap = s.captions[i] if i < len(s.captions) else ""
            uri = fig if isinstance(fig, str) else figure_to_data_uri(fig)
            parts.append(f'<figure><img class="figure" alt="{html.escape(cap or s.heading)}" src="{uri}">'
                         f"<figcaption>{html.escape(cap)}</figcaption></figure>")
    parts.append(_RENDER_CHECK)
    parts.append("</body></html>")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text("\n".join(parts), encoding="utf-8")
    return p
