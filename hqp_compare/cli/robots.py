"""``hqp-compare robots``: the robot models the package can load, with their sizes."""

from __future__ import annotations

import argparse


def add_parser(sub) -> None:
    p = sub.add_parser(
        "robots",
        help="list the robot models a scenario's [robot] model can name",
        description="List the robots of example-robot-data this package builds (name, nq, "
        "nv, base type, default posture), and those it cannot load, with the reason.",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..errors import RobotError
    from ..robots import known_robots, load_robot
    from .robot import base_type, table

    rows, refused = [], []
    for name in known_robots():
        try:
            robot = load_robot(name)
        except RobotError as exc:
            refused.append(str(exc))
            continue
        rows.append((name, robot.nq, robot.nv, base_type(robot), len(robot.frames),
                     robot.default_reference or "neutral"))  # fmt: skip
    print(table(rows, ("model", "nq", "nv", "base", "frames", "default q0")))
    if refused:
        print(f"\nnot loadable ({len(refused)}):")
        for line in refused:
            print(f"  {line}")
    print("\n`hqp-compare robot MODEL` lists a model's frames, joints and postures")
    return 0
