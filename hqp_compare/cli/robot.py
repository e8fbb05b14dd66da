"""``hqp-compare robot MODEL``: the frames, joints, limits and postures of one URDF robot."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from ..errors import UsageError

#: Readable names of pinocchio's joint models (``JointModel`` left out of the key).
_JOINT_TYPES = {
    "RX": "revolute", "RY": "revolute", "RZ": "revolute", "RevoluteUnaligned": "revolute",
    "RUBX": "continuous", "RUBY": "continuous", "RUBZ": "continuous",
    "RevoluteUnboundedUnaligned": "continuous", "PX": "prismatic", "PY": "prismatic",
    "PZ": "prismatic", "PrismaticUnaligned": "prismatic", "FreeFlyer": "free-flyer",
    "Spherical": "spherical", "SphericalZYX": "spherical", "Planar": "planar",
    "Translation": "translation",
}  # fmt: skip


def add_parser(sub) -> None:
    p = sub.add_parser(
        "robot",
        help="list a URDF robot's frames, joints, limits and SRDF postures",
        description="List the frames (name, type, joint), joints (type, nq/nv, position and "
        "velocity limits) and SRDF postures of MODEL: a name of `hqp-compare robots` or a "
        "URDF file. A frame name several frames share is marked: a task on it needs "
        "frame_type.",
    )
    p.add_argument("model", help="a robot name (see `hqp-compare robots`) or a URDF file")
    p.add_argument("--srdf", type=Path, help="with a URDF file: its SRDF (named postures)")
    p.add_argument("--free-flyer", action="store_true",
                   help="with a URDF file: add a free-flyer root joint")  # fmt: skip
    p.set_defaults(func=run)


def table(rows: Sequence[Sequence[object]], header: Sequence[str]) -> str:
    """``rows`` under ``header``, in left-aligned columns two spaces apart."""
    cells = [[str(c) for c in header], *([str(c) for c in row] for row in rows)]
    widths = [max(len(row[k]) for row in cells) for k in range(len(header))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip()
                     for row in cells)  # fmt: skip


def base_type(robot) -> str:
    """``free-flyer`` or ``fixed``."""
    return "free-flyer" if robot.free_flyer else "fixed"


def run(args: argparse.Namespace) -> int:
    from ..robots import load_robot, load_urdf

    is_file = args.model.endswith(".urdf") or Path(args.model).is_file()
    if not is_file and (args.srdf is not None or args.free_flyer):
        raise UsageError("--srdf and --free-flyer apply to a URDF file; a robot name brings "
                         "its own")  # fmt: skip
    robot = (load_urdf(args.model, srdf=args.srdf, free_flyer=args.free_flyer) if is_file
             else load_robot(args.model))  # fmt: skip
    default = robot.default_reference
    print(f"{robot.name}: nq {robot.nq}, nv {robot.nv}, {base_type(robot)} base, "
          f"{len(robot.joints)} joints, {len(robot.frames)} frames")  # fmt: skip
    postures = [f"{k} (the default q0)" if k == default else k for k in sorted(robot.references)]
    print(f"postures (SRDF): {', '.join(postures) or 'none (q0 defaults to neutral)'}")
    print()
    print(table([_joint_row(robot, j) for j in robot.joints],
                ("joint", "type", "nq", "nv", "position [min, max]", "velocity max")))  # fmt: skip
    print()
    counts: dict[str, int] = {}
    for frame in robot.frames:
        counts[frame.name] = counts.get(frame.name, 0) + 1
    print(table([(f.name, f.type, f.joint, "shared name: give frame_type" * (counts[f.name] > 1))
                 for f in robot.frames], ("frame", "type", "joint", "")))  # fmt: skip
    return 0


def _joint_row(robot, joint) -> tuple[object, ...]:
    """A joint's name, type, sizes and limits (position in its own coordinates, velocity in
    its unit: rad/s or m/s)."""
    kind = _JOINT_TYPES.get(joint.kind.removeprefix("JointModel"), joint.kind)
    q = slice(joint.idx_q, joint.idx_q + joint.nq)
    if robot.position_limited[joint.idx_v : joint.idx_v + joint.nv].all():
        lower, upper = robot.position_lower[q], robot.position_upper[q]
        position = ", ".join(f"[{lo:.5g}, {hi:.5g}]" for lo, hi in zip(lower, upper, strict=True))
    else:
        position = "unlimited"
    velocity = sorted(set(robot.velocity_limit[joint.idx_v : joint.idx_v + joint.nv].tolist()))
    shown = ", ".join("unlimited" if v == float("inf") else f"{v:.5g}" for v in velocity)
    return joint.name, kind, joint.nq, joint.nv, position, shown
