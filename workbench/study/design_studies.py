"""The optimize, uncertainty and sensitivity sections of a study, run after its cases.

All three evaluate design points (:mod:`workbench.study.points`) on one executor session (the
study's local pool or Dask cluster, started once) and keep the rows in one folder,
``<results>/<study>/points/``: a killed run resumes from it, and a point two sections share (an
uncertainty sample that is a design the optimizer tried) runs once. The folder is a cache of
reproducible rows (not committed); the documents ``optimize.json``, ``uncertainty.json`` and
``sensitivity.json`` are the results.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from tqdm import tqdm

from workbench.study.executors import executor_session
from workbench.study.optimize import run_optimize
from workbench.study.points import PointEvaluator
from workbench.study.schema import StudyConfig
from workbench.study.sensitivity import run_sensitivity
from workbench.study.sweep import iter_sweep_points
from workbench.study.uncertainty import run_uncertainty

__all__ = ["DESIGN_DOCUMENTS", "has_design_sections", "run_design_sections", "uncertainty_bases"]

DESIGN_DOCUMENTS = {"optimize": "optimize.json", "uncertainty": "uncertainty.json",
                    "sensitivity": "sensitivity.json"}
POINTS_FOLDER = "points"


def has_design_sections(config: StudyConfig) -> bool:
    """Whether the study has any of the three sections."""
    return any(getattr(config, name) is not None for name in DESIGN_DOCUMENTS)


def uncertainty_bases(config: StudyConfig, optimum: dict[str, float] | None) -> list[dict]:
    """The base points of the uncertainty section: the nominal design (``{}``), every sweep
    point, or the design the optimizer chose (none when it found no feasible design)."""
    at = config.uncertainty.at
    if at == "nominal":
        return [{}]
    if at == "sweep":
        return list(iter_sweep_points(config.sweep))
    return [] if optimum is None else [dict(optimum)]


def run_design_sections(config: StudyConfig, folder: Path, write: Callable[[str, dict], None], *,
                        executor: str, workers: int, scheduler: str | None, fresh: bool,
                        progress: bool) -> None:
    """Run the study's optimize, uncertainty and sensitivity sections (in that order: the
    uncertainty may be at the optimum) and hand each document to ``write(file name, document)``
    as soon as it is complete."""
    with executor_session(executor, workers, scheduler) as session:
        evaluator = PointEvaluator(config, session, Path(folder) / POINTS_FOLDER, fresh=fresh)
        optimum = None
        if config.optimize is not None:
            verifier = PointEvaluator(config, session)  # no stored rows: a real re-run
            with tqdm(desc=f"{config.name}: optimize", unit="design",
                      disable=not progress) as bar:
                document = run_optimize(config, evaluator, verifier, progress=bar.update)
            write(DESIGN_DOCUMENTS["optimize"], document)
            chosen = document.get("chosen")
            optimum = None if chosen is None else chosen["point"]
        if config.uncertainty is not None:
            bases = uncertainty_bases(config, optimum)
            total = len(bases) * config.uncertainty.samples
            with tqdm(total=total, desc=f"{config.name}: uncertainty", unit="sample",
                      disable=not progress or not total) as bar:
                document = run_uncertainty(config, evaluator, bases, progress=bar.update)
            if not bases:
                document["message"] = ("the optimizer found no feasible design, so there is no "
                                       "chosen design to judge")
            write(DESIGN_DOCUMENTS["uncertainty"], document)
        if config.sensitivity is not None:
            with tqdm(desc=f"{config.name}: sensitivity", unit="sample",
                      disable=not progress) as bar:
                document = run_sensitivity(config, evaluator, progress=bar.update)
            write(DESIGN_DOCUMENTS["sensitivity"], document)
