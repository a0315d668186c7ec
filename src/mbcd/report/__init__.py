"""Figures and the HTML report. Takes results (arrays, dicts); imports no algorithm."""
from .html import Report, figure_png

__all__ = ["Report", "figure_png"]
