"""The schema of the result tables: ``tasks.csv`` (one row per run and task) and ``runs.csv``
(one row per run).

Each column has a name, a pandas dtype and a meaning (definitions in ``docs/metrics.md``). The
core columns are fixed here; a study may add its own columns (for example one per swept
parameter), which :func:`table` keeps after the core ones, in the order given. The metrics, the
runner's records of failed runs and the reports all take their columns from this module.
"""

from __future__ import annotations

import os
import reprlib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import IO, TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pandas is imported on first use: a worker process needs none
    import pandas as pd


@dataclass(frozen=True)
class Column:
    """One column of a result table: ``name``, pandas ``dtype`` and what it means; a
    ``nullable`` column may be missing from a record (one written before it existed)."""

    name: str
    dtype: str
    meaning: str
    nullable: bool = False


#: Identity of a run: which case, which strategy (its label in the scenario).
KEY_COLUMNS = (
    Column("case", "string", "case id within the scenario"),
    Column("strategy", "string", "strategy label within the scenario"),
)

TASK_SCHEMA: tuple[Column, ...] = (
    *KEY_COLUMNS,
    Column("task", "string", "task name"),
    Column("priority", "int64", "priority level, 1 = highest"),
    Column("converged", "bool", "the error stayed within tolerance from some time to the end"),
    Column("convergence_time", "float64", "earliest time [s] after which ||e|| <= tol"),
    Column("final_error", "float64", "||e|| at the end (task units)"),
    Column("final_position_error", "float64", "a pose's position error at the end [m]"),
    Column("final_orientation_error", "float64", "a pose's orientation error at the end [rad]"),
    Column("iae", "float64", "integral of ||e|| dt (task units x s)"),
    Column("rise_steps", "Int64", "steps whose continuous-time d||e||/dt > 0 while unmet"),
    Column("inversion_steps", "Int64", "rise steps during which a lower task's error falls"),
    Column("direction_error", "float64", "mean angle [rad] between J qdot and v while unmet"),
    Column("direction_error_max", "float64", "max angle [rad] between J qdot and v while unmet"),
    Column("disturbed_steps", "Int64",
           "steps where the levels below changed what this level and those above achieve"),
    Column("max_task_acceleration", "float64",
           "max change of J qdot between consecutive steps / T (task units/s^2)"),
    Column("max_violation", "float64",
           "an inequality task's largest violation ||clip(s, lo, hi) - s|| (task units)"),
    Column("violation_bound", "float64",
           "the largest violation an exact solver of the linearised steps allowed it (units)"),
    Column("violation_time", "float64", "time [s] an inequality spent beyond that bound"),
    Column("violation_disturbed_steps", "Int64",
           "steps its level was disturbed by lower levels while it was beyond that bound"),
)

RUN_SCHEMA: tuple[Column, ...] = (
    *KEY_COLUMNS,
    Column("status", "string", "'ok'; 'error' for a run that could not finish; 'n/a' for a run "
           "the strategy cannot take (a case with inequality tasks and a strategy without "
           "handles_inequalities: the reason in error)"),
    Column("steps", "int64", "control steps simulated"),
    Column("max_bound_violation", "float64", "max distance of qdot outside each step's box"),
    Column("contract_violation", "boolean", "the strategy claims respects_bounds and left the box"),
    Column("saturated_fraction", "float64", "share of steps with a joint at a bound"),
    Column("position_limit_violation", "float64", "max distance of q outside its limits"),
    Column("min_limit_margin", "float64", "min distance of q to a position limit (NaN: none)"),
    Column("step_time_median_us", "float64", "median wall time of the strategy's step [us]"),
    Column("step_time_p99_us", "float64", "99th percentile of the strategy's step time [us]"),
    Column("step_time_max_us", "float64", "longest strategy step [us] (a stall shows here)"),
    Column("failed_steps", "int64", "steps solved by the strategy's documented fallback"),
    Column("error", "string", "failure messages, '; '-separated (empty when none)"),
    Column("noted_steps", "Int64",
           "steps not failed whose result carried a message (a documented fallback taken)"),
    Column("notes", "string", "the distinct messages of those steps, '; '-separated",
           nullable=True),
    Column("priority_checked_steps", "Int64", "steps of the counterfactual priority check"),
    Column("frozen", "boolean", "the command was 0 at every step while a task was unmet"),
    Column("max_joint_acceleration", "float64",
           "max |qdot_i - qdot_i-1| / T over joints and steps [rad/s^2]"),
    Column("max_joint_jerk", "float64",
           "max |qdot_i - 2 qdot_i-1 + qdot_i-2| / T^2 over joints and steps [rad/s^3]"),
    Column("saturation_switches", "Int64", "(step, joint) changes between at a bound and free"),
    Column("max_acceleration_ratio", "float64",
           "max |qdot_i - qdot_i-1| / (T A) over limited joints, from rest (NaN: no limit)"),
    Column("acceleration_limit_violation", "float64",
           "max excess of the joint acceleration over its limit [rad/s^2]"),
    Column("acceleration_limit_fraction", "float64",
           "share of steps with a joint at its acceleration limit"),
    Column("max_jerk_ratio", "float64", "max |jerk| / J over limited joints, from rest"),
    Column("jerk_limit_violation", "float64", "max excess of the joint jerk over its limit"),
    Column("jerk_limit_fraction", "float64", "share of steps with a joint at its jerk limit"),
    Column("max_projection", "float64",
           "max clip of a bounded command into the viable box [rad/s] (NaN: not projected)"),
    Column("jerk_given_up_steps", "Int64", "steps whose viable box gave up the jerk limit"),
    Column("acceleration_given_up_steps", "Int64",
           "steps whose viable box gave up the acceleration limit"),
)

