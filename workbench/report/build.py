"""``report.md`` and a self-contained ``report.html`` from a results folder.

Built from the saved files alone (``config.resolved.yaml``, ``manifest.json``, ``cases.csv``,
``limits.json``, stored trajectories and any analysis JSON); it never re-simulates. Figures are
written as PNG files under ``figures/`` for the Markdown and embedded in the HTML.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from workbench.report.compare import comparison_section
from workbench.report.document import Block, render_html, render_markdown
from workbench.report.document import Figure as FigureBlock
from workbench.report.results_data import StudyResults, load_results
from workbench.report.sections import (cases_section, limits_section, pareto_section,
                                       requirements_section, responses_section, summary_section,
                                       sweep_section)
from workbench.study.results import atomic_write_bytes, atomic_write_text

__all__ = ["build_report", "study_blocks", "write_report"]


def study_blocks(res: StudyResults) -> list[Block]:
    """All sections of a study report, in reading order."""
    from workbench.report.analysis_sections import analysis_sections

    return [
        *summary_section(res),
        *limits_section(res),
        *comparison_section(res),
        *requirements_section(res),
        *analysis_sections(res),
        *sweep_section(res),
        *pareto_section(res),
        *responses_section(res),
        *cases_section(res),
    ]


def write_report(directory: Path, title: str, blocks: list[Block]) -> tuple[Path, Path]:
    """Write ``report.md``, ``report.html`` and ``figures/*.png`` into ``directory``."""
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


def build_report(results_dir: Path) -> Path:
    """Build the report of one results folder; returns the path of ``report.md``.

    A folder of thesis-reproduction studies (``results/thesis``) gets the reproduction report.

    Raises
    ------
    FileNotFoundError
        If the folder is neither.
    """
    results_dir = Path(results_dir)
    if (results_dir / "reproduction.json").exists():
        from workbench.report.thesis import build_thesis_report

        return build_thesis_report(results_dir)
    if not (results_dir / "manifest.json").exists():
        raise FileNotFoundError(f"{results_dir}: neither a study's results folder (no manifest.json) "
                                "nor a thesis reproduction (no reproduction.json)")
    res = load_results(results_dir)
    md, _ = write_report(results_dir, f"Study {res.name}", study_blocks(res))
    return md
