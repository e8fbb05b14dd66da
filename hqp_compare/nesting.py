"""The nesting depth of parsed data (TOML tables, JSON objects and their arrays), measured
without recursion, so that a hostile file nested 200,000 levels deep is refused with one line
instead of exhausting Python's stack."""

from __future__ import annotations

from collections.abc import Mapping


def nesting_depth(value: object, limit: int) -> int:
    """The nesting depth of mappings, lists and tuples in ``value`` (0 for a scalar, 1 for a
    flat list or table). The walk stops at the first level deeper than ``limit``: the result
    is then some depth ``> limit``, not necessarily the deepest."""
    deepest, stack = 0, [(value, 1)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, Mapping):
            item = list(item.values())
        if isinstance(item, (list, tuple)):
            deepest = max(deepest, depth)
            if depth > limit:
                break
            stack.extend((x, depth + 1) for x in item if isinstance(x, (Mapping, list, tuple)))
    return deepest
