"""The ``[[tasks]]`` entries: the task vocabulary of :mod:`hqp_compare.tasks` in TOML.

Every entry has ``kind``, ``name``, ``gain`` [1/s], ``tolerance`` and, optionally,
``priority`` (tasks of equal priority form one level; without it, one level per task in file
order). By kind:

- ``position`` / ``orientation`` (planar arm): ``link`` (default the last), ``target``,
  ``target_velocity``;
- ``frame_position``: ``frame`` (and ``frame_type`` when several frames share its name:
  ``"body"``, ``"joint"``, ``"fixed_joint"``, ``"op_frame"``, ``"sensor"``), ``target = [x, y,
  z]`` (world, m) or ``offset = [...]`` from the frame's initial position, ``offset_frame =
  "world" | "local"``, ``trajectory``;
- ``frame_orientation``: ``frame`` (``frame_type``), ``target = { rpy = [...] }`` or
  ``{ quaternion = [x, y, z, w] }``, or ``offset = { rpy = [...] }``;
- ``frame_pose``: ``frame`` (``frame_type``), ``target = { position = [...], rpy = [...] }`` (or
  ``quaternion``), or ``offset = { position = [...], rpy = [...] }``, ``trajectory``,
  ``tolerance = number | { position = m, orientation = rad }``;
- ``frame_position_axes``: ``frame``, ``axes = ["x", "z"]`` (a subset, in order),
  ``axes_frame = "world" | "local"`` (the frame's own moving axes), ``target = [x, y, z]``
  (a world point) or ``offset``;
- ``axis_alignment``: ``frame``, ``axis = "z" | "-x" | [ax, ay, az]`` (local), ``direction =
  [dx, dy, dz]`` (world; default the axis's direction at ``q0``);
- ``relative_position`` / ``relative_pose``: ``frame`` relative to ``relative_to`` (in its
  axes), ``target`` as ``frame_position`` / ``frame_pose``, or ``offset``; the default holds
  the relative placement at ``q0``;
- ``com``: ``axes = "xyz" | "xy"``, ``target`` or ``offset``;

- ``joints``: ``joints = [names]``, ``target`` or ``offset`` (one value per coordinate);
- inequality kinds (rows kept within bounds, :mod:`hqp_compare.tasks.inequality`; no
  target): ``frame_bounds`` (``frame``, ``axes``, ``lower``/``upper`` [m], ``inf`` open),
  ``frame_plane`` (``frame``, ``point``, ``normal``, ``margin``), ``obstacle`` (``frames = [a,
  b]``, ``link_radius``, ``obstacle = { centre, radius }`` or ``{ start, end, radius }``,
  ``margin``), ``com_support`` (``feet = [{ frame, points }]``, ``margin``), ``joint_range``
  (``joints``, ``lower``/``upper``), and ``keep_out`` on the planar arm (``link``, ``centre``,
  ``radius``, ``link_radius``, ``margin``);
- ``posture``: ``target`` a configuration (``"neutral"``, a reference name, a list, a table;
  default the initial configuration ``q0``), ``include_base``.

A task without a target holds its value at ``q0`` (plus its offset). A ``trajectory`` is
``{ type = "line", velocity = [...] }`` or ``{ type = "circle", radius, rate, normal, phase,
centre }`` (see :mod:`hqp_compare.tasks.trajectory`).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..errors import RobotError, ScenarioError
from ..robots import PlanarArm, Robot
from ..tasks import TASK_KINDS, Task, make_task
from .robot_section import configuration
from .section import Section

COMMON = ("kind", "name", "gain", "tolerance", "priority")
#: Keys of each kind beside :data:`COMMON`.
KIND_KEYS: dict[str, tuple[str, ...]] = {
    "position": ("link", "target", "target_velocity"),
    "orientation": ("link", "target", "target_velocity"),
    "posture": ("target", "target_velocity", "include_base"),
    "frame_position": ("frame", "frame_type", "target", "offset", "offset_frame", "trajectory"),
    "frame_orientation": ("frame", "frame_type", "target", "offset", "offset_frame"),
    "frame_pose": ("frame", "frame_type", "target", "offset", "offset_frame", "trajectory"),
    "com": ("axes", "target", "offset", "trajectory"),
    "joints": ("joints", "target", "offset"),
    "frame_position_axes": ("frame", "frame_type", "axes", "axes_frame", "target", "offset",
                            "offset_frame"),
    "axis_alignment": ("frame", "frame_type", "axis", "direction", "target"),
    "relative_position": ("frame", "frame_type", "relative_to", "target", "offset",
                          "offset_frame"),
    "relative_pose": ("frame", "frame_type", "relative_to", "target", "offset", "offset_frame"),
}
#: Keys of each inequality kind (:mod:`~hqp_compare.tasks.inequality`) beside :data:`COMMON`.
INEQUALITY_KEYS: dict[str, tuple[str, ...]] = {
    "frame_bounds": ("frame", "frame_type", "axes", "lower", "upper"),
    "frame_plane": ("frame", "frame_type", "point", "normal", "margin"),
    "obstacle": ("frames", "frame_type", "obstacle", "link_radius", "margin"),
    "keep_out": ("link", "centre", "radius", "link_radius", "margin"),
    "com_support": ("feet", "margin"),
    "joint_range": ("joints", "lower", "upper"),
}
KIND_KEYS.update(INEQUALITY_KEYS)
PLANAR_KINDS = ("position", "orientation", "posture", "keep_out")


def parse_tasks(
    root: Section, robot: Robot, q0: np.ndarray, default_tol: float
) -> tuple[list[Task], list[int]]:
    """The tasks (sorted by priority, stable) and their priority levels."""
    entries = root.tables("tasks")
    tasks, levels, names = [], [], set()
    with_priority = [e.has("priority") for e in entries]
    if any(with_priority) and not all(with_priority):
        root.fail("give every task a `priority`, or none (then file order is priority order)",
                  "tasks")  # fmt: skip
    kinds = PLANAR_KINDS if isinstance(robot, PlanarArm) else tuple(
        k for k in TASK_KINDS if k not in ("position", "orientation", "keep_out"))  # fmt: skip
    config = None  # the kinematics at q0, computed for the first task without a target
    for i, entry in enumerate(entries):
        kind = entry.string("kind", choices=kinds)
        entry.only(*COMMON, *KIND_KEYS[kind])
        name = entry.string("name", default=f"{kind}{i + 1}")
        if name in names:
            entry.fail(f"duplicate task name {name!r}", "name")
        names.add(name)
        level = entry.number("priority", default=i + 1, integer=True)
        if level < 1:
            entry.fail(f"must be an integer >= 1 (1 = highest), got {level}", "priority")
        params = _params(entry, kind, robot, q0, default_tol)
        try:
            task = make_task(robot, kind, name=name, gain=entry.number("gain", positive=True),
                             **params)  # fmt: skip
            if kind in ("position", "orientation"):
                _planar_target(entry, task)
            if task.target.size == 0:
                config = robot.configuration(q0) if config is None else config
                task.set_target_from(config)
        except ScenarioError:  # a section's own check (e.g. gain > 0): one line already
            raise
        except RobotError as exc:
            entry.fail(str(exc), _blamed_key(entry, str(exc), name))
        except (TypeError, ValueError) as exc:  # a value of the wrong type, met by the task
            entry.fail(f"a value of the wrong type ({exc}): give numbers where numbers go, "
                       "lists of numbers where vectors go")  # fmt: skip
        tasks.append(task)
        levels.append(level)
    order = sorted(range(len(tasks)), key=lambda k: levels[k])
    return [tasks[k] for k in order], [levels[k] for k in order]


#: The keys of a task entry an error may be about, in the order they are looked for in it.
_BLAMABLE = ("axes_frame", "relative_to", "direction", "axis", "tolerance", "offset_frame",
             "offset", "trajectory", "target", "lower", "upper", "joints", "frame_type",
             "link_radius", "frames", "obstacle", "feet", "margin", "centre", "radius", "normal",
             "point", "frame", "axes")  # fmt: skip



def _blamed_key(entry: Section, message: str, name: str) -> str:
    """The key of ``entry`` that ``message`` (an error of task ``name``) names, else ``kind``;
    the task's own name (``task 'obstacle1': ...``) names none."""
    text = message.removeprefix(f"task {name!r}: ")
    return next((key for key in _BLAMABLE if entry.has(key) and key in text), "kind")


