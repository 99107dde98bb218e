"""A self-contained HTML page: inline CSS, figures embedded as base64 PNG, nothing fetched."""
from __future__ import annotations

import base64
import html
import math
from pathlib import Path

import pandas as pd

__all__ = ["esc", "fmt", "table", "figure", "page"]

_CSS = """body{font-family:sans-serif;max-width:70em;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:.5em 0 1em;font-size:.85em}th,td{border:1px solid #bbb;padding:.2em .5em}
th{background:#eee}td.num{text-align:right;font-variant-numeric:tabular-nums}figure{margin:1em 0}
img{max-width:100%}figcaption{font-size:.85em;color:#555}.warn{color:#a40;font-weight:bold}
section{border-top:2px solid #ddd;margin-top:1.5em}nav li{display:inline;margin-right:1em}"""


def esc(text) -> str:
    return html.escape(str(text), quote=True)


def fmt(value, digits: int = 5) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return str(value)


def table(rows, columns: list[str] | None = None, digits: int = 5) -> str:
    """rows: a DataFrame or a list of dicts; columns picks and orders them."""
    frame = rows if isinstance(rows, pd.DataFrame) else pd.DataFrame(list(rows))
    columns = columns or list(frame.columns)
    head = "".join(f"<th>{esc(c)}</th>" for c in columns)
    body = []
    for _, r in frame.iterrows():
        cells = []
        for c in columns:
            v = r.get(c)
            num = isinstance(v, (int, float)) and not isinstance(v, bool)
            cls = ' class="num"' if num else ""
            cells.append(f"<td{cls}>{esc(fmt(v, digits))}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def figure(path, caption: str) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    return (f'<figure data-file="{esc(Path(path).name)}"><img alt="{esc(caption)}" '
            f'src="data:image/png;base64,{data}"><figcaption>{esc(caption)}</figcaption></figure>')


def page(title: str, sections: list[tuple[str, str, str]]) -> str:
    """sections: (id, heading, body html)."""
    nav = "".join(f'<li><a href="#{esc(i)}">{esc(h)}</a></li>' for i, h, _ in sections)
    body = "".join(f'<section id="{esc(i)}"><h2>{esc(h)}</h2>{b}</section>' for i, h, b in sections)
    return (f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>{esc(title)}</title>'
            f"<style>{_CSS}</style></head><body><h1>{esc(title)}</h1><nav><ul>{nav}</ul></nav>{body}</body></html>")
