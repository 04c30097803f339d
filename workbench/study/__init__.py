"""Studies: YAML → validated config → cases → results folder, limits and reports.

The names below are imported on first use (PEP 562): a worker process of a sweep imports only
what a chunk needs (the cases and their evaluation), not the runner, the results store with
pandas, or the limit searches with SciPy's optimizers — about half of its start-up.
"""

from __future__ import annotations

import importlib

__all__ = [
    "Case",
    "ResultStore",
    "RunSummary",
    "RunTimes",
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

_HOMES = {
    "Case": "cases", "expand": "cases",
    "find_limit": "limits", "find_limits": "limits",
    "StudyError": "loader", "apply_overrides": "loader", "load_study": "loader",
    "validate_study_dict": "loader",
    "ResultStore": "results",
    "RunSummary": "runner", "RunTimes": "runner", "run_study": "runner",
    "StudyConfig": "schema",
}


def __getattr__(name: str):
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module 'workbench.study' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"workbench.study.{home}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
