"""The ``models`` of a random robot suite: any robot the package loads, or a user URDF.

Each entry of ``[random.robot].models`` is one of::

    "panda"                      # a robot of example-robot-data (`hqp-compare robots`)
    "arm.urdf"                   # a URDF file, relative to the scenario file
    { model = "talos", frames = { hands = ["gripper_left_base_link", "gripper_right_base_link"] } }
    { urdf = "arm.urdf", srdf = "arm.srdf", free_flyer = false, locked_joints = ["finger"],
      frames = { hands = ["tool"], second = "forearm", feet = [] } }

The stack's frames (the hand, the second frame, the feet) and the joints locked come from the
model (:mod:`hqp_compare.robots.suite_frames`); ``frames`` overrides any of them (an arm has
one hand and a second frame, a free flyer two hands and its feet), ``locked_joints`` replaces
the derived locking. The one shipped model whose derived frames differ from those the
committed suite was drawn with keeps them in :data:`OVERRIDES`.
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import RobotError
from .section import Section

if TYPE_CHECKING:
    from ..robots.pinocchio_robot import PinocchioRobot
    from ..robots.suite_frames import SuiteFrames

#: Frames kept for a shipped model where the derivation gives others (``frames`` keys). talos:
#: its arm chains end on the gripper joint's motor link; the suite drew the gripper base link
#: (on ``arm_*_7_joint``) before the frames were derived.
OVERRIDES: dict[str, dict[str, tuple[str, ...]]] = {
    "talos": {"hands": ("gripper_left_base_link", "gripper_right_base_link")},
}
_ENTRY_KEYS = ("model", "urdf", "srdf", "free_flyer", "locked_joints", "frames")
_FRAME_KEYS = ("hands", "second", "feet")


@dataclass(frozen=True)
class SuiteModel:
    """One validated entry: a catalog ``model`` name or a ``urdf`` path (absolute), options,
    and the ``frames`` given (``(key, names)`` pairs); ``given`` is the entry as written."""

    given: str
    model: str | None = None
    urdf: str | None = None
    srdf: str | None = None
    free_flyer: bool | None = None
    locked: tuple[str, ...] | None = None
    frames: tuple[tuple[str, tuple[str, ...]], ...] = ()

    def summary(self) -> object:
        """The entry as written (a string or a table), JSON-ready."""
        return json.loads(self.given)


def _names(section: Section, key: str) -> tuple[str, ...]:
    value = section.table[key]
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
        section.fail(f"must be a list of names, got {value!r}", key)
    return tuple(value)


def _file(section: Section, key: str, value: str, folder: Path) -> str:
    path = folder / value
    if not path.is_file():
        section.fail(f"no such file {str(path)!r} (paths are relative to the scenario file)", key)
    return str(path.resolve())


def parse_model(section: Section, index: int, value: object, folder: Path) -> SuiteModel:
    """Entry ``index`` (from 1) of ``models``, checked: the robot and its frames load."""
    given = json.dumps(value, sort_keys=True)
    if isinstance(value, str):
        table: dict[str, object] = {"urdf" if value.endswith(".urdf") else "model": value}
    elif isinstance(value, dict):
        table = value
    else:
        section.fail(f"entry {index} must be a robot name, a .urdf path or a table, got "
                     f"{value!r}", "models")  # fmt: skip
    where = Section(section.file, f"{section.where}.models[{index}]", table)
    where.only(*_ENTRY_KEYS)
    if ("model" in table) == ("urdf" in table):
        where.fail("give `model` (a robot of example-robot-data) or `urdf` (a file)")
    free_flyer = table.get("free_flyer")
    if free_flyer is not None and not isinstance(free_flyer, bool):
        where.fail(f"must be true or false, got {free_flyer!r}", "free_flyer")
    frames: list[tuple[str, tuple[str, ...]]] = []
    if "frames" in table:
        sub = Section(where.file, f"{where.where}.frames", table["frames"])
        sub.only(*_FRAME_KEYS)
        frames = [(k, _names(sub, k)) for k in _FRAME_KEYS if k in sub.table]
    entry = SuiteModel(
        given=given,
        model=where.string("model") if "model" in table else None,
        urdf=_file(where, "urdf", str(table["urdf"]), folder) if "urdf" in table else None,
        srdf=_file(where, "srdf", str(table["srdf"]), folder) if "srdf" in table else None,
        free_flyer=free_flyer,
        locked=_names(where, "locked_joints") if "locked_joints" in table else None,
        frames=tuple(frames),
    )  # fmt: skip
    if entry.srdf is not None and entry.model is not None:
        where.fail("applies to a robot given by `urdf` (a `model` brings its own files)", "srdf")
    try:
        suite_robot(entry)
    except RobotError as exc:
        section.fail(f"entry {index} ({entry.model or table['urdf']}): {exc}", "models")
    return entry


@functools.cache
def suite_robot(entry: SuiteModel) -> tuple[PinocchioRobot, SuiteFrames]:
    """The robot of ``entry`` (locked joints fixed) and its stack's frames, built once per
    process; raises :class:`RobotError` naming a frame that does not fit."""
    from ..robots import load_robot, load_urdf
    from ..robots.suite_frames import SuiteFrames, derive_frames, srdf_end_effectors

    def build(locked: tuple[str, ...]) -> PinocchioRobot:
        if entry.model is not None:
            return load_robot(entry.model, locked_joints=locked, free_flyer=entry.free_flyer)
        assert entry.urdf is not None
        return load_urdf(entry.urdf, srdf=entry.srdf, free_flyer=bool(entry.free_flyer),
                         locked_joints=locked)  # fmt: skip

    robot = build(entry.locked or ())
    given = dict(OVERRIDES.get(entry.model or "", {})) if not entry.frames else {}
    given.update(entry.frames)
    needed = ("hands", "feet") if robot.free_flyer else ("hands", "second")
    locked: tuple[str, ...] = ()
    derived = SuiteFrames(hands=())
    if entry.locked is None or any(k not in given for k in needed):
        srdf_path = robot.describe().get("srdf_path")
        srdf = entry.srdf or (str(srdf_path) if srdf_path else None)
        ends = srdf_end_effectors(Path(srdf).read_text() if srdf else None)
        derived, locked = derive_frames(robot, ends)
    if entry.locked is None and locked:
        robot = build(locked)
    second = given.get("second", (derived.second,) if derived.second else ())
    frames = SuiteFrames(hands=tuple(given.get("hands", derived.hands)),
                         second=second[0] if second else None,
                         feet=tuple(given.get("feet", derived.feet)))  # fmt: skip
    want = 2 if robot.free_flyer else 1
    if len(frames.hands) != want or len(second) > 1 or (robot.free_flyer != bool(frames.feet)):
        raise RobotError(
            "frames: an arm has one hand and a `second` frame, a free flyer two hands and its "
            f"feet; got {frames}"
        )
    if not robot.free_flyer and frames.second is None:
        raise RobotError(f"robot {robot.name!r}: its hand's chain has fewer than 4 joints, too "
                         "few for a second frame past the elbow: give `frames = { second = "
                         "... }`")  # fmt: skip
    for name in (*frames.hands, *frames.feet, *second):
        robot.frame_id(name)
    return robot, frames
