"""The cases of a scenario as a lazy sequence: each case is built when it is read.

A random suite of a billion cases costs nothing until a case is asked for, so ``--case r0000``
builds one case whatever ``--cases`` says. Ids are known without building anything.
"""

from __future__ import annotations

import bisect
from collections.abc import Callable, Sequence
from typing import TypeVar, overload

import numpy as np

from ..errors import HqpCompareError, ScenarioError
from ..simulation.case import Case

T = TypeVar("T")


class Lazy(Sequence[T]):
    """A sequence of ``size`` items, item ``i`` made by ``self.item(i)`` when read (slices,
    negative indices and bounds checks as for a list)."""

    size: int

    def item(self, i: int) -> T:
        raise NotImplementedError

    def __len__(self) -> int:
        return self.size

    @overload
    def __getitem__(self, i: int) -> T: ...
    @overload
    def __getitem__(self, i: slice) -> list[T]: ...

    def __getitem__(self, i: int | slice) -> T | list[T]:
        if isinstance(i, slice):
            return [self.item(j) for j in range(self.size)[i]]
        if not -self.size <= i < self.size:
            raise IndexError(f"case index {i} out of range")
        return self.item(i % self.size)


class CaseSet(Lazy[Case]):
    """``len(ids)`` cases; ``build(i)`` makes case ``i`` (and may raise
    :class:`~hqp_compare.errors.ScenarioError` when it cannot be generated)."""

    def __init__(self, ids: Sequence[str], build: Callable[[int], Case]) -> None:
        self.ids, self.size, self._build = ids, len(ids), build

    def item(self, i: int) -> Case:
        try:
            return self._build(i)
        except HqpCompareError:
            raise
        except (ArithmeticError, np.linalg.LinAlgError) as exc:  # values no arm can take
            raise ScenarioError(f"case {self.ids[i]}: cannot be generated from these values "
                                f"({type(exc).__name__}: {exc})") from None  # fmt: skip

    @staticmethod
    def joined(parts: Sequence[CaseSet], where: str) -> CaseSet:
        """The cases of ``parts`` one after the other (one part: itself); ScenarioError
        naming ``where`` when two parts share a case id."""
        if len(parts) == 1:
            return parts[0]
        for k, part in enumerate(parts[:-1]):
            for cid in part.ids:
                if any(other.index_of(cid) is not None for other in parts[k + 1 :]):
                    raise ScenarioError(f"{where}: case id {cid!r} is also a case of the random "
                                        "suite: set [scenario].case to another id")  # fmt: skip
        ids = JoinedIds([p.ids for p in parts])
        return CaseSet(ids, lambda i: parts[ids.part(i)][i - ids.offsets[ids.part(i)]])

    def index_of(self, case_id: str) -> int | None:
        """The index of ``case_id``, or None when the scenario has no such case."""
        try:
            return self.ids.index(case_id)
        except ValueError:
            return None


class SuiteIds(Lazy[str]):
    """The ids ``r0000 .. r{count-1}`` of a random suite, without a list of them."""

    def __init__(self, count: int, name: Callable[[int], str]) -> None:
        self.size, self.name = count, name

    def item(self, i: int) -> str:
        return self.name(i)

    def index(self, case_id: object, start: int = 0, stop: int | None = None) -> int:
        if isinstance(case_id, str) and case_id[:1] == "r" and case_id[1:].isdigit():
            i = int(case_id[1:])
            if i < self.size and self.name(i) == case_id:
                return i
        raise ValueError(f"{case_id!r} is not a case of this suite")


class JoinedIds(Lazy[str]):
    """The ids of several case sets, one after the other, without a list of them."""

    def __init__(self, parts: Sequence[Sequence[str]]) -> None:
        self.parts = list(parts)
        self.offsets = [0]
        for part in self.parts:
            self.offsets.append(self.offsets[-1] + len(part))
        self.size = self.offsets[-1]

    def part(self, i: int) -> int:
        """Which part holds index ``i`` (``0 <= i < size``)."""
        return bisect.bisect_right(self.offsets, i) - 1

    def item(self, i: int) -> str:
        k = self.part(i)
        return self.parts[k][i - self.offsets[k]]

    def index(self, case_id: object, start: int = 0, stop: int | None = None) -> int:
        for k, part in enumerate(self.parts):
            try:
                return self.offsets[k] + part.index(case_id)
            except ValueError:
                continue
        raise ValueError(f"{case_id!r} is not a case of this scenario")
