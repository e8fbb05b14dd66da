"""Aggregates of a parameter sweep: per scenario point, strategy variant and priority level,
per swept axis (pooled over the other axes), and the ranking of the variants at each point.

A sweep has *axes*: a scenario axis (``limits.velocity_scale``) changes every strategy's runs,
a strategy axis (``strategies.hqp.solver``) multiplies the runs of one strategy label only. The
result tables carry one column per axis, named by its key (missing where it does not apply). A
*scenario point* is a tuple of values of the scenario axes; a *variant* is a strategy label
with the values of its own axes, named ``hqp[solver=osqp]`` (the last key component), or the
label alone when it has none.

With ``n`` runs of a group and ``k`` successes, ``p = k / n`` and ``z = 1.959964`` (95 %), the
Wilson score band is

    lo, hi = (p + z^2 / 2n -+ z sqrt(p (1 - p) / n + z^2 / 4n^2)) / (1 + z^2 / n)

(NaN for ``n = 0``). Per group of (run, priority level) rows, after :func:`level_table`:

- ``success_rate``, ``success_lo``, ``success_hi``: share of runs whose level converged, band;
- ``t_median_s``, ``t_q25_s``, ``t_q75_s``: median and quartiles (linear interpolation) of the
  convergence times charged at the horizon (:func:`charged_times`; at each run's own horizon
  when ``simulation.horizon`` is swept);
- ``rise_rate``, ``rise_lo``, ``rise_hi``: share of runs with ``rise_steps > 0`` and its band,
  over the runs that finished (a failed run's rises are unknown).

Per group of runs: ``runs``, ``failed_runs`` (status not ``ok``), and ``step_time_median_us``,
``step_time_q25_us``, ``step_time_q75_us``: median and quartiles over the finished runs of each
run's median step time [us].

The ranking at a scenario point is the verdict of :mod:`.verdict` (per level in priority
order: runs never disturbed, then successes, as exact counts, then charged times, tied
statistically; rank = 1 + the number of variants that beat it), over the cases all of the
point's variants ran, as a suite's profiles are (:func:`~.aggregate.common_cases`): every case
in a finished sweep, fewer at the points an interrupted run left partial
(:func:`partial_points`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from ..errors import ResultsError
from .aggregate import charged_times, common_cases, level_table
from .applicability import without_not_applicable, without_unranked
from .inequality_metrics import VIOLATION, counted_violations
from .verdict import BOUND, DISTURBED, FROZEN, LEVEL_KEYS, SMOOTHNESS, VIOLATED, verdict

#: Two-sided 95 % normal quantile of the Wilson bands.
Z95 = 1.959963984540054
#: The swept key whose value, where swept, replaces the ``horizon`` argument.
HORIZON_KEY = "simulation.horizon"

LEVEL_METRICS = ["runs", "success_rate", "success_lo", "success_hi", "t_median_s", "t_q25_s",
                 "t_q75_s", "rise_rate", "rise_lo", "rise_hi"]  # fmt: skip
RUN_METRICS = ["runs", "failed_runs", "step_time_median_us", "step_time_q25_us",
               "step_time_q75_us"]  # fmt: skip


@dataclass(frozen=True)
class Axis:
    """One swept key with its values; ``strategy`` is the label a strategy axis belongs to
    (None for a scenario axis)."""

    key: str
    values: tuple[Any, ...]
    strategy: str | None = None

    @classmethod
    def from_manifest(cls, entry: Mapping[str, Any]) -> Axis:
        """An axis from one entry of ``manifest["scenario"]["sweep"]["axes"]``."""
        try:
            return cls(str(entry["key"]), tuple(entry["values"]), entry.get("strategy"))
        except (KeyError, TypeError) as exc:
            raise ResultsError(f"malformed sweep axis in the manifest: {entry!r}") from exc

    @property
    def name(self) -> str:
        """The last component of the key (``solver`` for ``strategies.hqp.solver``)."""
        return self.key.rsplit(".", 1)[-1]


def axes_from_manifest(manifest: Mapping[str, Any]) -> list[Axis]:
    """The axes of a sweep folder's manifest (none for a plain run or suite)."""
    sweep = (manifest.get("scenario") or {}).get("sweep") or {}
    return [Axis.from_manifest(a) for a in sweep.get("axes") or []]


