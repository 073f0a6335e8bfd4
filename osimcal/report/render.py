"""Markdown and self-contained HTML from report sections (images as base64 data URIs, inline
CSS, no script and no external resource)."""

from __future__ import annotations

import base64
import html
from dataclasses import dataclass, field

__all__ = ["Section", "markdown", "html_page"]


@dataclass
class Section:
    title: str
    paragraphs: list = field(default_factory=list)
    bullets: list = field(default_factory=list)
    tables: list = field(default_factory=list)
    images: list = field(default_factory=list)  # (file name, caption)


def _md_table(table) -> list:
    def esc(text: str) -> str:
        return text.replace("|", "\\|")

    lines = ["| " + " | ".join(esc(c.label) for c in table.columns) + " |",
             "|" + "|".join("---" if c.fmt is None else "---:" for c in table.columns) + "|"]
    for row in table.rows:
        lines.append("| " + " | ".join(esc(table.cell(v, c)) for v, c in zip(row, table.columns)) + " |")
    return lines


def markdown(title: str, sections: list) -> str:
    lines = [f"# {title}", ""]
    for s in sections:
        lines += [f"## {s.title}", ""]
        for p in s.paragraphs:
            lines += [p, ""]
        if s.bullets:
            lines += [f"- {b}" for b in s.bullets] + [""]
        for t in s.tables:
            if len(s.tables) > 1:
                lines += [f"### {t.title}", ""]
            lines += (_md_table(t) if t.rows else ["(no rows)"]) + [""]
            if t.note:
                lines += [f"*{t.note}* (`report_{t.key}.csv`)", ""]
        for name, caption in s.images:
            lines += [f"![{caption}]({name})", ""]
    return "\n".join(lines)


_CSS = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1150px; color: #222; padding: 0 1em; }
h1 { border-bottom: 2px solid #345; } h2 { margin-top: 1.6em; color: #234; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.85em; }
th, td { border: 1px solid #bbb; padding: 2px 7px; } th { background: #e6e6e6; }
td.num { text-align: right; font-variant-numeric: tabular-nums; } td.diag { font-weight: bold; background: #f2f2f2; }
p.note { font-size: 0.85em; color: #555; } li.warn { color: #842; }
img { max-width: 100%; display: block; margin: 0.8em 0; }
"""


def _html_table(table) -> str:
    head = "".join(f"<th>{html.escape(c.label)}</th>" for c in table.columns)
    body = []
    for i, row in enumerate(table.rows):
        cells = []
        for j, (v, c) in enumerate(zip(row, table.columns)):
            cls = "num" if c.fmt else ""
            if table.highlight_diagonal and j == i + 1:
                cls += " diag"
            cells.append(f'<td class="{cls.strip()}">{html.escape(table.cell(v, c))}</td>')
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f'<table id="table-{table.key}"><thead><tr>{head}</tr></thead><tbody>{"".join(body)}</tbody></table>'


def html_page(title: str, sections: list, images: dict) -> str:
    """`images`: file name -> PNG bytes (embedded; a name without bytes is left out)."""
    parts = [f"<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>{html.escape(title)}</title>"
             f"<style>{_CSS}</style></head><body><h1>{html.escape(title)}</h1>"]
    for s in sections:
        parts.append(f"<h2>{html.escape(s.title)}</h2>")
        parts += [f"<p>{html.escape(p)}</p>" for p in s.paragraphs]
        if s.bullets:
            items = [f"<li>{html.escape(b)}</li>" if b == "none" else f'<li class="warn">{html.escape(b)}</li>' for b in s.bullets]
            parts.append("<ul>" + "".join(items) + "</ul>")
        for t in s.tables:
            if len(s.tables) > 1:
                parts.append(f"<h3>{html.escape(t.title)}</h3>")
            parts.append(_html_table(t) if t.rows else "<p>(no rows)</p>")
            if t.note:
                parts.append(f'<p class="note">{html.escape(t.note)} (report_{t.key}.csv)</p>')
        for name, caption in s.images:
            data = images.get(name)
            if data:
                uri = "data:image/png;base64," + base64.b64encode(data).decode("ascii")
                parts.append(f'<figure><img src="{uri}" alt="{html.escape(caption)}"><figcaption>{html.escape(caption)}'
                             "</figcaption></figure>")
    parts.append("</body></html>")
    return "\n".join(parts)