#: The column names, in table order.
TASK_COLUMNS: list[str] = [c.name for c in TASK_SCHEMA]
RUN_COLUMNS: list[str] = [c.name for c in RUN_SCHEMA]

#: Columns of wall-clock measurements: they differ between two runs of the same scenario.
TIMING_COLUMNS = [c.name for c in RUN_SCHEMA if c.name.startswith("step_time_")]

#: Sort keys that make the tables stable under any execution order.
TASK_SORT = ["case", "strategy", "priority"]
RUN_SORT = ["case", "strategy"]


#: The JSON value types a column of each dtype takes; ``None`` (null, a missing key) and NaN are
#: missing values, which only the dtypes taking ``None`` take.
JSON_TYPES: dict[str, frozenset[type]] = {
    "float64": frozenset({int, float, type(None)}),
    "Int64": frozenset({int, type(None)}),
    "int64": frozenset({int}),
    "boolean": frozenset({bool, type(None)}),
    "bool": frozenset({bool}),
    "string": frozenset({str}),
}


def row_problem(row: object, schema: Sequence[Column]) -> str | None:
    """What keeps ``row``, parsed from JSON, out of a :func:`table` of ``schema`` (not an
    object, a column's value not of its dtype, or missing where the dtype takes none); None
    when nothing does."""
    if not isinstance(row, dict):
        return f"a row is {reprlib.repr(row)}, not an object"
    for c in schema:
        value = row.get(c.name)
        types = JSON_TYPES[c.dtype] | ({type(None)} if c.nullable else set())
        if type(value) not in types and not (value != value and type(None) in types):
            if c.name not in row:
                return f"no {c.name!r}"
            return f"{c.name!r} is {reprlib.repr(value)}, not {c.dtype}"
    return None


def failed_task_row(case: str, strategy: str, task: str, priority: int) -> dict[str, object]:
    """The ``tasks`` row of a run that could not finish: unconverged, every metric missing."""
    row: dict[str, object] = {c.name: np.nan for c in TASK_SCHEMA}
    row.update(case=case, strategy=strategy, task=task, priority=priority, converged=False)
    return row


def failed_run_row(case: str, strategy: str, message: str, steps: int = 0) -> dict[str, object]:
    """The ``runs`` row of a run that could not finish, with its error ``message``."""
    row: dict[str, object] = {c.name: np.nan for c in RUN_SCHEMA}
    row.update(case=case, strategy=strategy, status="error", steps=steps, failed_steps=0,
               error=message, notes="")  # fmt: skip
    return row


def table(
    rows: Iterable[Mapping[str, object]],
    schema: Sequence[Column],
    sort: Sequence[str],
    extra: Sequence[str] = (),
) -> pd.DataFrame:
    """A typed table of ``rows``: the core columns of ``schema`` (missing values where a row
    lacks one), then the ``extra`` columns a study adds, sorted by ``sort``.

    Floats stay ``float64`` (NaN for missing); counts that may be missing are nullable ``Int64``
    in memory and plain integers in CSV; strings are read back as ``string``.
    """
    import pandas as pd

    names = [c.name for c in schema]
    frame = pd.DataFrame(list(rows), columns=[*names, *extra])
    frame = frame.sort_values(list(sort), ignore_index=True, kind="stable")
    return frame.astype({c.name: c.dtype for c in schema})


def read_table(path: str | os.PathLike[str] | IO[bytes], schema: Sequence[Column]
               ) -> pd.DataFrame:  # fmt: skip
    """Read a CSV written from a :func:`table`, with the schema's dtypes on its core columns
    (a missing string, such as an empty ``error``, reads back as the empty string)."""
    import pandas as pd

    frame = pd.read_csv(path, keep_default_na=True)
    for c in schema:
        if c.name in frame and c.dtype == "string":
            column = frame[c.name].astype(object)  # an all-empty column is read as float
            frame[c.name] = column.where(column.notna(), "")
    return frame.astype({c.name: c.dtype for c in schema if c.name in frame})


def sweep_dtypes(frame: pd.DataFrame, axes: Sequence[str]) -> pd.DataFrame:
    """``frame`` with its swept columns ``axes`` typed by their values: numbers as
    ``float64``, booleans as ``boolean``, strings as ``string`` (missing where an axis does not
    apply to a run)."""
    types = {}
    for key in axes:
        values = frame[key].dropna()
        if values.map(lambda v: isinstance(v, bool)).all() and len(values):
            types[key] = "boolean"
        elif values.map(lambda v: isinstance(v, (int, float))).all():
            types[key] = "float64"
        else:
            types[key] = "string"
    return frame.astype(types)


def swept_text(value: object) -> str:
    """A swept value as names and messages write it: ``true``/``false``, a float's shortest
    repr, a string as is."""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    if isinstance(value, np.integer):
        return str(int(value))
    return str(value)
