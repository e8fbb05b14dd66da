"""The results of a scenario run, as pandas tables and matplotlib figures.

:class:`Results` is what :func:`hqp_compare.run` and :func:`hqp_compare.load` return, for a run
kept in memory or a results folder alike. Its tables follow :mod:`hqp_compare.schema` (meanings
and units in ``docs/metrics.md``); the report's tables are computed by the same functions as the
report (:mod:`hqp_compare.metrics.aggregate`, :mod:`hqp_compare.metrics.sweep`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

from ..errors import ResultsError, UsageError
from ..metrics.aggregate import aggregate
from ..metrics.sweep import (
    HORIZON_KEY,
    Axis,
    axes_from_manifest,
    ranking,
    scenario_keys,
    sweep_tables,
    variant_names,
)
from ..simulation.trace import INDEXED, NAMED, joint_names_of, named_trace
from .errors import public

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ..runner.suite import RunRecord

#: Columns of :meth:`Results.violations` per run.
VIOLATION_COLUMNS = ["case", "strategy", "status", "max_bound_violation", "contract_violation",
                     "saturated_fraction", "position_limit_violation",
                     "min_limit_margin"]  # fmt: skip


@dataclass(frozen=True)
class TraceItem:
    """One saved time history: its run (case, strategy label, sweep point) and how to read
    it."""

    case: str
    strategy: str
    point: Mapping[str, object]
    read: Callable[[], pd.DataFrame]


class Results:
    """The tables, traces and report of a scenario run (made by :func:`hqp_compare.run` and
    :func:`hqp_compare.load`, not directly).

    Attributes
    ----------
    tasks
        One row per run and task (:data:`~hqp_compare.schema.TASK_SCHEMA`: convergence time
        [s], final error [task units], rises, inversions, direction error [rad], ...), then
        one column per swept key in a sweep.
    runs
        One row per run (:data:`~hqp_compare.schema.RUN_SCHEMA`: status, bound violation
        [rad/s], position-limit violation [rad], step times [us], ...), then the swept
        columns.
    manifest
        The manifest (versions, machine, scenario summary, settings), as ``manifest.json``.
    axes
        The swept axes (none without a sweep).
    folder
        The results folder (None for a run kept in memory).
    run_record
        What the run did (``done``, ``skipped``, ``failed``, ``wall_time`` [s]); None for
        loaded results.
    broken
        One message per broken run record left out of the tables.
    """

    def __init__(
        self,
        tasks: pd.DataFrame,
        runs: pd.DataFrame,
        manifest: dict,
        *,
        case_specs: Sequence[Mapping[str, object]] = (),
        traces: Sequence[TraceItem] = (),
        records: Sequence[dict] | None = None,
        folder: Path | None = None,
        run_record: RunRecord | None = None,
        broken: Sequence[str] = (),
    ) -> None:
        self.tasks = tasks
        self.runs = runs
        self.manifest = manifest
        self.axes: list[Axis] = axes_from_manifest(manifest)
        self.folder = folder
        self.run_record = run_record
        self.broken = list(broken)
        self._case_specs = [dict(spec) for spec in case_specs]
        self._traces = list(traces)
        self._records = None if records is None else list(records)

    def __repr__(self) -> str:
        where = self.folder if self.folder is not None else "in memory"
        state = "" if self.complete else ", incomplete"
        return (f"<Results of {self.scenario.get('name')!r}: {len(self.runs)} run(s), "
                f"{self.runs['case'].nunique()} case(s){state}, {where}>")  # fmt: skip

    @property
    def complete(self) -> bool:
        """False when the last run into the folder stopped before its end (interrupted or
        killed), or when records it saved are gone since (deleted: its manifest counts them):
        the tables hold what is there; rerunning its command finishes it."""
        return self.manifest.get("complete") is not False

    @property
    def scenario(self) -> dict:
        """The manifest's scenario summary (name, file, sha256, seed, settings, strategies)."""
        return self.manifest.get("scenario") or {}

    @property
    def horizon(self) -> float:
        """The simulated time ``H`` [s] charged to unconverged tasks."""
        horizon = (self.scenario.get("settings") or {}).get("horizon")
        if not isinstance(horizon, (int, float)) or not horizon > 0:
            raise ResultsError("the manifest gives no horizon (scenario.settings.horizon)")
        return float(horizon)

    @property
    def cases(self) -> pd.DataFrame:
        """One row per case (and sweep point): its spec (``id``, robot, ``q0`` [rad], tasks,
        ``lower``/``upper`` [rad/s], ``dt``/``horizon`` [s], a random case's ``params``), as
        ``cases.jsonl``; a single case's is its record in the manifest (robot, limits,
        targets [m])."""
        specs = self._case_specs
        if not specs and "case" in self.scenario:
            ids = self.runs["case"].unique()
            specs = [{"id": ids[0] if len(ids) else self.scenario.get("name"),
                      **self.scenario["case"]}]  # fmt: skip
        return pd.DataFrame(specs)

    # -- traces ------------------------------------------------------------------------------

    @public
    def traces(
        self,
        case: str | Iterable[str] | None = None,
        strategy: str | Iterable[str] | None = None,
        wide: bool = True,
        point: Mapping[str, object] | None = None,
    ) -> pd.DataFrame:
        """The saved time histories of the runs of ``case`` and ``strategy`` (default: all;
        a name or several), at the sweep ``point`` (the values of some axes; default: all).

        Wide (the default): one row per run and sample ``t_0..t_N`` with ``case``,
        ``strategy``, ``step``, ``t`` [s], ``q[<coordinate>]`` [rad or m], ``qdot[<joint>]``
        and its box ``qdot_min[<joint>]``, ``qdot_max[<joint>]`` [rad/s] (NaN at ``t_N``),
        ``error[<task>]`` (``||e_k||``, task units) and ``tol[<task>]``, ``scale[level <l>]``
        (scale factors, NaN where a strategy has none), ``step_time_us`` [us], ``failed``,
        then the swept columns (:mod:`hqp_compare.simulation.trace`; a results-format-2
        folder's index-named columns are renamed so). Long (``wide=False``): the named
        columns melted into ``quantity`` (``q``, ``qdot``, ``error``, ...), ``name`` (joint,
        task or level) and ``value``, one row per run, sample and value.

        Raises ResultsError when no traces were kept (run with ``traces=True``, or every run
        failed) or none match.
        """
        if not self._traces:
            raise ResultsError(self._no_traces())
        cases, strategies = _names(case), _names(strategy)
        frames = []
        for item in self._traces:
            if cases is not None and item.case not in cases:
                continue
            if strategies is not None and item.strategy not in strategies:
                continue
            if point is not None and any(item.point.get(k) != v for k, v in point.items()):
                continue
            frame = self._named(item.read(), item.case)
            frames.append(frame.assign(**{a.key: item.point.get(a.key) for a in self.axes}))
        if not frames:
            raise ResultsError(f"no traces of case {case!r}, strategy {strategy!r}"
                               + (f", point {dict(point)!r}" if point else "")
                               + f"; traces are kept of {len(self._traces)} run(s)")  # fmt: skip
        frame = pd.concat(frames, ignore_index=True)
        return frame if wide else _long(frame)

    def _named(self, frame: pd.DataFrame, case: str) -> pd.DataFrame:
        """A trace of ``case`` with the column names of :meth:`traces` (a results-format-2
        trace renamed, by the case's tasks and its robot's joints)."""
        if not any(INDEXED.fullmatch(str(c)) for c in frame.columns):
            return frame
        tasks = self.tasks[self.tasks["case"] == case]
        tasks = tasks[tasks["strategy"] == tasks["strategy"].iloc[0]].drop_duplicates("task")
        specs = [s for s in self._case_specs if s.get("id") == case]
        record = specs[0] if specs else self.scenario.get("case") or {}
        return named_trace(frame, tasks["task"].tolist(), tasks["priority"].tolist(),
                           joint_names_of(record))  # fmt: skip

    def _no_traces(self) -> str:
        """Why no traces are kept: they were not asked for, or no run keeping one finished."""
        if not (self.manifest.get("settings") or {}).get("traces"):
            return "no traces were kept: run with traces=True (the default for a single case)"
        failed = self.runs.loc[self.runs["status"] != "ok", "error"]
        first = f": {failed.iloc[0]}" if len(failed) else ""
        return (f"no traces were kept: no run with a trace finished ({len(failed)} of "
                f"{len(self.runs)} run(s) failed{first})")  # fmt: skip

    # -- the report's tables -----------------------------------------------------------------

    @public
    def by_priority(self) -> pd.DataFrame:
        """Per priority level and strategy: ``success_rate``, convergence times charged at the
        horizon (``t_median_s``, ``t_p90_s``, shifted geometric mean ``sgm_s`` [s]), rise and
        inversion rates, direction error [rad] (a suite's ``levels`` aggregate; in a sweep,
        per scenario point and variant, with Wilson bands). For a single case (no sweep): the
        per-task table, one row per strategy and task."""
        if self.axes:
            return sweep_tables(self.tasks, self.runs, self.axes, self.horizon)["levels"]
        if self.scenario.get("cases") == 1:
            return self.tasks
        return self._aggregate()["levels"]

    @public
    def by_strategy(self) -> pd.DataFrame:
        """Per strategy: runs, failures, bound violation [rad/s] and the strategy's step time
        [us] (the report's per-strategy table; in a sweep, per scenario point and variant)."""
        if self.axes:
            return sweep_tables(self.tasks, self.runs, self.axes, self.horizon)["strategies"]
        return self._aggregate()["strategies"]

    @public
    def violations(self, per: str = "run") -> pd.DataFrame:
        """Bound and position-limit violations.

        ``per="run"``: one row per run with ``status``, ``max_bound_violation`` (largest
        distance of ``qdot`` outside the step's box [rad/s]), ``contract_violation`` (a
        strategy claiming ``respects_bounds`` left the box), ``saturated_fraction`` (share of
        steps with a joint at a bound), ``position_limit_violation`` (largest distance of
        ``q`` outside its limits [rad or m]) and ``min_limit_margin`` (NaN without position
        limits), then the swept columns. ``per="strategy"``: per strategy (variant and point in
        a sweep), ``runs``, the largest violations, the number of runs with a contract
        violation, the mean saturated fraction and the smallest margin.
        """
        keys = [a.key for a in self.axes]
        table = self.runs[[*VIOLATION_COLUMNS, *keys]]
        if per == "run":
            return table.reset_index(drop=True)
        if per != "strategy":
            raise UsageError(f"per must be 'run' or 'strategy', got {per!r}")
        by = [*scenario_keys(self.axes), "strategy"]
        table = table.assign(strategy=variant_names(table, self.axes))
        grouped = table.groupby(by, sort=True, dropna=False)
        return grouped.agg(
            runs=("case", "size"),
            max_bound_violation=("max_bound_violation", "max"),
            contract_violations=("contract_violation", lambda x: int(x.fillna(False).sum())),
            saturated_fraction_mean=("saturated_fraction", "mean"),
            position_limit_violation=("position_limit_violation", "max"),
            min_limit_margin=("min_limit_margin", "min"),
        ).reset_index()

    @public
    def profiles(self) -> pd.DataFrame:
        """Performance profiles of convergence time: per priority level and strategy, the
        share ``rho_s(tau)`` of cases solved within ``tau`` times the best strategy's time, at
        the report's ``tau`` values (in a sweep, per scenario point, with variants as
        strategies)."""
        if not self.axes:
            return self._aggregate()["profiles"]
        return pd.concat([agg["profiles"].assign(**values)
                          for values, agg in self._point_aggregates()],
                         ignore_index=True)  # fmt: skip

    @public
    def ranking(self) -> pd.DataFrame:
        """The verdict on the strategies (variants in a sweep) at each scenario point, over the
        cases all of them ran: per priority level in order, the runs whose level was never
        disturbed, then those where it converged (exact counts), then the charged convergence
        time (tied unless a paired test, or a tolerance on fewer than 10 cases, separates
        them); rank 1 is best, a variant's rank is 1 + the number that beat it. Columns: the
        point's, ``rank``, ``variant``, ``strategy``, the strategy axes', per level ``k``
        ``undisturbed_p{k}``, ``success_p{k}``, ``cases_p{k}``, ``t_median_s_p{k}`` [s], and
        ``why``, the reason in words; rows by point, rank and the scenario's order. See
        :mod:`hqp_compare.metrics.verdict` and ``docs/metrics.md#verdict``. Without a sweep,
        one ranking of all strategies."""
        from ..reporting.markdown import strategy_labels

        return ranking(self.tasks, self.runs, self.axes, self.horizon,
                       strategy_labels(self.manifest))  # fmt: skip

    def _aggregate(self) -> dict[str, pd.DataFrame]:
        return aggregate(self.tasks, self.runs, self.horizon)

    def _point_aggregates(self) -> list[tuple[dict, dict[str, pd.DataFrame]]]:
        """Per scenario point of a sweep: its values and the aggregates of its runs, with
        variants as strategies (at the point's own horizon where the horizon is swept)."""
        keys = scenario_keys(self.axes)
        tasks = self.tasks.assign(strategy=variant_names(self.tasks, self.axes))
        runs = self.runs.assign(strategy=variant_names(self.runs, self.axes))
        if not keys:
            return [({}, aggregate(tasks, runs, self.horizon))]
        out = []
        for values, here in tasks.groupby(keys, sort=True, dropna=False):
            point = dict(zip(keys, values if isinstance(values, tuple) else (values,),
                             strict=True))  # fmt: skip
            mask = (runs[keys] == pd.Series(point)).all(axis=1)
            horizon = float(point.get(HORIZON_KEY, self.horizon))
            out.append((point, aggregate(here, runs[mask], horizon)))
        return out

    # -- report and figures ------------------------------------------------------------------

    @public
    def report(self, path: str | Path | None = None) -> Path:
        """Write the report the CLI writes (tables, aggregates, ``report.md``, figures) into
        ``path`` (default: the results folder); results kept in memory, or loaded from
        another folder, are first written there as a results folder (``path`` must then be
        new or empty). Returns the path of ``report.md``."""
        from ..reporting.folder_report import write_results
        from ..storage import FolderLock, ResultStore, check_output_kind, writable_folder

        if path is None and self.folder is None:
            raise UsageError("these results are in memory: give report(path), the folder to "
                             "write them and their report into")  # fmt: skip
        target = Path(path) if path is not None else self.folder
        assert target is not None
        writable_folder(target, what="report folder")
        check_output_kind(target, bench=False, what="report folder")
        with FolderLock(target):
            existing = ResultStore(target).manifest()
            if existing is None:
                self._write_folder(target)
            elif not self._same_run(existing):
                raise ResultsError(f"{target} holds other results: give a new or empty folder")
            write_results(target, self.manifest, traces=bool(self._traces))
        return target / "report.md"

    def _same_run(self, manifest: Mapping[str, object]) -> bool:
        """Whether ``manifest`` is of the run these results are of."""
        theirs = manifest.get("scenario") or {}
        assert isinstance(theirs, Mapping)
        return (manifest.get("created") == self.manifest.get("created")
                and theirs.get("sha256") == self.scenario.get("sha256"))  # fmt: skip

    def _write_folder(self, target: Path) -> None:
        """Write these results into ``target`` as a results folder (while holding its lock)."""
        from functools import partial

        from ..reporting import write_manifest
        from ..storage import ResultStore, atomic_write

        store = ResultStore(target, scenario=self.scenario.get("sha256"))
        write_manifest(target, self.manifest)
        if self._records is not None:
            for record in self._records:
                store.save(record)
        else:
            for name, table in (("tasks", self.tasks), ("runs", self.runs)):
                atomic_write(target / f"{name}.parquet", partial(table.to_parquet, index=False))
        for item in self._traces:
            store.save_trace(item.case, item.strategy, item.read(), item.point)
        store.update_cases(self._case_specs)

    def _case_traces(self, case: str | None, point: Mapping[str, object] | None
                     ) -> tuple[pd.DataFrame, list[str], list[int]]:  # fmt: skip
        """The traces of one case (the only one when ``case`` is None) at one scenario point,
        a run per variant (named in ``strategy``), its task names in priority order and their
        priority levels."""
        from ..reporting.markdown import in_order, strategy_labels

        frame = self.traces(case=case, point=point)
        if frame["case"].nunique() > 1:
            raise UsageError(f"traces of {frame['case'].nunique()} cases are kept: give case=..., "
                             f"one of {sorted(frame['case'].unique())[:5]}")  # fmt: skip
        keys = scenario_keys(self.axes)
        if keys and len(frame[keys].drop_duplicates()) > 1:
            raise UsageError("traces of several sweep points are kept: give point={key: value} "
                             f"for {', '.join(keys)}")  # fmt: skip
        tasks = self.tasks[self.tasks["case"] == frame["case"].iloc[0]]
        first = tasks[tasks["strategy"] == tasks["strategy"].iloc[0]]  # a row per task and point
        names = first.sort_values("priority", kind="stable").drop_duplicates(["priority", "task"])
        frame = in_order(frame, strategy_labels(self.manifest))
        return (frame.assign(strategy=variant_names(frame, self.axes)), names["task"].tolist(),
                names["priority"].tolist())  # fmt: skip

    @public
    def plot_errors(self, case: str | None = None, by_task: bool = False,
                    point: Mapping[str, object] | None = None) -> Figure:  # fmt: skip
        """Task-error norms ``||e_k||`` (task units) over time [s] of one case (default: the
        only one) at one scenario ``point`` of a sweep: one panel per strategy (variant), or
        with ``by_task`` one per task with every strategy (log scale)."""
        from ..reporting.figures import errors_by_task_figure, errors_figure

        build = errors_by_task_figure if by_task else errors_figure
        return build(*self._case_traces(case, point))

    @public
    def plot_joint_velocities(self, case: str | None = None, zoom: float = 0.5,
                              point: Mapping[str, object] | None = None) -> Figure:  # fmt: skip
        """Joint velocities [rad/s] of one case over the first ``zoom`` seconds, one panel per
        strategy."""
        from ..reporting.figures import joint_velocities_figure

        return joint_velocities_figure(self._case_traces(case, point)[0], zoom)

    @public
    def plot_scales(self, case: str | None = None,
                    point: Mapping[str, object] | None = None) -> Figure:  # fmt: skip
        """Scale factors in [0, 1] over time [s] of the strategies that have them (alpha),
        one panel per strategy."""
        from ..reporting.figures import scales_figure

        figure = scales_figure(*self._case_traces(case, point))
        if figure is None:
            raise ResultsError("no strategy of these runs has scale factors")
        return figure

    @public
    def plot_profiles(self) -> Figure:
        """Performance profiles ``rho_s(tau)`` of convergence time, one panel per priority
        level (the report's ``profiles.png``; not for a sweep: see :meth:`profiles`)."""
        from ..reporting.suite_report import profiles_figure

        if self.axes:
            raise UsageError("a sweep's profiles are per grid point: see profiles()")
        ratios = self._aggregate()["ratios"]
        strategies = sorted(self.runs["strategy"].unique())
        levels = sorted(int(p) for p in self.tasks["priority"].unique())
        return profiles_figure(ratios, strategies, levels)


def _names(value: str | Iterable[str] | None) -> set[str] | None:
    if value is None:
        return None
    return {value} if isinstance(value, str) else set(value)


def _long(frame: pd.DataFrame) -> pd.DataFrame:
    """The long form of wide traces (see :meth:`Results.traces`)."""
    named = [c for c in frame.columns if NAMED.fullmatch(c)]
    ids = [c for c in frame.columns if c not in named]
    long = frame.melt(id_vars=ids, value_vars=named, var_name="column", value_name="value")
    parts = long["column"].str.extract(NAMED.pattern)
    long = long.assign(quantity=parts[0].astype("string"), name=parts[1].astype("string"))
    return long.drop(columns="column")[[*ids, "quantity", "name", "value"]]

