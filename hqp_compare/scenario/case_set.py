"""The cases of a scenario as a lazy sequence: each case is built when it is read.

A random suite of a billion cases costs nothing until a case is asked for, so ``--case r0000``
builds one case whatever ``--cases`` says. Ids are known without building anything.
"""

from __future__ import annotations

import bisect
from collections.abc import Callable, Iterator, Sequence
from typing import overload

from ..errors import ScenarioError
from ..simulation.case import Case


class CaseSet(Sequence[Case]):
    """``len(ids)`` cases; ``build(i)`` makes case ``i`` (and may raise
    :class:`~hqp_compare.errors.ScenarioError` when it cannot be generated)."""

    def __init__(self, ids: Sequence[str], build: Callable[[int], Case]) -> None:
        self.ids = ids
        self._build = build

    def __len__(self) -> int:
        return len(self.ids)

    @overload
    def __getitem__(self, i: int) -> Case: ...
    @overload
    def __getitem__(self, i: slice) -> list[Case]: ...

    def __getitem__(self, i: int | slice) -> Case | list[Case]:
        if isinstance(i, slice):
            return [self._build(j) for j in range(len(self))[i]]
        if not -len(self) <= i < len(self):
            raise IndexError(f"case index {i} out of range")
        return self._build(i % len(self))

    def __iter__(self) -> Iterator[Case]:
        return (self._build(i) for i in range(len(self)))

    @staticmethod
    def joined(parts: Sequence[CaseSet], where: str) -> CaseSet:
        """The cases of ``parts`` one after the other (one part: itself); ScenarioError
        naming ``where`` when two parts share a case id."""
        if len(parts) == 1:
            return parts[0]
        ids = JoinedIds([p.ids for p in parts])
        for k, part in enumerate(parts[:-1]):
            for cid in part.ids:
                if any(other.index_of(cid) is not None for other in parts[k + 1 :]):
                    raise ScenarioError(f"{where}: case id {cid!r} is also a case of the random "
                                        "suite: set [scenario].case to another id")  # fmt: skip
        offsets = [0]
        for part in parts:
            offsets.append(offsets[-1] + len(part))

        def build(i: int) -> Case:
            k = bisect.bisect_right(offsets, i) - 1
            return parts[k][i - offsets[k]]

        return CaseSet(ids, build)

    def index_of(self, case_id: str) -> int | None:
        """The index of ``case_id``, or None when the scenario has no such case."""
        try:
            return self.ids.index(case_id)
        except ValueError:
            return None


class SuiteIds(Sequence[str]):
    """The ids ``r0000 .. r{count-1}`` of a random suite, without a list of them."""

    def __init__(self, count: int, name: Callable[[int], str]) -> None:
        self.size, self.name = count, name

    def __len__(self) -> int:
        return self.size

    @overload
    def __getitem__(self, i: int) -> str: ...
    @overload
    def __getitem__(self, i: slice) -> list[str]: ...

    def __getitem__(self, i: int | slice) -> str | list[str]:
        if isinstance(i, slice):
            return [self.name(j) for j in range(self.size)[i]]
        if not -self.size <= i < self.size:
            raise IndexError(f"case index {i} out of range")
        return self.name(i % self.size)

    def index(self, case_id: object, start: int = 0, stop: int | None = None) -> int:
        if isinstance(case_id, str) and case_id[:1] == "r" and case_id[1:].isdigit():
            i = int(case_id[1:])
            if i < self.size and self.name(i) == case_id:
                return i
        raise ValueError(f"{case_id!r} is not a case of this suite")


class JoinedIds(Sequence[str]):
    """The ids of several case sets, one after the other, without a list of them."""

    def __init__(self, parts: Sequence[Sequence[str]]) -> None:
        self.parts = list(parts)
        self.offsets = [0]
        for part in self.parts:
            self.offsets.append(self.offsets[-1] + len(part))

    def __len__(self) -> int:
        return self.offsets[-1]

    @overload
    def __getitem__(self, i: int) -> str: ...
    @overload
    def __getitem__(self, i: slice) -> list[str]: ...

    def __getitem__(self, i: int | slice) -> str | list[str]:
        if isinstance(i, slice):
            return [self[j] for j in range(len(self))[i]]
        if not -len(self) <= i < len(self):
            raise IndexError(f"case index {i} out of range")
        i %= len(self)
        k = bisect.bisect_right(self.offsets, i) - 1
        return self.parts[k][i - self.offsets[k]]

    def index(self, case_id: object, start: int = 0, stop: int | None = None) -> int:
        for k, part in enumerate(self.parts):
            try:
                return self.offsets[k] + part.index(case_id)
            except ValueError:
                continue
        raise ValueError(f"{case_id!r} is not a case of this scenario")
