"""The ``[robot]`` section: a planar arm, a robot of example-robot-data, or a user URDF.

::

    [robot]  link_lengths = [1, 1, 1], q0 = [0.1, 0.2, 0.3]         # a planar arm [m], [rad]
    [robot]  model = "panda", locked_joints = ["panda_finger_joint1", "panda_finger_joint2"],
             free_flyer = false, q0 = "neutral" | "REFERENCE" | [...] | { joint = value }
    [robot]  urdf = "arm.urdf", srdf = "arm.srdf", package_dirs = ["meshes"], ...

``urdf``, ``srdf`` and ``package_dirs`` are relative to the scenario file. Meshes are never
parsed, so ``package_dirs`` is only checked to exist and recorded. ``q0`` defaults to the
model's reference posture (its SRDF's, e.g. talos ``half_sitting``) or else its neutral one; a
table sets named joints over that default (a continuous joint by its angle).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import RobotError
from ..robots import PlanarArm, Robot
from .section import Section

#: Keys of a URDF robot's section.
URDF_KEYS = ("model", "urdf", "srdf", "package_dirs", "free_flyer", "locked_joints", "q0")


def parse_robot(section: Section, folder: Path) -> tuple[Robot, np.ndarray]:
    """The robot and its initial configuration ``q0`` (``(nq,)``)."""
    if not (section.has("model") or section.has("urdf")):
        section.only("link_lengths", "q0")
        arm = PlanarArm(section.vector("link_lengths", positive=True))
        return arm, section.vector("q0", size=arm.n)
    section.only(*URDF_KEYS)
    if section.has("model") and section.has("urdf"):
        section.fail("give `model` (a robot of example-robot-data) or `urdf` (a file), not both")
    locked = _names(section, "locked_joints")
    free_flyer = section.table.get("free_flyer")
    if free_flyer is not None and not isinstance(free_flyer, bool):
        section.fail(f"must be true or false, got {free_flyer!r}", "free_flyer")
    from ..robots import load_robot, load_urdf

    for key in ("srdf", "package_dirs"):
        if section.has("model") and section.has(key):
            section.fail("applies to a robot given by `urdf` (a `model` brings its own files)",
                         key)  # fmt: skip
    try:
        if section.has("model"):
            robot = load_robot(section.string("model"), locked_joints=locked,
                               free_flyer=free_flyer)  # fmt: skip
        else:
            urdf = _file(section, "urdf", folder)
            srdf = _file(section, "srdf", folder) if section.has("srdf") else None
            for d in _names(section, "package_dirs"):
                if not (folder / d).is_dir():
                    section.fail(f"{d!r} is not a folder (relative to {folder})", "package_dirs")
            robot = load_urdf(urdf, free_flyer=bool(free_flyer), locked_joints=locked,
                              srdf=srdf)  # fmt: skip
    except RobotError as exc:
        blamed = "srdf" if "SRDF" in str(exc) else "model" if section.has("model") else "urdf"
        section.fail(str(exc), blamed)
    return robot, _q0(section, robot)


def _names(section: Section, key: str) -> list[str]:
    value = section.table.get(key, [])
    if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
        section.fail(f"must be a list of names, got {value!r}", key)
    return list(value)


def _file(section: Section, key: str, folder: Path) -> Path:
    path = folder / section.string(key)
    if not path.is_file():
        section.fail(f"no such file {str(path)!r} (paths are relative to the scenario file)", key)
    return path


def configuration(section: Section, key: str, robot: Robot, value: object) -> np.ndarray:
    """A configuration given as ``"neutral"``, a reference name, a list of ``nq`` numbers
    (quaternions normalised, refused far from unit norm) or a table ``{joint = value}`` over
    the robot's default reference; errors name ``key``."""
    try:
        if isinstance(value, str):
            return robot.neutral() if value == "neutral" else robot.reference(value)
        if isinstance(value, list):
            return robot.check_configuration(section.vector(key, size=robot.nq, default=value))
        if isinstance(value, dict):
            q = robot.reference()
            joint_of = getattr(robot, "joint", None)
            if joint_of is None:
                section.fail("joints by name need a URDF robot: give a list", key)
            for name, angle in value.items():
                if isinstance(angle, bool) or not isinstance(angle, (int, float)):
                    section.fail(f"{name} must be a number, got {angle!r}", key)
                joint = joint_of(name)
                if joint.nq == 1:
                    q[joint.idx_q] = angle
                elif joint.nq == 2 and joint.nv == 1:  # continuous: (cos, sin)
                    q[joint.idx_q : joint.idx_q + 2] = np.cos(angle), np.sin(angle)
                else:
                    section.fail(f"joint {name!r} has {joint.nq} coordinates: give q0 as a "
                                 "list", key)  # fmt: skip
            return q
    except RobotError as exc:
        section.fail(str(exc), key)
    section.fail(f"must be 'neutral', a reference name, a list or a table, got {value!r}", key)


def _q0(section: Section, robot: Robot) -> np.ndarray:
    if not section.has("q0"):
        return robot.reference()
    return configuration(section, "q0", robot, section.table["q0"])
