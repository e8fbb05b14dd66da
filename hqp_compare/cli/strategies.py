"""``hqp-compare strategies``: list the registered strategies."""

from __future__ import annotations

import argparse


def add_parser(sub) -> None:
    p = sub.add_parser(
        "strategies",
        help="list the registered strategies with a one-line description",
        description="List built-in and plugin strategies (entry-point group "
        "'hqp_compare.strategies'), and plugins that failed to load.",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..strategies import available_strategies, plugin_errors, strategy_class

    names = available_strategies()
    width = max(len(n) for n in names)
    for name in names:
        cls = strategy_class(name)
        origin = "" if cls.__module__.startswith("hqp_compare.") else f"  [{cls.__module__}]"
        print(f"{name:<{width}}  {cls.description}{origin}")
    for name, error in plugin_errors().items():
        print(f"{name:<{width}}  (plugin failed to load: {error})")
    return 0
