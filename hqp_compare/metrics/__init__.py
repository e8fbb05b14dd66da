"""Metrics of a run (per task and per run; definitions in ``docs/metrics.md``) and of a suite."""

from .run_metrics import convergence_index, run_metrics, task_metrics

__all__ = ["convergence_index", "run_metrics", "task_metrics"]