def _params(entry: Section, kind: str, robot: Robot, q0: np.ndarray, tol: float) -> dict:
    """The keyword arguments of the task's class, from the entry's kind-specific keys."""
    t = entry.table
    params: dict[str, object] = {}
    tolerance = t.get("tolerance", tol)
    if kind in ("frame_pose", "relative_pose") and isinstance(tolerance, Mapping):
        params["tolerance"] = dict(tolerance)
    else:
        params["tolerance"] = entry.number("tolerance", default=tol, positive=True)
    if kind in INEQUALITY_KEYS:
        return {**params, **_inequality_params(entry, kind)}
    if kind in ("position", "orientation"):
        assert isinstance(robot, PlanarArm)
        link = entry.number("link", default=robot.n, integer=True)
        if not 1 <= link <= robot.n:
            entry.fail(f"must be in 1..{robot.n} (the arm has {robot.n} links), got {link}",
                       "link")  # fmt: skip
        params["link"] = link
        return params
    for key in ("frame", "frame_type", "axes", "offset_frame", "axes_frame", "relative_to"):
        if key in t:  # a list of axes (frame_position_axes) is checked by the task
            params[key] = t[key] if isinstance(t[key], list) else entry.string(key)
    if "axis" in t:  # a name or three numbers, checked by the task
        params["axis"] = t["axis"]
    if "direction" in t:
        params["direction"] = entry.vector("direction", size=3)
    if "joints" in t:
        params["joints"] = t["joints"]
    if "include_base" in t:
        if not isinstance(t["include_base"], bool):
            entry.fail(f"must be true or false, got {t['include_base']!r}", "include_base")
        params["include_base"] = t["include_base"]
    if "trajectory" in t:
        if not isinstance(t["trajectory"], Mapping):
            entry.fail(f"must be a table, got {t['trajectory']!r}", "trajectory")
        params["trajectory"] = dict(t["trajectory"])
    if kind == "posture":
        target = t.get("target")
        params["target"] = q0.copy() if target is None else configuration(entry, "target", robot,
                                                                           target)  # fmt: skip
        if "target_velocity" in t:
            params["target_velocity"] = entry.vector("target_velocity", allow_scalar=True,
                                                     size=robot.nv)  # fmt: skip
        return params
    target, offset = t.get("target"), t.get("offset")
    if kind in ("frame_orientation", "frame_pose", "relative_pose"):
        for key, value in (("target", target), ("offset", offset)):
            if value is not None and not isinstance(value, Mapping):
                entry.fail(f"must be a table such as {{ position = [...], rpy = [...] }}, got "
                           f"{value!r}", key)  # fmt: skip
        if target is not None:
            allowed = ("rpy", "quaternion") + (("position",) if kind != "frame_orientation" else ())
            Section(entry.file, f"{entry.where}.target", target).only(*allowed)
            params.update({k: target[k] for k in allowed if k in target})
        if offset is not None:
            allowed = ("rpy",) + (("position",) if kind != "frame_orientation" else ())
            Section(entry.file, f"{entry.where}.offset", offset).only(*allowed)
            if "position" in offset:
                params["offset"] = offset["position"]
            if "rpy" in offset:
                params["offset_rpy"] = offset["rpy"]
        return params
    if kind == "frame_position":
        if isinstance(target, Mapping):
            Section(entry.file, f"{entry.where}.target", target).only("position")
            target = target.get("position")
        if isinstance(offset, Mapping):
            Section(entry.file, f"{entry.where}.offset", offset).only("position")
            offset = offset.get("position")
    if target is not None:
        params["target"] = entry.vector("target", default=target)
    if offset is not None:
        params["offset"] = entry.vector("offset", default=offset)
    return params


def _inequality_params(entry: Section, kind: str) -> dict[str, object]:
    """An inequality kind's keyword arguments: numbers and names checked here; bounds
    (``inf`` allowed), lists and tables checked by the task (its error names the key)."""
    params: dict[str, object] = {}
    for key in INEQUALITY_KEYS[kind]:
        if not entry.has(key):
            continue
        if key in ("margin", "radius", "link_radius"):
            params[key] = entry.number(key, nonneg=key != "margin")
        elif key == "link":
            params[key] = entry.number(key, integer=True)
        elif key in ("frame", "frame_type", "axes"):
            params[key] = entry.string(key)
        elif key in ("point", "normal", "centre"):
            params[key] = entry.vector(key)
        else:  # lower, upper, frames, joints, obstacle, feet
            params[key] = entry.table[key]
    return params


def _planar_target(entry: Section, task: Task) -> None:
    """A planar task's ``target`` (required) and ``target_velocity`` from the entry."""
    size, dim = task.target_size, task.dim
    target = entry.vector("target", size=size, allow_scalar=size == 1)
    rate = entry.vector("target_velocity", size=dim, default=[0.0] * dim, allow_scalar=dim == 1)
    task.set_target(target, rate)