def scenario_keys(axes: Sequence[Axis]) -> list[str]:
    """The keys of the scenario axes: the columns of a scenario point."""
    return [a.key for a in axes if a.strategy is None]


def format_value(value: object) -> str:
    """An axis value as written in a variant name (numbers with ``%g``)."""
    if isinstance(value, (bool, np.bool_)):
        return str(bool(value))
    if isinstance(value, (int, float, np.integer, np.floating)):
        return f"{value:g}"
    return str(value)


def variant_name(label: str, values: Mapping[str, object]) -> str:
    """``label[name=value,...]`` for the strategy axes ``values`` (key -> value), or ``label``."""
    if not values:
        return label
    inner = ",".join(f"{k.rsplit('.', 1)[-1]}={format_value(v)}" for k, v in values.items())
    return f"{label}[{inner}]"


def wilson(successes: np.ndarray, n: np.ndarray, z: float = Z95) -> tuple[np.ndarray, np.ndarray]:
    """The Wilson score band ``(lo, hi)`` of ``successes`` out of ``n`` (NaN where ``n = 0``)."""
    k, n = np.asarray(successes, dtype=float), np.asarray(n, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        p = k / n
        denominator = 1 + z**2 / n
        centre = (p + z**2 / (2 * n)) / denominator
        half = z * np.sqrt(p * (1 - p) / n + z**2 / (4 * n**2)) / denominator
    return centre - half, centre + half


def _check_columns(frame: pd.DataFrame, axes: Sequence[Axis], name: str) -> None:
    missing = [a.key for a in axes if a.key not in frame.columns]
    if missing:
        raise ResultsError(f"the {name} table has no column for the swept key(s) {missing}")


def variant_names(frame: pd.DataFrame, axes: Sequence[Axis], skip: str | None = None) -> list[str]:
    """The variant name of each row of a results table, leaving the axis ``skip`` out."""
    own: dict[str, list[Axis]] = {}
    for a in axes:
        if a.strategy is not None and a.key != skip:
            own.setdefault(a.strategy, []).append(a)
    labels = frame["strategy"].astype(str).tolist()
    columns = {a.key: frame[a.key].tolist() for group in own.values() for a in group}
    return [variant_name(label, {a.key: columns[a.key][i] for a in own.get(label, [])})
            for i, label in enumerate(labels)]  # fmt: skip


def variants(frame: pd.DataFrame, axes: Sequence[Axis], skip: str | None = None) -> pd.DataFrame:
    """The variants of a results table, one row each (``variant``, ``strategy``, the strategy
    axes' columns), in their stable order: by label, then by each strategy axis's value.
    With ``skip``, that axis is left out of the names (the lines of its own plots)."""
    keys = [a.key for a in axes if a.strategy is not None and a.key != skip]
    table = frame[["strategy", *keys]].assign(variant=variant_names(frame, axes, skip))
    table = table.drop_duplicates("variant")
    table = table.sort_values(["strategy", *keys], na_position="first", kind="stable")
    return table[["variant", "strategy", *keys]].reset_index(drop=True)


def _order(frame: pd.DataFrame, by: Sequence[str], order: Mapping[str, int]) -> pd.DataFrame:
    """``frame`` sorted by ``by``, the ``variant`` column in ``order``."""

    def key(column: pd.Series) -> pd.Series:
        return column.map(order) if column.name == "variant" else column

    return frame.sort_values(list(by), key=key, kind="stable", ignore_index=True)


def _levels_frame(tasks: pd.DataFrame, axes: Sequence[Axis], horizon: float) -> pd.DataFrame:
    """One row per (run, priority level), levels combined by :func:`level_table`, with
    ``variant``, the charged time ``t`` [s], ``rise`` (1.0 if ``rise_steps > 0``, else 0.0;
    NaN when a task of the level has no rise count: a failed run), ``disturbed_steps`` (the
    level's, NA where not checked or the tables predate the check; an inequality of the level
    violated beyond its envelope counts as disturbed above the lowest level:
    :func:`~.inequality_metrics.counted_violations`) and, with inequality columns,
    ``inequality_violated`` (some inequality of the level was)."""
    points = scenario_keys(axes)
    frame = tasks.assign(variant=variant_names(tasks, axes), source=tasks["case"])
    if DISTURBED not in frame:
        frame[DISTURBED] = pd.NA
    run = frame.groupby([*points, "variant", "case"], dropna=False, sort=False).ngroup()
    frame = frame.assign(case=run.astype(str))  # one id per run, so a level stays in its run
    violated = (frame[VIOLATION].astype(float) > 0) if VIOLATION in frame else None
    frame[DISTURBED] = counted_violations(frame)  # a violated inequality above: disturbed
    keys = ["case", "strategy", "priority"]
    by = [frame[k] for k in keys]
    violated = None if violated is None else violated.groupby(by).any()
    unknown = frame["rise_steps"].isna().groupby(by).any()
    disturbed = frame[DISTURBED].astype("Float64").groupby(by).max().where(
        ~frame[DISTURBED].isna().groupby(by).any())  # fmt: skip
    frame = level_table(frame)
    index = pd.MultiIndex.from_frame(frame[keys])
    unknown = unknown.reindex(index).to_numpy()
    extra = {} if violated is None else {VIOLATED: violated.reindex(index).to_numpy()}
    rise = (frame["rise_steps"].astype(float) > 0).astype(float).where(~unknown)
    t = charged_times(frame, frame[HORIZON_KEY].astype(float) if HORIZON_KEY in points else horizon)
    return frame.assign(converged=frame["converged"].astype(bool), rise=rise, t=t,
                        case=frame["source"], **{DISTURBED: disturbed.reindex(index).to_numpy()},
                        **extra).drop(columns="source")  # fmt: skip


def _quartiles(groups: Any, column: str) -> pd.DataFrame:
    """The 25, 50 and 75 % quantiles (linear interpolation, NaN skipped) of ``column``."""
    return groups[column].quantile([0.25, 0.5, 0.75]).unstack().reindex(columns=[0.25, 0.5, 0.75])


def _level_stats(frame: pd.DataFrame, by: list[str]) -> pd.DataFrame:
    groups = frame.groupby(by, sort=False, dropna=False)
    out = groups.agg(runs=("converged", "size"), successes=("converged", "sum"),
                     rise_runs=("rise", "count"), rises=("rise", "sum"))  # fmt: skip
    q = _quartiles(groups, "t")
    out["success_rate"] = out["successes"] / out["runs"]
    out["success_lo"], out["success_hi"] = wilson(out["successes"], out["runs"])
    out["t_median_s"], out["t_q25_s"], out["t_q75_s"] = q[0.5], q[0.25], q[0.75]
    out["rise_rate"] = out["rises"] / out["rise_runs"].where(out["rise_runs"] > 0)
    out["rise_lo"], out["rise_hi"] = wilson(out["rises"], out["rise_runs"])
    return out.reset_index()[[*by, *LEVEL_METRICS]]


def _run_stats(frame: pd.DataFrame, by: list[str]) -> pd.DataFrame:
    frame = frame.assign(failed=(frame["status"] != "ok").astype("int64"))
    groups = frame.groupby(by, sort=False, dropna=False)
    out = groups.agg(runs=("status", "size"), failed_runs=("failed", "sum"))
    q = _quartiles(groups, "step_time_median_us")
    out["step_time_median_us"], out["step_time_q25_us"] = q[0.5], q[0.25]
    out["step_time_q75_us"] = q[0.75]
    return out.reset_index()[[*by, *RUN_METRICS]]


def _attach(
    stats: pd.DataFrame, table: pd.DataFrame, points: list[str], by: list[str]
) -> pd.DataFrame:
    """``stats`` with the variants' label and strategy-axis columns after ``variant``."""
    merged = stats.merge(table, on="variant", how="left", validate="many_to_one")
    order = {v: i for i, v in enumerate(table["variant"])}
    rest = [c for c in stats.columns if c not in (*points, "variant")]
    columns = [*points, *table.columns, *rest]
    return _order(merged[columns], [*points, *by], order)


def _marginal(
    levels: pd.DataFrame, runs: pd.DataFrame, axes: Sequence[Axis]
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Per axis: the level and run statistics per value of that axis and line, over the runs
    the axis applies to, pooling the runs of all the other axes' values. The line of a
    scenario axis is a variant; that of a strategy axis is its strategy's variant without
    this axis."""
    level_parts: list[pd.DataFrame] = []
    run_parts: list[pd.DataFrame] = []
    for a in axes:
        # the runs the axis applies to: its strategy's, and the cases it sweeps (in a file with
        # its own case and a random suite, limits.* sweeps the one, random.limits.* the others)
        lv, rn = levels[levels[a.key].notna()], runs[runs[a.key].notna()]
        if lv.empty:
            continue
        table = variants(rn, axes, skip=a.key)
        order = {v: i for i, v in enumerate(table["variant"])}
        lv = lv.assign(variant=variant_names(lv, axes, skip=a.key))
        rn = rn.assign(variant=variant_names(rn, axes, skip=a.key))
        for frame, stats, parts, by in (
            (lv, _level_stats, level_parts, ["variant", "priority"]),
            (rn, _run_stats, run_parts, ["variant"]),
        ):
            part = _order(stats(frame, [a.key, *by]), [a.key, *by], order)
            part = part.rename(columns={a.key: "value"}).astype({"value": object})
            parts.append(part.assign(axis=a.key)[["axis", "value", *part.columns[1:]]])
    empty_levels = pd.DataFrame(columns=["axis", "value", "variant", "priority", *LEVEL_METRICS])
    empty_runs = pd.DataFrame(columns=["axis", "value", "variant", *RUN_METRICS])
    return (pd.concat(level_parts, ignore_index=True) if level_parts else empty_levels,
            pd.concat(run_parts, ignore_index=True) if run_parts else empty_runs)  # fmt: skip


def _per_point(
    levels: pd.DataFrame, runs: pd.DataFrame, axes: Sequence[Axis]
) -> dict[str, pd.DataFrame]:
    """The ``levels`` and ``strategies`` tables of :func:`sweep_tables` from the frame of
    :func:`_levels_frame` and the runs with their ``variant``."""
    points = scenario_keys(axes)
    table = variants(runs, axes)
    level_stats = _level_stats(levels, [*points, "variant", "priority"])
    run_stats = _run_stats(runs, [*points, "variant"])
    return {
        "levels": _attach(level_stats, table, points, ["variant", "priority"]),
        "strategies": _attach(run_stats, table, points, ["variant"]),
    }


def _check_inputs(
    tasks: pd.DataFrame, runs: pd.DataFrame, axes: Sequence[Axis], horizon: float
) -> None:
    if not horizon > 0:
        raise ResultsError(f"horizon must be > 0, got {horizon!r}")
    _check_columns(tasks, axes, "tasks")
    _check_columns(runs, axes, "runs")


def sweep_tables(
    tasks: pd.DataFrame, runs: pd.DataFrame, axes: Sequence[Axis], horizon: float
) -> dict[str, pd.DataFrame]:
    """The tables of a sweep (definitions in the module docstring).

    Parameters
    ----------
    tasks, runs
        The results tables: the schema's columns plus one column per swept key.
    axes
        The swept axes (empty for a plain suite: one scenario point).
    horizon
        ``H`` [s] charged to unconverged tasks (a swept ``simulation.horizon`` overrides it).

    Returns
    -------
    dict
        ``levels``: per scenario point, variant and priority level (the point's columns, then
        ``variant``, ``strategy``, the strategy axes' columns, ``priority`` and
        :data:`LEVEL_METRICS`); ``strategies``: per scenario point and variant
        (:data:`RUN_METRICS`); ``axis_levels`` and ``axis_strategies``: the same per axis
        (``axis``, ``value``, ``variant``), pooled over the other axes' values. Rows sorted by
        point, variant (label, then strategy-axis values) and priority. The runs recorded
        not applicable are left out (:mod:`.applicability`).
    """
    _check_inputs(tasks, runs, axes, horizon)
    tasks, runs = without_not_applicable(tasks, runs)  # neither failed nor charged
    levels = _levels_frame(tasks, axes, horizon)
    runs = runs.assign(variant=variant_names(runs, axes))
    axis_levels, axis_strategies = _marginal(levels, runs, axes)
    return {**_per_point(levels, runs, axes), "axis_levels": axis_levels,
            "axis_strategies": axis_strategies}  # fmt: skip


def _compared(tasks: pd.DataFrame, axes: Sequence[Axis]) -> np.ndarray:
    """Which task rows are of a case that all the variants of their scenario point ran."""
    frame = tasks.assign(variant=variant_names(tasks, axes))
    return common_cases(frame, scenario_keys(axes), "variant")


def partial_points(tasks: pd.DataFrame, axes: Sequence[Axis]) -> pd.DataFrame:
    """The scenario points whose variants did not all run the same cases (as an interrupted run
    leaves them): the point's columns, ``cases`` run there and ``compared``, those all of its
    variants ran, on which :func:`ranking` compares them, and ``missing``, the variants of
    the sweep with no run there at all (left out of its ranking)."""
    points = scenario_keys(axes)
    frame = tasks.assign(variant=variant_names(tasks, axes))
    frame = frame.assign(compared=frame["case"].where(common_cases(frame, points, "variant")))
    every = set(frame["variant"])
    groups = frame.groupby(points or np.zeros(len(frame)), dropna=False, sort=True)
    absent = ("variant", lambda v: ", ".join(sorted(every - set(v))))
    counts = groups.agg(cases=("case", "nunique"), compared=("compared", "nunique"),
                        missing=absent)  # fmt: skip
    counts = counts.reset_index(drop=not points)
    uneven = (counts["compared"] < counts["cases"]) | (counts["missing"] != "")
    return counts[uneven].reset_index(drop=True)


def variant_order(
    frame: pd.DataFrame, axes: Sequence[Axis], order: Sequence[str] = ()
) -> list[str]:
    """The variants of a results table in the scenario's order: by the position of their label
    in ``order`` (labels it lacks after the others, by name), then by their own axes' values."""
    table = variants(frame, axes)
    position = {label: i for i, label in enumerate(order)}
    where = table["strategy"].map(lambda label: position.get(label, len(position)))
    return table["variant"].loc[where.sort_values(kind="stable").index].tolist()


def _level_columns(priorities: Sequence[int]) -> list[str]:
    return [f"{key}_p{p}" for p in priorities for key in LEVEL_KEYS]


def ranking(
    tasks: pd.DataFrame,
    runs: pd.DataFrame,
    axes: Sequence[Axis],
    horizon: float,
    order: Sequence[str] = (),
) -> pd.DataFrame:
    """The verdict (:func:`~.verdict.verdict`) at each scenario point, over the cases all of
    the point's variants ran, with the point's sample period ``T = H / steps`` of its finished
    runs.

    ``order`` gives the strategy labels in the scenario's order, which ties and rows follow.
    Returns one row per scenario point and variant: the point's columns, ``rank`` (1 = best),
    ``variant``, ``strategy``, the strategy axes' columns, per level ``undisturbed_p{k}``,
    ``success_p{k}``, ``cases_p{k}`` (counts), ``t_median_s_p{k}``, and ``why``; sorted by
    point, rank and the scenario's order. A variant with a run recorded not applicable at a
    point is left out of that point's ranking (:mod:`.applicability`; the reports name it).
    """
    _check_inputs(tasks, runs, axes, horizon)
    points = scenario_keys(axes)
    keys = [*points, "variant"]  # a variant with an n/a run at a point is not ranked there
    named = runs.assign(variant=variant_names(runs, axes))
    tasks = without_unranked(tasks.assign(variant=variant_names(tasks, axes)), named,
                             keys).drop(columns="variant")  # fmt: skip
    runs = without_unranked(named, named, keys).drop(columns="variant")
    names = variant_order(runs, axes, order)
    info = variants(runs, axes)
    levels = _levels_frame(tasks[_compared(tasks, axes)], axes, horizon)
    runs = runs.assign(variant=variant_names(runs, axes), failed=runs["status"] != "ok")
    spans = runs[HORIZON_KEY].astype(float) if HORIZON_KEY in points else horizon
    steps = runs["steps"].astype(float)
    runs["period"] = (spans / steps).where(~runs["failed"] & (steps > 0))
    if FROZEN in runs:
        runs[FROZEN] = runs[FROZEN].astype("boolean").fillna(False).astype(bool)
    keys = [*points, "variant", "case"]
    optional = [FROZEN, BOUND, *(c for c, _ in SMOOTHNESS)]
    extra = ["failed", "period", *(c for c in optional if c in runs)]
    levels = levels.merge(runs[[*keys, *extra]], on=keys, how="left", validate="many_to_one")
    levels["failed"] = levels["failed"].astype("boolean").fillna(False).astype(bool)
    parts = []
    for values, here in (
        levels.groupby(points, sort=True, dropna=False) if points else [((), levels)]
    ):
        dt = here["period"].min()
        ranked = verdict(here, names, 0.0 if np.isnan(dt) else float(dt))
        parts.append(ranked.assign(**dict(zip(points, values, strict=True))))
    priorities = sorted(int(p) for p in levels["priority"].unique())
    columns = [*points, "rank", *info.columns, *_level_columns(priorities), "why"]
    if not parts:
        return pd.DataFrame(columns=columns)
    out = pd.concat(parts, ignore_index=True).merge(info, on="variant", how="left")
    out = out.reindex(columns=columns)
    counts = [c for c in _level_columns(priorities) if not c.startswith("t_")]
    out = out.astype(dict.fromkeys(counts, "Int64"))
    return _order(out, [*points, "rank", "variant"], {v: i for i, v in enumerate(names)})


def reasons(rank: pd.DataFrame, axes: Sequence[Axis]) -> list[str]:
    """One line per row of a :func:`ranking`: the point's values, the rank, the variant and
    why (``limits.velocity_scale = 0.5: rank 2, clip: ...``)."""
    points = scenario_keys(axes)
    lines = []
    for row in rank.to_dict("records"):
        where = ", ".join(f"{key} = {format_value(row[key])}" for key in points)
        lines.append(
            f"{where + ': ' if where else ''}rank {row['rank']}, {row['variant']}: {row['why']}"
        )
    return lines


def ranking_wide(
    rank: pd.DataFrame, axes: Sequence[Axis], order: Sequence[str] = ()
) -> pd.DataFrame:
    """One row per scenario point, one column per variant (in the scenario's ``order``, as
    :func:`variant_order`) holding its rank (missing where the variant did not run there)."""
    points = scenario_keys(axes)
    names = variant_order(rank, axes, order)
    if not points:
        return pd.DataFrame([dict(zip(rank["variant"], rank["rank"], strict=True))],
                            columns=names).astype("Int64")  # fmt: skip
    wide = rank.pivot(index=points, columns="variant", values="rank")
    wide = wide.reindex(columns=names).astype("Int64").reset_index()
    wide.columns.name = None
    return wide.sort_values(points, kind="stable", ignore_index=True)
