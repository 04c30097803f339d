"""Controller design and linear analysis."""

from workbench.control.analysis import LinearAnalysis, analyze_linear, pbh_margin

__all__ = ["LinearAnalysis", "analyze_linear", "pbh_margin"]
