"""Results kept in memory: the store of a run without a results folder.

:class:`MemoryStore` has the methods of :class:`~.results_folder.ResultStore` that the runner
calls (:meth:`is_done`, :meth:`save`, :meth:`save_trace`, :meth:`update_cases`), so
:func:`~hqp_compare.runner.run_scenario` saves into it as into a folder; :class:`Store` names
that interface.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Protocol

import pandas as pd

from .file_names import point_name
from .results_folder import reusable

#: The key of a run: (case id, strategy label, point name).
RunKey = tuple[str, str, str]


class Store(Protocol):
    """Where :func:`~hqp_compare.runner.run_scenario` saves finished runs."""

    def is_done(self, case_id: str, label: str, point: Mapping | None = None,
                tags: Mapping[str, str] | None = None,
                trace: bool = False) -> bool: ...  # fmt: skip

    def save(self, record: dict) -> None: ...

    def save_trace(self, case_id: str, label: str, frame: pd.DataFrame,
                   point: Mapping | None = None) -> None: ...  # fmt: skip

    def update_cases(self, specs: Iterable[Mapping[str, object]]) -> None: ...


def run_key(case_id: str, label: str, point: Mapping | None) -> RunKey:
    return str(case_id), str(label), point_name(point or {})


class MemoryStore:
    """Run records, traces and case specs in dictionaries, keyed like a results folder."""

    def __init__(self) -> None:
        self.runs: dict[RunKey, dict] = {}
        self.traces: dict[RunKey, pd.DataFrame] = {}
        self.cases: dict[tuple[str, str], dict] = {}

    def is_done(self, case_id: str, label: str, point: Mapping | None = None,
                tags: Mapping[str, str] | None = None, trace: bool = False) -> bool:  # fmt: skip
        """As :meth:`ResultStore.is_done <.results_folder.ResultStore.is_done>`."""
        key = run_key(case_id, label, point)
        record = self.runs.get(key)
        if record is None or (trace and key not in self.traces):
            return False
        return reusable(record, tags)

    def save(self, record: dict) -> None:
        record = {**record, "point": dict(record.get("point") or {})}
        self.runs[run_key(record["case"], record["strategy"], record["point"])] = record

    def save_trace(self, case_id: str, label: str, frame: pd.DataFrame,
                   point: Mapping | None = None) -> None:  # fmt: skip
        self.traces[run_key(case_id, label, point)] = frame

    def update_cases(self, specs: Iterable[Mapping[str, object]]) -> None:
        """Add (or replace, by ``id`` and sweep ``point``) case specs."""
        for spec in specs:
            point = spec.get("point")
            name = point_name(point) if isinstance(point, Mapping) else ""
            self.cases[str(spec["id"]), name] = dict(spec)

    def records(self) -> list[dict]:
        """The run records, sorted by (case, strategy, point) as a folder's."""
        return [self.runs[k] for k in sorted(self.runs)]

    def case_specs(self) -> list[dict]:
        """The case specs, sorted by (id, point) as ``cases.jsonl``."""
        return [self.cases[k] for k in sorted(self.cases)]
