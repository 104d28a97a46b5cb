"""Report: the HTML page of ``aphi reproduce``."""

from aphi.report.html import write_index

__all__ = ["write_index"]
