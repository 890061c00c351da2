"""Leaderboards from run files: Tables I-III, the scale check, figures (``depthbench report``).

Reads only run directories (:mod:`depthbench.core.runs`); never imports methods or datasets.

- :func:`build_report`: every table (LaTeX, Markdown, CSV) and figure (PNG, PDF, PLY) into a folder.
- :mod:`depthbench.report.tables`: the table model and its renderers.
- :mod:`depthbench.report.figures`: qualitative grid, training curves, error vs depth, point cloud.
"""

from depthbench.report.build import MANIFEST, ReportResult, build_report

__all__ = ["MANIFEST", "ReportResult", "build_report"]
