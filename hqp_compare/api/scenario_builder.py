"""A scenario from what :func:`hqp_compare.run` accepts: a file, Python data, or a loaded one.

Python data follows the TOML grammar of scenario files (``docs/`` and
:mod:`hqp_compare.scenario.loader`): tables as dicts, arrays as lists. NumPy arrays and
scalars and tuples are turned into plain lists and numbers first, so a scenario built in Python
has the canonical form (and :attr:`~hqp_compare.scenario.Scenario.sha256`) of the same file.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

from ..errors import ScenarioError, UsageError
from ..scenario.loader import Scenario, load_scenario, scenario_from_data

#: What :func:`as_scenario` accepts.
ScenarioLike = str | os.PathLike | Mapping | Scenario


def plain(value: object) -> object:
    """``value`` with NumPy arrays and scalars, tuples and mappings as plain lists, numbers
    and dicts."""
    if isinstance(value, Mapping):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    tolist = getattr(value, "tolist", None)  # a NumPy array or scalar
    if callable(tolist):
        return plain(tolist())
    return value


def as_scenario(scenario: ScenarioLike, cases: int | None = None,
                seed: int | None = None) -> Scenario:  # fmt: skip
    """The validated scenario of a file path, of TOML-grammar data (relative paths in it taken
    from the working directory), or ``scenario`` itself when already loaded (then without
    ``cases`` and ``seed``, which apply when loading)."""
    if isinstance(scenario, Scenario):
        if cases is not None or seed is not None:
            raise UsageError("cases and seed apply when a scenario is loaded: pass its file "
                             "or data, not a loaded Scenario")  # fmt: skip
        return scenario
    if isinstance(scenario, (str, os.PathLike)):
        return load_scenario(Path(scenario), cases=cases, seed=seed)
    if isinstance(scenario, Mapping):
        data = plain(scenario)
        assert isinstance(data, dict)
        return scenario_from_data(data, cases=cases, seed=seed)
    raise ScenarioError(f"a scenario is a file path, a dict in the scenario grammar or a "
                        f"Scenario, got {type(scenario).__name__}")  # fmt: skip
