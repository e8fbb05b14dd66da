"""The ``[sweep]`` table of a scenario: a grid, and optionally a zip, over scenario values.

::

    [sweep.grid]                          # every combination of these axes
    limits.velocity_scale = [0.25, 0.5, 1.0]
    simulation.dt = [0.001, 0.004]
    strategies.hqp.solver = ["daqp", "osqp"]

    [sweep.zip]                           # these axes advance together (equal lengths)
    tasks.1.gain = [10.0, 50.0]
    tasks."b: EE orientation".gain = [20.0, 100.0]

The grid points are the Cartesian product of the ``grid`` axes (file order) with the positions
of the ``zip`` (which counts as one more axis of the product). Sweepable keys (:data:`FORMS`):

- ``simulation.dt``, ``simulation.horizon``, ``simulation.tolerance``;
- ``limits.<key>`` for every key of the ``[limits]`` grammar (``velocity_scale``, ``lower``,
  ``upper``, ``velocity``, ``position``, ``position_gain``) in a case file;
- ``random.limits.<key>`` in a random suite (``velocity_scale``; also ``magnitude``,
  ``asymmetric``, ``position``, ``position_gain`` where that suite has them); changing a range
  of a random suite to one number keeps every case's random draws, so case ``i`` is paired;
- ``tasks.<name or 1-based index>.<gain | tolerance>`` in a case file;
- ``strategies.<label>.<parameter>``: a parameter of the strategy of that label. Such an axis
  multiplies that strategy's runs only; the strategy keeps its label.

An axis is a non-empty list of distinct numbers, strings or booleans, all of one type (integers
and floats mix). Every point is validated as a whole scenario before anything runs; an error
names the point.
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from ..schema import swept_text
from .section import Section

#: Sweepable key forms (``*`` is any one component): documented in ``README.md`` too.
FORMS = (
    "simulation.dt", "simulation.horizon", "simulation.tolerance",
    "limits.*", "random.limits.*", "tasks.*.gain", "tasks.*.tolerance", "strategies.*.*",
)  # fmt: skip
#: The most grid points a sweep may have.
MAX_POINTS = 10_000

Value = float | int | str | bool
Point = dict[str, Value]


def key_name(path: Sequence[str]) -> str:
    """The dotted name of a key path, TOML-quoted where a part is not a bare key:
    ``("tasks", "a: EE", "gain")`` -> ``tasks."a: EE".gain``."""
    return ".".join(p if re.fullmatch(r"[A-Za-z0-9_-]+", p) else f'"{p}"' for p in path)


@dataclass(frozen=True)
class Axis:
    """One swept key: its ``path`` in the scenario file, its values, the strategy label it
    belongs to (None: a scenario axis, which changes every strategy's runs), and whether it is
    one of the ``zip`` axes (which advance together, as one axis)."""

    path: tuple[str, ...]
    values: tuple[Value, ...]
    strategy: str | None
    zipped: bool = False

    @property
    def key(self) -> str:
        """The key as written in the file and as the column of the result tables."""
        return key_name(self.path)

    def summary(self) -> dict[str, object]:
        return {"key": self.key, "values": list(self.values), "strategy": self.strategy}


@dataclass(frozen=True)
class Sweep:
    """The axes of a ``[sweep]`` and its grid points, each a ``{key: value}`` over every axis."""

    axes: tuple[Axis, ...]
    points: tuple[Point, ...]

    def scenario_part(self, point: Point) -> Point:
        """The values of ``point`` on the scenario axes."""
        return {a.key: point[a.key] for a in self.axes if a.strategy is None}

    def strategy_part(self, point: Point, label: str) -> Point:
        """The values of ``point`` on the axes of the strategy ``label``."""
        return {a.key: point[a.key] for a in self.axes if a.strategy == label}

    def summary(self) -> dict[str, object]:
        return {"axes": [a.summary() for a in self.axes], "points": len(self.points)}


def _matches(path: tuple[str, ...], form: str) -> bool:
    parts = form.split(".")
    return len(path) == len(parts) and all(f in ("*", p) for f, p in zip(parts, path, strict=True))


def _leaves(table: Mapping, prefix: tuple[str, ...]) -> list[tuple[tuple[str, ...], object]]:
    """``(path, value)`` of every non-table value under ``table``, in file order."""
    out: list[tuple[tuple[str, ...], object]] = []
    for key, value in table.items():
        path = (*prefix, str(key))
        if isinstance(value, Mapping) and not any(_matches(path, f) for f in FORMS):
            out += _leaves(value, path)
        else:
            out.append((path, value))
    return out


def _values(section: Section, name: str, value: object) -> tuple[Value, ...]:
    """Check an axis: a non-empty list of distinct scalars of one type."""
    if not isinstance(value, list) or not value:
        section.fail(f"must be a non-empty list of values, got {value!r}", name)
    kinds = {"number" if isinstance(v, (int, float)) and not isinstance(v, bool)
             else type(v).__name__ for v in value}  # fmt: skip
    if not kinds <= {"number", "str", "bool"}:
        section.fail(f"values must be numbers, strings or booleans, got {value!r}", name)
    if len(kinds) > 1:
        section.fail(f"values must all be of one type, got {value!r}", name)
    if kinds == {"number"} and not all(math.isfinite(v) for v in value):
        section.fail(f"values must be finite, got {value!r}", name)
    if len(set(value)) < len(value):
        section.fail(f"values must be distinct, got {value!r}", name)
    return tuple(value)


def parse_sweep(section: Section, labels: Sequence[str], task_names: Sequence[str],
                is_random: bool, is_case: bool) -> Sweep:  # fmt: skip
    """The axes and points of ``[sweep]``; one-line errors for unknown keys (with the
    sweepable forms), keys not applying to this scenario, and malformed values."""
    section.only("grid", "zip")
    if not section.has("grid") and not section.has("zip"):
        section.fail("needs a [sweep.grid] or a [sweep.zip] table of axes")
    groups: dict[str, list[Axis]] = {}
    for group in ("grid", "zip"):
        sub = (Section(section.file, f"[sweep.{group}]", section.table[group])
               if section.has(group) else None)  # fmt: skip
        axes = []
        for path, value in _leaves(sub.table, ()) if sub is not None else []:
            where = key_name(path)
            assert sub is not None
            _check_key(sub, path, where, labels, task_names, is_random, is_case)
            strategy = path[1] if path[0] == "strategies" else None
            axes.append(Axis(path, _values(sub, where, value), strategy, group == "zip"))
        if sub is not None and not axes:
            sub.fail("has no axes")
        groups[group] = axes
    zipped = groups["zip"]
    if len({len(a.values) for a in zipped}) > 1:
        shown = ", ".join(f"{a.key}: {len(a.values)}" for a in zipped)
        section.fail(f"zipped axes must have equal lengths, got {shown}", "zip")
    keys = [a.key for a in (*groups["grid"], *zipped)]
    twice = sorted({k for k in keys if keys.count(k) > 1})
    if twice:
        section.fail(f"{twice} swept twice (in grid and zip)")
    targets: dict[tuple[str, ...], str] = {}
    for axis in (*groups["grid"], *zipped):  # a task by name and by index is one key
        target = _target(axis.path, task_names)
        if target in targets:
            section.fail(f"{targets[target]} and {axis.key} set the same key: sweep it once")
        targets[target] = axis.key
    dimensions = [[{a.key: v} for v in a.values] for a in groups["grid"]]
    if zipped:
        dimensions.append([{a.key: a.values[i] for a in zipped}
                           for i in range(len(zipped[0].values))])  # fmt: skip
    count = math.prod(len(d) for d in dimensions)
    if count > MAX_POINTS:
        section.fail(f"{count:,} grid points exceed the cap of {MAX_POINTS:,}: sweep fewer values")
    points = tuple({k: v for part in combo for k, v in part.items()}
                   for combo in itertools.product(*dimensions))  # fmt: skip
    return Sweep(tuple((*groups["grid"], *zipped)), points)


def _target(path: tuple[str, ...], task_names: Sequence[str]) -> tuple[str, ...]:
    """The key ``path`` sets, with a task named by its 1-based index."""
    if path[0] == "tasks" and not path[1].isdigit():
        return ("tasks", str(task_names.index(path[1]) + 1), *path[2:])
    if path[0] == "tasks":
        return ("tasks", str(int(path[1])), *path[2:])
    return path


def _check_key(section: Section, path: tuple[str, ...], where: str, labels: Sequence[str],
               task_names: Sequence[str], is_random: bool, is_case: bool) -> None:  # fmt: skip
    """A named error when ``path`` is not a sweepable key of this scenario."""
    if not any(_matches(path, f) for f in FORMS):
        section.fail(f"is not a sweepable key; sweepable: {', '.join(FORMS)}", where)
    head = path[0]
    if head == "strategies" and path[1] not in labels:
        section.fail(f"no strategy labelled {path[1]!r}; labels: {', '.join(labels)}", where)
    if head in ("limits", "tasks") and not is_case:
        section.fail("applies to a case file ([robot], [limits], [[tasks]]); in a random "
                     "suite sweep random.limits.*", where)  # fmt: skip
    if head == "random" and not is_random:
        section.fail("applies to a random suite ([random]); sweep limits.* here", where)
    if head == "tasks":
        name = path[1]
        index = int(name) if name.isdigit() else None
        if index is not None and not 1 <= index <= len(task_names):
            section.fail(f"task index {index} out of 1..{len(task_names)}", where)
        if index is None and name not in task_names:
            section.fail(f"no task named {name!r}; tasks: {', '.join(task_names)}", where)


def task_names(entries: object) -> list[str]:
    """The names of the ``[[tasks]]`` entries, with the loader's default ``<kind><index>``."""
    if not isinstance(entries, list):
        return []
    return [str(e.get("name", f"{e.get('kind')}{i + 1}")) if isinstance(e, Mapping) else ""
            for i, e in enumerate(entries)]  # fmt: skip


def apply_point(data: Mapping, point: Point, sweep: Sweep) -> dict:
    """A copy of the scenario ``data`` (without ``sweep``) with the values of ``point`` set."""
    out = _copy({k: v for k, v in data.items() if k != "sweep"})
    for axis in sweep.axes:
        if axis.key not in point:
            continue
        value = point[axis.key]
        head, *rest = axis.path
        if head == "strategies":
            label, param = rest
            for entry in out["strategies"]:
                if entry.get("label", entry.get("name")) == label:
                    entry.setdefault("params", {})[param] = value
        elif head == "tasks":
            name, key = rest
            entries = out["tasks"]
            index = int(name) - 1 if name.isdigit() else task_names(entries).index(name)
            entries[index][key] = value
        else:
            table = out
            for part in axis.path[:-1]:
                table = table.setdefault(part, {})
            table[axis.path[-1]] = value
    return out


def _copy(value: object):
    """A deep copy of TOML data (tables and arrays; scalars are immutable)."""
    if isinstance(value, Mapping):
        return {k: _copy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_copy(v) for v in value]
    return value


def describe(point: Mapping[str, Value]) -> str:
    """``key=value, ...`` of a (partial) grid point, for messages."""
    return ", ".join(f"{k}={swept_text(v)}" for k, v in point.items())
