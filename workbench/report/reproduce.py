"""``workbench reproduce``: run the thesis-reproduction studies and build their reports."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

from workbench.report.build import build_report
from workbench.report.thesis import THESIS_STUDIES
from workbench.study.loader import load_study
from workbench.study.results import atomic_write_text
from workbench.study.runner import RunSummary, run_study

__all__ = ["reproduce_thesis", "thesis_study_files"]


def thesis_study_files(studies: Path) -> list[Path]:
    """The study files of :data:`THESIS_STUDIES` in ``studies``.

    Raises
    ------
    FileNotFoundError
        Naming what ``studies`` must hold when a file (or ``printed.yaml``) is missing.
    """
    studies = Path(studies)
    files = [studies / f"{name.removeprefix('thesis_')}.yaml" for name in THESIS_STUDIES]
    if any(not f.exists() for f in files) or not (studies / "printed.yaml").exists():
        raise FileNotFoundError(f"--studies: {studies} must hold printed.yaml and "
                                + ", ".join(f.name for f in files))
    return files


def reproduce_thesis(studies: Path, out: Path, *, fresh: bool = False, progress: bool = True,
                     on_study: Callable[[RunSummary], None] | None = None) -> Path:
    """Run every thesis study into ``out``, build each report and the discrepancy report.

    Returns
    -------
    Path
        The reproduction's ``report.md``.

    Raises
    ------
    FileNotFoundError
        If a study file is missing; ``StudyError`` or ``ValueError`` (a locked folder) from a run.
    """
    out = Path(out)
    files = thesis_study_files(studies)
    out.mkdir(parents=True, exist_ok=True)
    for path in files:
        summary = run_study(load_study(path), out, fresh=fresh, progress=progress)
        build_report(summary.out_dir)
        if on_study is not None:
            on_study(summary)
    shutil.copyfile(Path(studies) / "printed.yaml", out / "printed.yaml")
    atomic_write_text(out / "reproduction.json",
                      json.dumps({"studies": list(THESIS_STUDIES)}, indent=2) + "\n")
    return build_report(out)
