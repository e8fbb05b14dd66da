"""The nesting depth shared by the scenario loader and the results folder's JSON reader."""

from __future__ import annotations

from hqp_compare.nesting import nesting_depth


def test_depth_counts_tables_and_arrays():
    assert nesting_depth(3.0, 10) == 0
    assert nesting_depth([1, 2], 10) == 1
    assert nesting_depth({"a": [{"b": (1,)}], "c": 2}, 10) == 4
    assert nesting_depth({"a": 1, "b": "text"}, 10) == 1


def test_a_deep_value_is_measured_without_recursion_and_stops_past_the_limit():
    deep: object = 0
    for _ in range(200_000):
        deep = [deep]
    assert nesting_depth(deep, 32) == 33  # the first level past the limit, found at once
    assert nesting_depth(deep, 10**6) == 200_000
