"""The ``[limits]`` section: one grammar for every robot.

::

    [limits]
    lower = -10.0, upper = 10.0      # an explicit velocity box: a number or one per coordinate
    velocity = 2.0 | { joint = v }   # overrides of the model's velocity limits (own units)
    velocity_scale = 0.5             # applied last, to make saturation bite
    position = true                  # fold the position limits into each step's box
    position_gain = 0.5              # of the position box, in (0, 1]
    acceleration = true | a | { joint = a }   # acceleration limits: published data (true),
    acceleration_scale = 0.5                  # overrides, a scale (alone: published, scaled)
    jerk = true | j | { joint = j }           # jerk limits, likewise (with acceleration limits)
    jerk_scale = 1.0

A planar arm has no model limits, so it needs ``lower`` and ``upper``. A URDF robot takes its
velocity limits from the model by default (``velocity`` overrides them, ``lower``/``upper``
replace them); ``velocity_scale`` scales whichever box results. ``lower < 0 < upper`` for every
coordinate (``-inf``/``inf`` is written as omitting the joint, e.g. a free-flyer base, which is
unlimited by default). What was used for each coordinate is recorded with the case.

Acceleration and jerk limits are off unless a key of theirs is given (so a scenario without them
runs as before); on, they come from the model's published data
(:mod:`~hqp_compare.robots.rate_limits`), a joint without data or override has none, and the
box of each step becomes the viable box of :mod:`~hqp_compare.robots.viable_box` (position
limits folded in with braking, which replaces ``position_gain``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import RobotError
from ..robots import PlanarArm, Robot
from ..robots.limits import POSITION_GAIN, PositionLimitBox, velocity_limits
from ..robots.rate_limits import KINDS
from ..robots.viable_box import RateSetting, rate_box
from ..simulation.case import StepBox
from .section import Section

#: Keys of the section.
LIMIT_KEYS = ("lower", "upper", "velocity", "velocity_scale", "position", "position_gain",
              "acceleration", "acceleration_scale", "jerk", "jerk_scale")


@dataclass
class Limits:
    """The velocity box of a case, the per-step box when position limits are folded in, and
    the JSON-ready record of what was used per coordinate."""

    lower: np.ndarray
    upper: np.ndarray
    step_box: StepBox | None
    record: dict[str, object]


def parse_limits(section: Section, robot: Robot) -> Limits:
    """The limits of ``robot`` from ``section``."""
    section.only(*LIMIT_KEYS)
    n = robot.nv
    scale = section.number("velocity_scale", default=1.0, positive=True)
    explicit = section.has("lower") or section.has("upper")
    if explicit or isinstance(robot, PlanarArm):
        lower = section.vector("lower", size=n, allow_scalar=True)
        upper = section.vector("upper", size=n, allow_scalar=True)
        if section.has("velocity"):
            section.fail("give `velocity` (overrides of the model's limits) or an explicit "
                         "`lower`/`upper` box, not both", "velocity")  # fmt: skip
        rows: list[dict[str, object]] = [
            {"name": name, "lower": float(lo * scale), "upper": float(hi * scale),
             "origin": "scenario" + (f", scaled x{scale:g}" if scale != 1 else "")}
            for name, lo, hi in zip(robot.joint_names, lower, upper, strict=True)
        ]  # fmt: skip
        lower, upper = lower * scale, upper * scale
    else:
        velocity = section.table.get("velocity")
        if isinstance(velocity, bool) or not isinstance(velocity, (int, float, dict, type(None))):
            section.fail(f"must be a number or a table {{joint = limit}}, got {velocity!r}",
                         "velocity")  # fmt: skip
        try:
            limits = velocity_limits(robot, velocity, scale)
        except RobotError as exc:
            section.fail(str(exc), "velocity")
        upper = limits.limit
        lower = -upper
        rows = limits.to_dict()
    if np.any(lower >= 0):
        section.fail(f"must be negative for every joint (got {lower.tolist()})", "lower")
    if np.any(upper <= 0):
        section.fail(f"must be positive for every joint (got {upper.tolist()})", "upper")
    position = section.table.get("position", False)
    if not isinstance(position, bool):
        section.fail(f"must be true or false, got {position!r}", "position")
    step_box: StepBox | None = None
    record: dict[str, object] = {"velocity": rows, "velocity_scale": scale, "position": position}
    rates = {kind: rate_setting(section, kind) for kind in KINDS}
    if any(value is not None for value, _ in rates.values()):
        if section.has("position_gain"):
            section.fail("does not apply with acceleration limits: braking bounds the approach "
                         "to a position limit", "position_gain")  # fmt: skip
        if position and not np.any(robot.position_limited):
            section.fail(f"{type(robot).__name__} has no position limits to fold in",
                         "position")  # fmt: skip
        (acceleration, acc_scale), (jerk, jerk_scale) = rates["acceleration"], rates["jerk"]
        try:
            step_box, rate_record = rate_box(robot, acceleration, acc_scale, jerk, jerk_scale,
                                             position)  # fmt: skip
        except RobotError as exc:
            section.fail(str(exc), "acceleration" if acceleration is None else "jerk")
        for kind in KINDS:
            used = rate_record.get(kind)
            if isinstance(used, list) and all(row["limit"] is None for row in used):
                section.fail(f"{type(robot).__name__} has no published {kind} limits: give "
                             f"them ({kind} = a number or {{joint = limit}})", kind)  # fmt: skip
        record.update(rate_record)
    elif position:
        gain = section.number("position_gain", default=POSITION_GAIN, positive=True)
        if gain > 1:
            section.fail(f"must be in (0, 1], got {gain:g}", "position_gain")
        if not np.any(robot.position_limited):
            section.fail(f"{type(robot).__name__} has no position limits to fold in",
                         "position")  # fmt: skip
        step_box = PositionLimitBox(robot, gain)
        record["position_gain"] = gain
    elif section.has("position_gain"):
        section.fail("applies with `position = true` only", "position_gain")
    return Limits(np.asarray(lower, float), np.asarray(upper, float), step_box, record)


def rate_setting(section: Section, kind: str) -> tuple[RateSetting, float]:
    """``(value, scale)`` of ``kind`` (``"acceleration"``, ``"jerk"``): ``value`` True for the
    published data (``kind = true``, or ``<kind>_scale`` alone), None when neither is given."""
    scale_key = f"{kind}_scale"
    scale = section.number(scale_key, default=1.0, positive=True)
    if not (section.has(kind) or section.has(scale_key)):
        return None, scale
    value = section.table.get(kind, True)
    if value is False or not isinstance(value, (bool, int, float, dict)):
        section.fail(f"must be true (published data), a number or a table {{joint = limit}}, "
                     f"got {value!r}", kind)  # fmt: skip
    return value, scale
