"""The diagnosis as a self-contained HTML report: the page (:mod:`.html`) and its plots, with every
title, axis label and effect text (:mod:`.plots`)."""

from tire_start_ros.analysis.report.html import write_report

__all__ = ["write_report"]
