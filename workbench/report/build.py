"""``report.md`` and a self-contained ``report.html`` from a results folder.

Built from the saved files alone (``config.resolved.yaml``, ``manifest.json``, ``cases.csv``,
``limits.json``, stored trajectories and any analysis JSON); it never re-simulates. Figures are
written as PNG files under ``figures/`` for the Markdown and embedded in the HTML.
"""

from __future__ import annotations

from pathlib import Path

from workbench.report.analysis_sections import analysis_sections
from workbench.report.compare import comparison_section
from workbench.report.design_sections import design_sections
from workbench.report.document import Block
from workbench.report.hardware import hardware_sections
from workbench.report.results_data import StudyResults, load_results
from workbench.report.findings import findings_section
from workbench.report.sections import (cases_section, design_map_section, limits_section,
                                       pareto_section, requirements_section, responses_section,
                                       summary_section, sweep_section, title_section)
from workbench.report.thesis import build_thesis_report
from workbench.report.writer import write_report

__all__ = ["build_report", "study_blocks"]


def study_blocks(res: StudyResults) -> list[Block]:
    """All sections of a study report, in reading order: the question, then what the study found,
    then how (settings, limits, tables and figures)."""
    return [
        *title_section(res),
        *findings_section(res),
        *summary_section(res),
        *limits_section(res),
        *hardware_sections(res),
        *comparison_section(res),
        *requirements_section(res),
        *analysis_sections(res),
        *design_sections(res),
        *design_map_section(res),
        *sweep_section(res),
        *pareto_section(res),
        *responses_section(res),
        *cases_section(res),
    ]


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
        return build_thesis_report(results_dir)
    if not (results_dir / "manifest.json").exists():
        raise FileNotFoundError(f"{results_dir}: neither a study's results folder (no manifest.json) "
                                "nor a thesis reproduction (no reproduction.json)")
    res = load_results(results_dir)
    md, _ = write_report(results_dir, f"Study {res.name}", study_blocks(res))
    return md
