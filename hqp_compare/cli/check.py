"""``hqp-compare check``: validate a scenario file (every sweep point) and say what would run.

Nothing runs and no results folder is touched. A planar scenario (its own case, a random suite
of planar arms) is checked without pandas, matplotlib or pinocchio; a case file on a URDF robot
builds its model (its frames, ``q0`` and limits are checked then); a random suite's cases are
drawn when they run.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser(
        "check",
        help="validate a scenario (every sweep point) and print what `run` would run",
        description="Validate SCENARIO as `run` does, at every point of its sweep, and print "
        "its cases, strategies, points and number of runs; nothing runs.",
    )
    p.add_argument("scenario", type=Path, help="scenario file (TOML), e.g. scenarios/paper.toml")
    p.add_argument("--cases", type=int, help="number of cases of a random suite")
    p.add_argument("--seed", type=int, help="seed of a random suite")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..scenario import load_scenario

    start = time.perf_counter()
    scenario = load_scenario(args.scenario, cases=args.cases, seed=args.seed)
    elapsed = time.perf_counter() - start
    own = scenario.cases[0] if scenario.own_cases else None  # built by the loader
    model = getattr(own.robot, "name", None) if own is not None and not _planar(own.robot) else None
    print(f"{args.scenario}: ok, checked in {elapsed:.2f} s" + (
        f" (built the robot model {model}: its frames, q0 and limits checked)" if model else ""))
    parts = [] if own is None else [f"{own.id} ({_robot(own.robot)}; "
                                    f"{_count(len(own.tasks), 'task')} in "
                                    f"{_count(len(set(own.priorities)), 'level')})"]  # fmt: skip
    if scenario.seed is not None:
        parts.append(_suite(scenario))
    print(f"  cases       {len(scenario.cases)}: {' and '.join(parts)}")
    labels = [s.label for s in scenario.strategies]
    print(f"  strategies  {len(labels)}: {', '.join(labels)}")
    points = f": {_axes(scenario.sweep)}" if scenario.sweep else " (no sweep)"
    print(f"  points      {len(scenario.points)}{points}")
    print(f"  runs        {scenario.run_count()}")
    return 0


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}{'s' * (n != 1)}"


def _planar(robot) -> bool:
    from ..robots import PlanarArm

    return isinstance(robot, PlanarArm)


def _robot(robot) -> str:
    if _planar(robot):
        return f"planar arm, {robot.n} links"
    base = "free-flyer" if robot.free_flyer else "fixed"
    return f"{robot.name}, nq {robot.nq}, nv {robot.nv}, {base} base"


def _suite(scenario) -> str:
    """The random suite: its size, robots and seed."""
    random = scenario.settings.get("random") or {}
    models = random.get("models") if isinstance(random, dict) else None
    robots = f"robots of {', '.join(models)}" if models else "planar arms"
    count = len(scenario.cases) - scenario.own_cases
    return f"a random suite of {count} {robots} (seed {scenario.seed}), drawn when run"


def _axes(sweep) -> str:
    """The sweep's axes: each grid axis with its number of values, the zip as one axis."""
    shown = [f"{a.key} ({len(a.values)}{f', {a.strategy} only' if a.strategy else ''})"
             for a in sweep.axes if not a.zipped]  # fmt: skip
    zipped = [a for a in sweep.axes if a.zipped]
    if zipped:
        shown.append(f"zip of {', '.join(a.key for a in zipped)} ({len(zipped[0].values)})")
    return " x ".join(shown)
