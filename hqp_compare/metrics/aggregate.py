"""Aggregates of a suite across cases: per strategy and priority level, and per strategy.

Let ``t_cs`` be the convergence time of a task (one priority level) in case ``c`` under strategy
``s``, *charged at the horizon* ``H`` when the task did not converge (or the run failed):
``tbar_cs = t_cs`` if converged else ``H``. Per strategy and priority level:

- ``success_rate``: share of runs where the task converged;
- ``undisturbed_rate``: share of the finished runs whose level the levels below never disturbed
  (``disturbed_steps == 0``; NaN where the runs were not checked);
- ``t_median_s``, ``t_p90_s``: median and 90th percentile (linear interpolation) of ``tbar_cs``;
  a value equal to ``H`` means at least half (a tenth) of the runs did not converge;
- ``sgm_s``: shifted geometric mean ``exp(mean_c log(tbar_cs + sh)) - sh`` with the shift
  ``sh = 10 ms`` (qpbenchmark's convention: failures charged at the limit, a shift so that
  near-zero times do not dominate); ``sgm_ratio = sgm_s / min_s' sgm_s'`` (1 for the best);
- ``rise_rate``, ``inversion_rate``: share of runs with ``rise_steps > 0``
  (``inversion_steps > 0``); ``rise_steps_mean``, ``inversion_steps_mean``: their mean;
  ``direction_error_mean``: mean over runs of the run's mean direction error [rad]
  (these four skip failed runs, whose step metrics are NaN);
- performance profiles (Dolan and More 2002) of the shifted times ``tau_cs = t_cs + sh``
  (``inf`` when not converged): ``r_cs = tau_cs / min_s' tau_cs'`` and
  ``rho_s(tau) = #{c : r_cs <= tau} / #cases``, over the cases every strategy ran; a case no
  strategy solved counts in ``#cases`` and is within no ``tau``, so ``rho_s(inf)`` is the
  success rate on those cases.

Per strategy: ``runs``, ``failed_runs`` (status not ``ok``), ``failed_steps`` (strategy
fallbacks, summed), ``all_converged`` (share of runs where every task converged),
``max_bound_violation`` (max over runs), ``saturated_fraction_mean``, ``frozen_runs``,
``max_joint_acceleration`` and ``max_joint_jerk`` (max over runs), ``saturation_switches_mean``,
``step_time_median_us``
(median over runs of the run's median step time) and ``step_time_p99_us`` (median over runs of
the run's 99th percentile, the tail of a typical run).

A priority level holding several tasks counts as one task that converges when all of its
tasks have (:func:`level_table`). Every table is sorted by priority then strategy label, for
stable diffs.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from ..errors import ResultsError
from .applicability import without_not_applicable
from .inequality_metrics import DISTURBED, VIOLATION, counted_violations

#: Shift [s] of the shifted geometric mean and of the performance-profile ratios.
SHIFT = 0.01
#: The ``tau`` at which :func:`aggregate` tabulates ``rho_s(tau)``.
PROFILE_TAUS = (1.0, 1.25, 1.5, 2.0, 5.0, 10.0)

LEVEL_COLUMNS = [
    "priority", "strategy", "runs", "undisturbed_rate", "success_rate", "t_median_s", "t_p90_s",
    "sgm_s", "sgm_ratio",
    "rise_rate", "rise_steps_mean", "inversion_rate", "inversion_steps_mean",
    "direction_error_mean",
]  # fmt: skip
STRATEGY_COLUMNS = [
    "strategy", "runs", "failed_runs", "failed_steps", "all_converged", "max_bound_violation",
    "saturated_fraction_mean", "frozen_runs", "max_joint_acceleration", "max_joint_jerk",
    "saturation_switches_mean", "step_time_median_us", "step_time_p99_us",
]  # fmt: skip
GROUP_COLUMNS = ["group", "priority", "strategy", "runs", "success_rate", "t_median_s", "t_p90_s"]


def shifted_geometric_mean(values: Sequence[float], shift: float = SHIFT) -> float:
    """``exp(mean(log(x + shift))) - shift`` (NaN for no values)."""
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        return np.nan
    return float(np.exp(np.mean(np.log(x + shift))) - shift)


def charged_times(tasks: pd.DataFrame, horizon: float | pd.Series) -> pd.Series:
    """Convergence times with unconverged tasks (and failed runs) charged at ``horizon`` (one
    number, or one per row)."""
    converged = tasks["converged"].astype(bool)
    return tasks["convergence_time"].where(converged, horizon).astype(float)


def _share_positive(x: pd.Series) -> float:
    x = x.dropna()
    return float((x > 0).mean()) if len(x) else np.nan


def _mean(x: pd.Series) -> float:
    x = x.dropna()
    return float(x.mean()) if len(x) else np.nan


def _share_zero(x: pd.Series) -> float:
    x = x.dropna()
    return float((x == 0).mean()) if len(x) else np.nan


def _column(frame: pd.DataFrame, name: str) -> pd.Series:
    """``frame[name]``, or missing values where an older results folder lacks the column."""
    return frame[name] if name in frame else pd.Series(np.nan, index=frame.index)


def _level_rows(tasks: pd.DataFrame, horizon: float, shift: float) -> pd.DataFrame:
    frame = tasks.assign(t=charged_times(tasks, horizon))
    rows = []
    for (priority, strategy), g in frame.groupby(["priority", "strategy"], sort=True):
        rows.append(
            {
                "priority": int(priority),
                "strategy": strategy,
                "runs": len(g),
                "undisturbed_rate": _share_zero(_column(g, "disturbed_steps")),
                "success_rate": float(g["converged"].astype(bool).mean()),
                "t_median_s": float(np.median(g["t"])),
                "t_p90_s": float(np.percentile(g["t"], 90)),
                "sgm_s": shifted_geometric_mean(g["t"], shift),
                "rise_rate": _share_positive(g["rise_steps"]),
                "rise_steps_mean": _mean(g["rise_steps"]),
                "inversion_rate": _share_positive(g["inversion_steps"]),
                "inversion_steps_mean": _mean(g["inversion_steps"]),
                "direction_error_mean": _mean(g["direction_error"]),
            }
        )
    levels = pd.DataFrame(rows, columns=[c for c in LEVEL_COLUMNS if c != "sgm_ratio"])
    best = levels.groupby("priority")["sgm_s"].transform("min")
    ratio = levels["sgm_s"] / best
    levels["sgm_ratio"] = ratio.where(best > 0, np.where(levels["sgm_s"] > 0, np.inf, 1.0))
    return levels[LEVEL_COLUMNS]


def common_cases(tasks: pd.DataFrame, within: Sequence[str] = (),
                 who: str = "strategy") -> np.ndarray:  # fmt: skip
    """Which rows are of a (``within``..., priority, case) group that every ``who`` of its
    (``within``..., priority) group has run: a suite's strategies, a sweep point's variants."""
    outer = [*within, "priority"]
    every = tasks.groupby(outer, dropna=False)[who].transform("nunique")
    present = tasks.groupby([*outer, "case"], dropna=False)[who].transform("nunique")
    return (present == every).to_numpy()


def profile_ratios(tasks: pd.DataFrame, shift: float = SHIFT) -> pd.DataFrame:
    """Performance ratios ``r_cs`` per priority, case and strategy (``inf``: not converged).

    Only (priority, case) pairs run by every strategy of that priority are kept.
    """
    common = tasks[common_cases(tasks)]
    tau = (common["convergence_time"] + shift).where(common["converged"].astype(bool), np.inf)
    frame = common[["priority", "case", "strategy"]].assign(tau=tau.astype(float))
    best = frame.groupby(["priority", "case"])["tau"].transform("min")
    with np.errstate(divide="ignore", invalid="ignore"):  # best = 0 only with shift = 0
        ratio = np.where(best > 0, frame["tau"] / best, np.where(frame["tau"] == 0, 1.0, np.inf))
    frame = frame.assign(ratio=np.where(np.isfinite(best), ratio, np.inf))
    return frame.drop(columns="tau").sort_values(["priority", "strategy", "case"],
                                                 ignore_index=True)  # fmt: skip


def performance_profile(ratios: pd.Series, taus: Sequence[float] | np.ndarray) -> np.ndarray:
    """``rho(tau) = #{r <= tau} / #r`` for each ``tau``."""
    r = np.sort(np.asarray(ratios, dtype=float))
    if r.size == 0:
        return np.full(len(taus), np.nan)
    return np.searchsorted(r, np.asarray(taus, dtype=float), side="right") / r.size


