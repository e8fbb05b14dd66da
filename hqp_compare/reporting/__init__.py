"""Reports: manifests, Markdown tables and matplotlib figures."""

from .figures import plot_paper_figures
from .manifest import build_manifest, write_manifest
from .markdown import markdown_table, write_run_report

__all__ = [
    "build_manifest",
    "markdown_table",
    "plot_paper_figures",
    "write_manifest",
    "write_run_report",
]
