"""Writing a report: ``report.md``, ``report.html`` and ``figures/*.png`` from blocks (the I/O end)."""

from __future__ import annotations

import shutil
from pathlib import Path

from workbench.report.document import Block, render_html, render_markdown
from workbench.report.document import Figure as FigureBlock
from workbench.study.results import atomic_write_bytes, atomic_write_text

__all__ = ["write_report"]


def write_report(directory: Path, title: str, blocks: list[Block]) -> tuple[Path, Path]:
    """Write ``report.md``, ``report.html`` and ``figures/*.png`` into ``directory``.

    Returns
    -------
    (Path, Path)
        The Markdown and HTML files.
    """
    directory = Path(directory)
    figures = directory / "figures"
    if figures.exists():
        shutil.rmtree(figures)  # figures of an earlier report that this one may not draw
    for block in blocks:
        if isinstance(block, FigureBlock):
            figures.mkdir(parents=True, exist_ok=True)
            atomic_write_bytes(figures / block.name, block.png)
    md = directory / "report.md"
    html = directory / "report.html"
    atomic_write_text(md, render_markdown(blocks))
    atomic_write_text(html, render_html(title, blocks))
    return md, html
