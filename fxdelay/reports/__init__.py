"""Reports: the drawing of every figure and the self-contained HTML page of a year
report, from the sections the studies return (``fxdelay.studies``)."""

from fxdelay.reports.figures import draw
from fxdelay.reports.heatmap import plot_policy_heatmap
from fxdelay.reports.year import LoadedReport, load_report, write_year_report

__all__ = ["LoadedReport", "draw", "load_report", "plot_policy_heatmap", "write_year_report"]
