"""Reports built from saved results only (never re-simulating). Only this package may plot."""

from workbench.report.build import build_report

__all__ = ["build_report"]
