"""A study's saved results, read once: the report's only input (it never re-simulates)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from workbench.models import model_layout
from workbench.study.build import build_model
from workbench.study.schema import ModelSpec

__all__ = ["StudyResults", "load_results", "truthy"]

# Analyses that write their own JSON next to cases.csv (``analysis:`` in the study YAML).
_EXTRA_FILES = ("linear.json", "robust.json", "noise.json", "optimize.json", "uncertainty.json",
                "sensitivity.json")


def truthy(series: pd.Series) -> pd.Series:
    """Boolean view of a CSV column of True/False (as written by pandas), NaN as False."""
    return series.astype(str).str.lower().eq("true")


@dataclass(frozen=True)
class StudyResults:
    """Config, manifest, case table, limits and extra analyses of one results folder."""

    directory: Path
    config: dict
    manifest: dict
    cases: pd.DataFrame
    limits: list[dict]
    extras: dict[str, object] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return str(self.config["name"])

    @property
    def swept(self) -> list[str]:
        """Swept parameter columns of ``cases.csv`` (dotted config paths)."""
        return [c for c in self.cases.columns
                if c.startswith(("model.", "controllers.", "scenarios.", "timing.", "sensors.",
                                 "estimator."))]

    @property
    def state_names(self) -> tuple[str, ...]:
        model = self.config["model"]
        return model_layout(model["kind"], model.get("coordinates", "absolute")).state_names

    @property
    def torque_limit_Nm(self) -> float:
        """The flat drive limit at the input [N m]; with a motor, its envelope's standstill peak
        at the study's own model (the bound the requirements judge the command by)."""
        model = self.config["model"]
        if model.get("drive"):
            return float(build_model(ModelSpec.model_validate(model)).drive.torque_limit_Nm)
        return float(model.get("torque_limit_Nm", float("inf")))

    def controller_kind(self, name: str) -> str:
        return str(self.config["controllers"][name]["kind"])

    def trajectory(self, case_id: str) -> dict[str, np.ndarray] | None:
        """The stored trajectory of a case, or None when it was not kept."""
        out = self._stored(case_id)
        return out if out is not None and "x" in out else None  # else: solve times only

    def solve_times_s(self, case_id: str) -> np.ndarray | None:
        """Per-step solve times of an optimizing controller's case [s] (None when not kept)."""
        out = self._stored(case_id)
        return None if out is None or "solve_time_s" not in out else np.asarray(out["solve_time_s"], float)

    def _stored(self, case_id: str) -> dict[str, np.ndarray] | None:
        index_path = self.directory / "trajectories.csv"
        if not index_path.exists():
            return None
        index = pd.read_csv(index_path, dtype=str)
        matches = index.loc[index["case_id"] == case_id, "file"]
        if matches.empty or not (self.directory / matches.iloc[0]).exists():
            return None
        with np.load(self.directory / matches.iloc[0]) as data:
            prefix = case_id + "/"
            return {key[len(prefix):]: data[key] for key in data.files if key.startswith(prefix)}


def _read_cases(directory: Path) -> pd.DataFrame:
    # The Parquet table (large sweeps) first: typed columns, read much faster than the CSV.
    if (directory / "cases.parquet").exists():
        return pd.read_parquet(directory / "cases.parquet")
    if (directory / "cases.csv").exists():
        return pd.read_csv(directory / "cases.csv", dtype={"case_id": str})
    return pd.DataFrame()


def load_results(directory: Path) -> StudyResults:
    """Read a results folder written by ``workbench run``.

    Raises
    ------
    FileNotFoundError
        If the folder has no ``config.resolved.yaml`` or ``manifest.json`` (not a results folder).
    """
    directory = Path(directory)
    for required in ("config.resolved.yaml", "manifest.json"):
        if not (directory / required).exists():
            raise FileNotFoundError(f"{directory}: no {required} (not a study results folder)")
    config = yaml.safe_load((directory / "config.resolved.yaml").read_text())
    manifest = json.loads((directory / "manifest.json").read_text())
    cases = _read_cases(directory)
    limits_path = directory / "limits.json"
    limits = json.loads(limits_path.read_text()) if limits_path.exists() else []
    extras = {name: json.loads((directory / name).read_text())
              for name in _EXTRA_FILES if (directory / name).exists()}
    return StudyResults(directory, config, manifest, cases, limits, extras)
