"""A report as a list of blocks, rendered to Markdown (figures as files) and to one HTML file.

The HTML is self-contained: styles inline, figures embedded as base64 PNG data URIs, no scripts
and no external URL, so it opens offline and can be mailed as one file.
"""

from __future__ import annotations

import base64
import html
import math
import re
from dataclasses import dataclass, field

import pandas as pd

__all__ = ["Heading", "Paragraph", "Bullets", "Table", "Figure", "Preformatted", "Block",
           "render_markdown", "render_html", "render_text", "format_value", "column_groups"]


@dataclass(frozen=True)
class Heading:
    """A section title (level 1 = document title)."""

    text: str
    level: int = 2


@dataclass(frozen=True)
class Paragraph:
    """Text with Markdown-lite inline markup: `code`, **bold** and *italic*."""

    text: str


@dataclass(frozen=True)
class Bullets:
    """An unordered list (items use the same inline markup as paragraphs)."""

    items: tuple[str, ...]


@dataclass(frozen=True)
class Table:
    """A table; cells are formatted with :func:`format_value`."""

    frame: pd.DataFrame
    caption: str = ""


@dataclass(frozen=True)
class Figure:
    """A rendered figure: PNG bytes, a file name (without folder) and a caption."""

    name: str
    png: bytes = field(repr=False)
    caption: str


@dataclass(frozen=True)
class Preformatted:
    """Text shown as it is, in a fixed-width font (matrices, aligned listings)."""

    text: str


Block = Heading | Paragraph | Bullets | Table | Figure | Preformatted


def format_value(value) -> str:
    """Cell text: 4 significant digits for floats, – for NaN, ∞ for infinities."""
    if isinstance(value, (bool, str)) or value is None:
        return "" if value is None else str(value)
    try:
        v = float(value)
    except (TypeError, ValueError):
        return str(value)
    if math.isnan(v):
        return "–"
    if math.isinf(v):
        return "∞" if v > 0 else "−∞"
    if float(v).is_integer() and abs(v) < 1e6:
        return str(int(v))
    return f"{v:.4g}"


def _md_table(frame: pd.DataFrame) -> str:
    head = "| " + " | ".join(str(c) for c in frame.columns) + " |"
    rule = "|" + "---|" * len(frame.columns)
    rows = ["| " + " | ".join(format_value(v).replace("|", "\\|") for v in row) + " |"
            for row in frame.itertuples(index=False)]
    return "\n".join([head, rule, *rows])


def render_markdown(blocks: list[Block], figure_folder: str = "figures") -> str:
    """Markdown text; figures are referenced as ``figure_folder/<name>`` (written by the caller)."""
    out: list[str] = []
    for block in blocks:
        if isinstance(block, Heading):
            out += ["#" * block.level + " " + block.text, ""]
        elif isinstance(block, Paragraph):
            out += [block.text, ""]
        elif isinstance(block, Bullets):
            out += [f"- {item}" for item in block.items] + [""]
        elif isinstance(block, Table):
            if block.caption:
                out += [block.caption, ""]
            out += [_md_table(block.frame), ""]
        elif isinstance(block, Figure):
            out += [f"![{block.caption}]({figure_folder}/{block.name})", "", f"*{block.caption}*", ""]
        elif isinstance(block, Preformatted):
            out += ["```", block.text, "```", ""]
        else:
            raise TypeError(f"unknown report block {type(block).__name__}")
    return "\n".join(out)


def _plain(text: str) -> str:
    text = _CODE.sub(lambda m: m.group(1), text)
    return _ITALIC.sub(lambda m: m.group(1), _BOLD.sub(lambda m: m.group(1), text))


def _text_table(frame: pd.DataFrame) -> str:
    cells = [[str(c) for c in frame.columns]] + [[format_value(v) for v in row]
                                                 for row in frame.itertuples(index=False)]
    widths = [max(len(row[i]) for row in cells) for i in range(len(frame.columns))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip() for row in cells]
    return "\n".join([lines[0], "  ".join("-" * w for w in widths)] + lines[1:])


def render_text(blocks: list[Block]) -> str:
    """Plain text for a terminal: no markup, tables as aligned columns, figures by name."""
    out: list[str] = []
    for block in blocks:
        if isinstance(block, Heading):
            out.append(_plain(block.text))
        elif isinstance(block, Paragraph):
            out.append(_plain(block.text))
        elif isinstance(block, Bullets):
            out += [f"- {_plain(item)}" for item in block.items]
        elif isinstance(block, Table):
            if block.caption:
                out.append(_plain(block.caption))
            out.append(_text_table(block.frame))
        elif isinstance(block, Figure):
            out.append(f"(figure {block.name}: {_plain(block.caption)})")
        elif isinstance(block, Preformatted):
            out.append(block.text)
        else:
            raise TypeError(f"unknown report block {type(block).__name__}")
    return "\n".join(out)


