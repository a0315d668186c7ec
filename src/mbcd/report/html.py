"""Self-contained HTML report: headings, paragraphs, tables and figures embedded as
base64 PNG, so the file can be mailed or archived on its own. Imports no algorithm."""
from __future__ import annotations

import base64
import html
import io
from dataclasses import dataclass, field
from pathlib import Path


def figure_png(fig, dpi: int = 110) -> bytes:
    """PNG bytes of a matplotlib figure (closed afterwards)."""
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


@dataclass
class Report:
    title: str
    _parts: list[str] = field(default_factory=list)
    n_figures: int = 0

    def heading(self, text: str, level: int = 2) -> None:
        self._parts.append(f"<h{level}>{html.escape(text)}</h{level}>")

    def paragraph(self, text: str) -> None:
        self._parts.append(f"<p>{html.escape(text)}</p>")

    def table(self, header: list[str], rows: list[list], caption: str | None = None) -> None:
        def cell(x):
            if isinstance(x, float):
                return f"{x:.4g}"
            return html.escape(str(x))

        h = "".join(f"<th>{html.escape(str(c))}</th>" for c in header)
        body = "".join("<tr>" + "".join(f"<td>{cell(c)}</td>" for c in r) + "</tr>" for r in rows)
        cap = f"<caption>{html.escape(caption)}</caption>" if caption else ""
        self._parts.append(f"<table>{cap}<thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>")

    def figure(self, fig_or_png, caption: str) -> None:
        png = fig_or_png if isinstance(fig_or_png, (bytes, bytearray)) else figure_png(fig_or_png)
        if not png:
            raise ValueError(f"figure '{caption}' is empty")
        b64 = base64.b64encode(png).decode("ascii")
        self.n_figures += 1
        self._parts.append(
            f'<figure><img alt="{html.escape(caption)}" src="data:image/png;base64,{b64}"/>'
            f"<figcaption>Figure {self.n_figures}. {html.escape(caption)}</figcaption></figure>"
        )

    def render(self) -> str:
        style = (
            "body{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}"
            "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:3px 8px;"
            "text-align:right}th{background:#eee}caption{font-weight:bold;margin-bottom:4px}"
            "img{max-width:100%}figure{margin:1.5em 0}figcaption{font-size:90%;color:#555}"
        )
        return (
            f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(self.title)}</title>"
            f"<style>{style}</style></head><body><h1>{html.escape(self.title)}</h1>"
            + "\n".join(self._parts)
            + "</body></html>"
        )

    def write(self, path: str | Path, overwrite: bool = True) -> Path:
        from ..io.atomic import atomic_write

        with atomic_write(path, overwrite=overwrite) as f:
            f.write(self.render())
        return Path(path)