def _profile_table(ratios: pd.DataFrame, taus: Sequence[float]) -> pd.DataFrame:
    rows = []
    for (priority, strategy), g in ratios.groupby(["priority", "strategy"], sort=True):
        rho = performance_profile(g["ratio"], taus)
        sampled = {f"rho({t:g})": float(v) for t, v in zip(taus, rho, strict=True)}
        rows.append({"priority": int(priority), "strategy": strategy, "cases": len(g), **sampled})
    return pd.DataFrame(rows, columns=["priority", "strategy", "cases",
                                       *(f"rho({t:g})" for t in taus)])  # fmt: skip


def _strategy_rows(tasks: pd.DataFrame, runs: pd.DataFrame) -> pd.DataFrame:
    all_converged = tasks.groupby(["strategy", "case"])["converged"].all().groupby("strategy")
    rows = []
    for strategy, g in runs.groupby("strategy", sort=True):
        rows.append(
            {
                "strategy": strategy,
                "runs": len(g),
                "failed_runs": int((g["status"] != "ok").sum()),
                "failed_steps": int(g["failed_steps"].fillna(0).sum()),
                "all_converged": float(all_converged.mean().get(strategy, np.nan)),
                "max_bound_violation": float(g["max_bound_violation"].max()),
                "saturated_fraction_mean": _mean(g["saturated_fraction"]),
                "frozen_runs": int(_column(g, "frozen").astype("boolean").fillna(False).sum()),
                "max_joint_acceleration": float(_column(g, "max_joint_acceleration").max()),
                "max_joint_jerk": float(_column(g, "max_joint_jerk").max()),
                "saturation_switches_mean": _mean(_column(g, "saturation_switches")),
                "step_time_median_us": float(g["step_time_median_us"].median()),
                "step_time_p99_us": float(g["step_time_p99_us"].median()),
            }
        )
    return pd.DataFrame(rows, columns=STRATEGY_COLUMNS)


