"""What every seeded random suite shares: case ids, the per-case generator, and the
validation of ``[random.*]`` values (ranges, shares, flags) and of ``--cases`` / ``--seed``.

Case ``i`` of the suite of seed ``S`` draws everything from
``default_rng(SeedSequence(S, spawn_key=(i,)))``, the ``i``-th child of ``SeedSequence(S)``:
the same case on every machine, whatever the suite size, the selection (``--case``) or the
number of worker processes.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ScenarioError
from .section import Section, shown


def case_id(index: int) -> str:
    """Stable id of case ``index`` (0-based): ``r0003``; wider past 9999 (``r12345``)."""
    return f"r{index:04d}"


def case_rng(seed: int, index: int) -> np.random.Generator:
    """The generator of case ``index``: child ``index`` of ``SeedSequence(seed)``."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))


def value_range(
    section: Section, key: str, default, *, positive: bool = False, integer: bool = False
) -> tuple:
    """A ``[min, max]`` pair (or one number: a fixed value) with ``min <= max``."""
    arr = section.vector(key, size=2, default=list(default), allow_scalar=True,
                         positive=positive)  # fmt: skip
    if integer and not all(float(x).is_integer() for x in arr):
        section.fail(f"must be integers, got {arr.tolist()}", key)
    if arr[0] > arr[1]:
        section.fail(f"needs min <= max, got [{arr[0]:g}, {arr[1]:g}]", key)
    if not math.isfinite(float(arr[1]) - float(arr[0])):
        section.fail(f"is too wide a range to draw from, got [{arr[0]:g}, {arr[1]:g}]", key)
    return (int(arr[0]), int(arr[1])) if integer else (float(arr[0]), float(arr[1]))


def share(section: Section, key: str, default: float) -> float:
    """A probability in ``[0, 1]``."""
    value = section.number(key, default=default, nonneg=True)
    if value > 1:
        section.fail(f"must be a share in [0, 1], got {value:g}", key)
    return value


def flag(section: Section, key: str, default: bool) -> bool:
    """A boolean."""
    value = section.table.get(key, default)
    if not isinstance(value, bool):
        section.fail(f"must be true or false, got {value!r}", key)
    return value


def subsection(section: Section, key: str) -> Section:
    """``[random.KEY]`` (empty if absent), named as in the file."""
    return Section(section.file, f"[random.{key}]", section.table.get(key, {}))


#: The largest suite a file or ``--cases`` may name (its cases are built only when picked, and
#: one run takes at most :data:`~hqp_compare.runner.suite.MAX_CASES` at once): past it a count
#: is no index of a sequence (a 30-digit ``count`` overflowed).
MAX_COUNT = 10**12


def count_and_seed(section: Section) -> tuple[int, int]:
    """The ``count`` (1 to :data:`MAX_COUNT`, default 100) and ``seed`` (>= 0, default 0) of
    ``[random]``."""
    count = section.number("count", default=100, integer=True)
    if count < 1:
        section.fail(f"must be >= 1, got {count}", "count")
    if count > MAX_COUNT:
        section.fail(f"must be at most 10^12 cases, got {shown(count)}", "count")
    return count, section.number("seed", default=0, integer=True, nonneg=True)


def overrides(
    section: Section, count: int, seed: int, cases: int | None, new_seed: int | None
) -> tuple[int, int]:
    """``(count, seed)`` with ``--cases`` / ``--seed`` applied (None: the file's value)."""
    if cases is not None:
        if isinstance(cases, bool) or not isinstance(cases, int) or cases < 1:
            raise ScenarioError(f"{section.file}: --cases must be an integer >= 1, got {cases!r}")
        if cases > MAX_COUNT:
            raise ScenarioError(f"{section.file}: --cases must be at most 10^12, got "
                                f"{shown(cases)}")  # fmt: skip
        count = cases
    if new_seed is not None:
        if isinstance(new_seed, bool) or not isinstance(new_seed, int) or new_seed < 0:
            raise ScenarioError(f"{section.file}: --seed must be an integer >= 0, got "
                                f"{shown(new_seed)}")  # fmt: skip
        seed = new_seed
    return count, seed
