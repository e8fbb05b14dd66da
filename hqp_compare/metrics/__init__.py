"""Metrics of a run (per task and per run), as defined in the design notes."""

from .run_metrics import RUN_COLUMNS, TASK_COLUMNS, convergence_index, run_metrics, task_metrics

__all__ = ["RUN_COLUMNS", "TASK_COLUMNS", "convergence_index", "run_metrics", "task_metrics"]