def _group_rows(tasks: pd.DataFrame, horizon: float, groups: Mapping[str, str]) -> pd.DataFrame:
    frame = tasks.assign(group=tasks["case"].map(groups), t=charged_times(tasks, horizon))
    rows = []
    for (group, priority, strategy), g in frame.dropna(subset=["group"]).groupby(
        ["group", "priority", "strategy"], sort=True
    ):
        rows.append({"group": group, "priority": int(priority), "strategy": strategy,
                     "runs": len(g), "success_rate": float(g["converged"].astype(bool).mean()),
                     "t_median_s": float(np.median(g["t"])),
                     "t_p90_s": float(np.percentile(g["t"], 90))})  # fmt: skip
    return pd.DataFrame(rows, columns=GROUP_COLUMNS)


def level_table(tasks: pd.DataFrame) -> pd.DataFrame:
    """One row per (case, strategy, priority level): a level whose tasks share a priority (the
    feet of a humanoid) converged when all of them did, at the latest of their times; rises,
    inversions are summed and direction errors averaged over its tasks. Levels of one task
    pass unchanged."""
    keys = ["case", "strategy", "priority"]
    if not tasks.duplicated(keys).any():
        return tasks
    converged = tasks.groupby(keys, sort=False)["converged"].transform("all")
    t = tasks.groupby(keys, sort=False)["convergence_time"].transform("max")
    frame = tasks.assign(converged=converged, convergence_time=t.where(converged))
    rules = {c: "first" for c in frame.columns if c not in keys}
    rules.update(task="first", direction_error="mean", direction_error_max="max")
    rules.update({c: "max" for c in ("disturbed_steps", "max_task_acceleration") if c in frame})
    grouped = frame.groupby(keys, as_index=False, sort=True)
    out = grouped.agg(rules)
    for column in ("rise_steps", "inversion_steps"):  # a failed run's level stays missing
        out[column] = grouped[column].sum(min_count=1)[column].astype("Int64")
    return out


def aggregate(
    tasks: pd.DataFrame,
    runs: pd.DataFrame,
    horizon: float,
    shift: float = SHIFT,
    taus: Sequence[float] = PROFILE_TAUS,
    groups: Mapping[str, str] | None = None,
) -> dict[str, pd.DataFrame]:
    """Aggregate the per-task and per-run tables of a suite (see the module docstring).

    Parameters
    ----------
    tasks, runs
        Tables with the columns of :data:`~hqp_compare.schema.TASK_SCHEMA` and
        :data:`~hqp_compare.schema.RUN_SCHEMA`.
    horizon
        Simulated time ``H`` [s] charged to unconverged tasks.
    shift
        ``sh`` [s] of the shifted geometric mean and of the profile ratios.
    taus
        Where the profile table samples ``rho_s(tau)``.
    groups
        Optional case id -> group label (e.g. reachable / conflicting) for a per-group table.

    Returns
    -------
    dict
        ``levels`` (per priority and strategy), ``strategies`` (per strategy), ``ratios``
        (per priority, case and strategy: ``r_cs``), ``profiles`` (``rho_s(tau)`` at ``taus``),
        and ``groups`` when ``groups`` is given; the runs recorded not applicable left out
        (:mod:`.applicability`).
    """
    if not horizon > 0:
        raise ResultsError(f"horizon must be > 0, got {horizon!r}")
    if not shift >= 0:
        raise ResultsError(f"shift must be >= 0, got {shift!r}")
    tasks, runs = without_not_applicable(tasks, runs)  # neither failed nor charged
    if VIOLATION in tasks:  # a violated inequality above the lowest level: disturbed
        tasks = tasks.assign(**{DISTURBED: counted_violations(tasks)})
    tasks = level_table(tasks)
    ratios = profile_ratios(tasks, shift)
    out = {
        "levels": _level_rows(tasks, horizon, shift),
        "strategies": _strategy_rows(tasks, runs),
        "ratios": ratios,
        "profiles": _profile_table(ratios, taus),
    }
    if groups is not None:
        out["groups"] = _group_rows(tasks, horizon, groups)
    return out
