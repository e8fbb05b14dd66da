"""The report of a multi-case suite: aggregate CSVs, figures and ``report.md``.

Files written into the results folder ``out``:

- ``aggregate_levels.csv``, ``aggregate_strategies.csv``, ``aggregate_profiles.csv``,
  ``aggregate_ratios.csv`` (and ``aggregate_groups.csv`` with case groups): the tables of
  :func:`~hqp_compare.metrics.aggregate.aggregate`;
- ``aggregate_ranking.csv``: the verdict (:mod:`hqp_compare.metrics.verdict`, over the cases
  every strategy ran): each strategy's rank, keys and why;
- ``figures/profiles.png``: performance profiles ``rho_s(tau)`` per priority level;
- ``figures/convergence_time_box.png``: convergence times of converged runs per strategy,
  one panel per priority level (success rate under each box);
- ``figures/step_time_box.png``: per-run median step time per strategy (log scale);
- ``report.md``: header (scenario, seed, versions, machine), the ranking with each strategy's
  reason (and a note on the strategies left out as not applicable, which a section names with
  their cases and reason: :mod:`~hqp_compare.metrics.applicability`), then one table per
  section, each under a one-line title (the inequality tasks' violations among them when the
  suite has any: :func:`inequality_table`), sorted by priority, then strategies in the scenario's
  order (the CSVs by priority and strategy label, for stable diffs).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from ..metrics.aggregate import SHIFT, aggregate, performance_profile
from ..metrics.applicability import is_not_applicable, unranked_note, without_not_applicable
from ..metrics.sweep import ranking, reasons
from ..metrics.verdict import RULE
from ..storage import atomic_write, ensure_folder
from .figures import panel_grid, panel_title, place_panels, save_figure
from .markdown import (
    escape_cell,
    header_lines,
    in_order,
    markdown_table,
    not_applicable_section,
    strategy_labels,
    write_report,
)

#: Columns of the two per-level sections of the report.
SUCCESS_COLUMNS = ["priority", "strategy", "runs", "success_rate", "t_median_s", "t_p90_s",
                   "sgm_s", "sgm_ratio"]  # fmt: skip
BEHAVIOUR_COLUMNS = ["priority", "strategy", "rise_rate", "rise_steps_mean", "inversion_rate",
                     "inversion_steps_mean", "direction_error_mean"]  # fmt: skip


def inequality_table(tasks: pd.DataFrame, labels: Sequence[str]) -> pd.DataFrame:
    """Per inequality task (by name) and strategy, over the runs that finished it: ``runs``,
    ``beyond_runs`` (``violation_time > 0``: left the envelope an exact solver is allowed),
    ``max_violation``, the largest ``violation_bound``, ``violation_time_max_s`` and the summed
    ``violation_disturbed_steps`` (:mod:`~hqp_compare.metrics.inequality_metrics`); empty when
    the tables have none."""
    columns = ["task", "strategy", "runs", "beyond_runs", "max_violation", "violation_bound",
               "violation_time_max_s", "violation_disturbed_steps"]  # fmt: skip
    if "max_violation" not in tasks:
        return pd.DataFrame(columns=columns)
    rows = tasks[tasks["max_violation"].notna()]
    out = rows.groupby(["task", "strategy"], sort=True).agg(
        runs=("case", "size"), beyond_runs=("violation_time", lambda t: int((t > 0).sum())),
        max_violation=("max_violation", "max"), violation_bound=("violation_bound", "max"),
        violation_time_max_s=("violation_time", "max"),
        violation_disturbed_steps=("violation_disturbed_steps", "sum"),
    ).reset_index()  # fmt: skip
    return in_order(out, labels, ["task"])[columns]


def profiles_figure(ratios: pd.DataFrame, strategies: list[str], levels: list[int]) -> Figure:
    """Performance profiles ``rho_s(tau)`` of convergence time, one panel per priority level,
    from the ``ratios`` table of :func:`~hqp_compare.metrics.aggregate.aggregate`."""
    finite = ratios["ratio"][np.isfinite(ratios["ratio"])]
    tau_max = max(2.0, float(finite.max()) * 1.1) if len(finite) else 2.0
    grid = np.geomspace(1.0, tau_max, 400)
    fig, axes = panel_grid(len(levels), "Performance profiles of convergence time", legend=1.5)
    for ax, level in zip(axes, levels, strict=True):
        here = ratios[ratios["priority"] == level]
        for s in strategies:
            r = here.loc[here["strategy"] == s, "ratio"]
            if len(r):
                ax.step(grid, performance_profile(r, grid), where="post", label=s)
        ax.set_xscale("log")
        ax.set_ylim(-0.02, 1.02)
        panel_title(ax, f"priority {level} ({here['case'].nunique()} cases)")
        ax.set_xlabel("tau (time / best time)")
        ax.set_ylabel("rho_s(tau)")
        ax.grid(alpha=0.3, which="both")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper right", fontsize=8, title="strategy",
               title_fontsize=8, frameon=False)  # fmt: skip
    return fig


def plot_suite_figures(
    agg: dict[str, pd.DataFrame], tasks: pd.DataFrame, runs: pd.DataFrame, out: Path,
    order: Sequence[str] = (),
) -> list[Path]:
    """Write the suite figures into ``out``, the strategies in ``order`` (the scenario's;
    alphabetical without it); returns the files written."""
    ensure_folder(out)
    present = set(runs["strategy"])
    strategies = [s for s in order if s in present] or sorted(present)
    levels = sorted(int(p) for p in tasks["priority"].unique())
    if not strategies or not levels:
        return []
    profiles = profiles_figure(agg["ratios"], strategies, levels)
    written = [save_figure(profiles, out / "profiles.png")]

    success = agg["levels"].set_index(["priority", "strategy"])["success_rate"]
    fig, axes = panel_grid(  # slanted two-line labels: name and success rate
        len(levels), "Convergence time of converged runs [s]", bottom=1.1, row_gap=1.4
    )
    for ax, level in zip(axes, levels, strict=True):
        here = tasks[(tasks["priority"] == level) & tasks["converged"].astype(bool)]
        data = [here.loc[here["strategy"] == s, "convergence_time"].to_numpy() for s in strategies]
        ax.boxplot([d if d.size else [np.nan] for d in data], showfliers=True)
        ax.set_xticks(range(1, len(strategies) + 1))
        ax.set_xticklabels([f"{s}\n{success.get((level, s), np.nan):.0%}" for s in strategies],
                           fontsize=7, rotation=30, ha="right")  # fmt: skip
        panel_title(ax, f"priority {level} (success rate under the labels)")
        ax.set_ylabel("convergence time [s]")
        ax.grid(alpha=0.3, axis="y")
    written.append(save_figure(fig, out / "convergence_time_box.png"))

    fig = Figure(figsize=(max(4.8, 1.0 * len(strategies) + 2), 3.6))
    ax = fig.subplots()
    place_panels(fig, 1, 1)
    data = [runs.loc[runs["strategy"] == s, "step_time_median_us"].dropna().to_numpy()
            for s in strategies]  # fmt: skip
    ax.boxplot([d if d.size else [np.nan] for d in data], showfliers=True)
    ax.set_xticks(range(1, len(strategies) + 1))
    ax.set_xticklabels(strategies, fontsize=8)
    ax.set_yscale("log")
    ax.set_ylabel("median step time of a run [us]")
    panel_title(ax, "Strategy step time (the strategy alone)")
    ax.grid(alpha=0.3, axis="y", which="both")
    written.append(save_figure(fig, out / "step_time_box.png"))
    return written


def write_suite_report(
    out: Path,
    tasks: pd.DataFrame,
    runs: pd.DataFrame,
    manifest: dict,
    horizon: float,
    *,
    shift: float = SHIFT,
    groups: Mapping[str, str] | None = None,
    figures: bool = True,
) -> dict[str, pd.DataFrame]:
    """Aggregate a suite's tables and write the CSVs, figures and ``out/report.md``.

    Parameters
    ----------
    tasks, runs
        The per-task and per-run tables of the results folder.
    manifest
        Its manifest (for the header).
    horizon
        ``H`` [s] charged to unconverged tasks.
    shift
        Shift [s] of the shifted geometric mean and of the profile ratios.
    groups
        Optional case id -> group label (``reachable`` / ``conflicting``) for a per-group table.
    figures
        Also draw the figures.

    Returns
    -------
    dict
        The aggregates (:func:`~hqp_compare.metrics.aggregate.aggregate`) and ``ranking``.
    """
    agg = aggregate(tasks, runs, horizon, shift=shift, groups=groups)  # n/a runs left out
    agg_tasks = without_not_applicable(tasks, runs)[0]
    agg["ranking"] = ranking(tasks, runs, [], horizon, strategy_labels(manifest))
    for name, frame in agg.items():
        atomic_write(out / f"aggregate_{name}.csv", partial(frame.to_csv, index=False))
    written = (plot_suite_figures(agg, tasks, runs, out / "figures", strategy_labels(manifest))
               if figures else [])  # fmt: skip

    scenario = manifest.get("scenario") or {}
    labels = strategy_labels(manifest)  # the report's tables in the scenario's order
    settings = dict(scenario.get("settings") or {})
    generator = settings.pop("random", None)
    n_cases, n_strategies = runs["case"].nunique(), runs["strategy"].nunique()
    keys = agg["ranking"].drop(columns=["variant", "why"])
    failed = runs[(runs["status"] != "ok") & ~is_not_applicable(runs)]
    failed = failed.sort_values(["case", "strategy"])
    settings_lines = [
        f"- settings: {json.dumps(settings, sort_keys=True)}",
        *([f"- generator: {json.dumps(generator, sort_keys=True)}"] if generator else []),
    ]
    lines = [
        *header_lines(manifest, out, "suite report", settings_lines, with_seed=True),
        f"- runs saved: {len(runs)} of {n_cases} case(s) x {n_strategies} strategies"
        + (
            ""
            if len(runs) == n_cases * n_strategies
            else " (incomplete: profiles and SGM ratios use the cases every strategy ran)"
        )
        + f"; failed runs: {len(failed)}; not applicable: {int(is_not_applicable(runs).sum())}",
        f"- conventions: unconverged tasks charged at the horizon H = {horizon:g} s in medians, "
        f"p90 and SGM; SGM and profile shift {shift * 1e3:g} ms; rates = share of runs with "
        "at least one rise (inversion) step; direction error in rad",
        "",
        f"## Ranking of the strategies ({RULE})",
        "",
        markdown_table(keys.astype(object).where(keys.notna(), "")),  # NA: blank
        "",
        *(f"- {line}" for line in reasons(agg["ranking"], [])),
        *(f"- {line}" for line in unranked_note(runs)),
        "",
        *not_applicable_section(runs),
        f"## Success rate and convergence time per priority level [s] (unconverged = {horizon:g}"
        " s)",
        "",
        markdown_table(in_order(agg["levels"], labels, ["priority"])[SUCCESS_COLUMNS]),
        "",
        "## Rises, inversions and direction error per priority level",
        "",
        markdown_table(in_order(agg["levels"], labels, ["priority"])[BEHAVIOUR_COLUMNS]),
        "",
        "## Performance profiles rho_s(tau) of convergence time per priority level",
        "",
        markdown_table(in_order(agg["profiles"], labels, ["priority"])),
        "",
    ]
    bounds = inequality_table(agg_tasks, labels)
    if len(bounds):
        lines += ["## Inequality tasks: largest violation (task units), the envelope an exact "
                  "solver is allowed, runs and time beyond it (docs/metrics.md)", "",
                  markdown_table(bounds), ""]  # fmt: skip
    if "groups" in agg and not agg["groups"].empty:
        groups_table = in_order(agg["groups"], labels, ["group", "priority"])
        lines += ["## Success rate and convergence time per priority level and target kind",
                  "", markdown_table(groups_table), ""]  # fmt: skip
    lines += [
        "## Per strategy: failures, bound violation [rad/s], step time of the strategy [us]",
        "",
        markdown_table(in_order(agg["strategies"], labels)),
        "",
        "## Failed runs",
        "",
        markdown_table(failed[["case", "strategy", "error"]].assign(error=failed["error"].map(
            escape_cell))) if len(failed) else "none",
        "",
    ]  # fmt: skip
    write_report(out, lines, written)
    return agg
