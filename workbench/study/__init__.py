"""Studies: YAML → validated config → cases → results folder, limits and reports."""

from workbench.study.cases import Case, expand
from workbench.study.limits import find_limit, find_limits
from workbench.study.loader import StudyError, apply_overrides, load_study, validate_study_dict
from workbench.study.results import ResultStore
from workbench.study.runner import RunSummary, run_study
from workbench.study.schema import StudyConfig

__all__ = [
    "Case",
    "ResultStore",
    "RunSummary",
    "StudyConfig",
    "StudyError",
    "apply_overrides",
    "expand",
    "find_limit",
    "find_limits",
    "load_study",
    "run_study",
    "validate_study_dict",
]