_CODE = re.compile(r"`([^`]+)`")
_BOLD = re.compile(r"\*\*([^*]+)\*\*")
# *x* with a non-space just inside each star (so "2 * 3 * 4" stays arithmetic).
_ITALIC = re.compile(r"(?<![*\w])\*(?=\S)([^*]+?)(?<=\S)\*(?![*\w])")
_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:1100px;margin:2em auto;
padding:0 1em;color:#1b1f23;line-height:1.45}
h1{border-bottom:2px solid #ccc;padding-bottom:.2em}h2{border-bottom:1px solid #ddd;margin-top:1.6em}
table{border-collapse:collapse;margin:.6em 0 1.2em;font-size:.88em;max-width:100%}
th,td{border:1px solid #ccd;padding:.25em .55em;text-align:right;overflow-wrap:anywhere}
td.num{white-space:nowrap}th{font-weight:600}
th{background:#f2f4f7}td:first-child,th:first-child{text-align:left}
tr:nth-child(even) td{background:#fafbfc}code{background:#f2f4f7;padding:0 .25em;border-radius:3px}
figure{margin:1em 0}figure img{max-width:100%;height:auto;border:1px solid #eee}
figcaption{font-size:.9em;color:#555}.caption{font-size:.9em;color:#555;margin-bottom:.2em}
""".strip()


def _inline(text: str) -> str:
    escaped = html.escape(text, quote=False)
    escaped = _CODE.sub(lambda m: f"<code>{m.group(1)}</code>", escaped)
    escaped = _BOLD.sub(lambda m: f"<strong>{m.group(1)}</strong>", escaped)
    return _ITALIC.sub(lambda m: f"<em>{m.group(1)}</em>", escaped)


# The page's text column is 1100 px wide; at the table font a character is about 7 px, a cell's
# padding and border about 12 px. A table estimated wider is split into column groups that each
# repeat the first column (the row's name), so nothing needs side-scrolling.
_PAGE_PX = 1060
_CHAR_PX = 7.2
_CELL_PX = 12
_WRAP_CHARS = 16  # text cells and headers wrap at spaces beyond this


def _cell_px(texts: list[str]) -> float:
    longest = 0
    for text in texts:
        words = text.split()
        # Long text wraps (at spaces) to about _WRAP_CHARS; numbers never wrap.
        width = len(text) if len(text) <= _WRAP_CHARS or not words else max(
            _WRAP_CHARS, max(len(w) for w in words))
        longest = max(longest, width)
    return longest * _CHAR_PX + _CELL_PX


def column_groups(frame: pd.DataFrame, page_px: float = _PAGE_PX) -> list[list[int]]:
    """Column indices of each part a wide table is split into (the first column in every part)."""
    widths = [_cell_px([str(c)] + [format_value(v) for v in frame.iloc[:, i]])
              for i, c in enumerate(frame.columns)]
    if sum(widths) <= page_px or len(widths) <= 2:
        return [list(range(len(widths)))]
    groups, current, used = [], [0], widths[0]
    for i in range(1, len(widths)):
        if used + widths[i] > page_px and len(current) > 1:
            groups.append(current)
            current, used = [0], widths[0]
        current.append(i)
        used += widths[i]
    groups.append(current)
    return groups


def _is_number(text: str) -> bool:
    return bool(_NUMBER.fullmatch(text))


_NUMBER = re.compile(r"[−+-]?(\d[\d.]*(e[−+-]?\d+)?|∞|–)|\d+/\d+")


def _html_table(frame: pd.DataFrame) -> str:
    parts = []
    for group in column_groups(frame):
        sub = frame.iloc[:, group]
        head = "".join(f"<th>{html.escape(str(c))}</th>" for c in sub.columns)
        rows = []
        for row in sub.itertuples(index=False):
            cells = []
            for v in row:
                text = format_value(v)
                attr = ' class="num"' if _is_number(text) else ""
                cells.append(f"<td{attr}>{html.escape(text)}</td>")
            rows.append("<tr>" + "".join(cells) + "</tr>")
        parts.append(f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>")
    return "\n".join(parts)


def render_html(title: str, blocks: list[Block]) -> str:
    """One self-contained HTML document (no external resources, no scripts)."""
    body: list[str] = []
    for block in blocks:
        if isinstance(block, Heading):
            level = min(max(block.level, 1), 6)
            body.append(f"<h{level}>{_inline(block.text)}</h{level}>")
        elif isinstance(block, Paragraph):
            body.append(f"<p>{_inline(block.text)}</p>")
        elif isinstance(block, Bullets):
            body.append("<ul>" + "".join(f"<li>{_inline(i)}</li>" for i in block.items) + "</ul>")
        elif isinstance(block, Table):
            if block.caption:
                body.append(f'<p class="caption">{_inline(block.caption)}</p>')
            body.append(_html_table(block.frame))
        elif isinstance(block, Preformatted):
            body.append(f"<pre>{html.escape(block.text)}</pre>")
        elif isinstance(block, Figure):
            data = base64.b64encode(block.png).decode("ascii")
            alt = html.escape(block.caption)
            body.append(f'<figure><img alt="{alt}" src="data:image/png;base64,{data}">'
                        f"<figcaption>{_inline(block.caption)}</figcaption></figure>")
        else:
            raise TypeError(f"unknown report block {type(block).__name__}")
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>\n"
            + "\n".join(body) + "\n</body></html>\n")
