"""Joint acceleration and jerk limits: published robot data, the user's overrides, a scale.

Per velocity coordinate ``j``, for ``kind`` ``"acceleration"`` [rad/s^2 or m/s^2] or
``"jerk"`` [rad/s^3 or m/s^3] (:func:`rate_limits`):

1. the published value of the model (:data:`PUBLISHED`, by model name and joint name) by
   default, else none (``inf``: unlimited, reported as "no published data");
2. overrides: ``kind = a`` (every joint; a floating base keeps none) or ``kind = {joint = a}``
   (by joint or coordinate name, as for velocity limits);
3. ``<kind>_scale = s > 0`` multiplies every finite limit, last.

Sources of :data:`PUBLISHED` are given in ``docs/robots.md``.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..errors import RobotError
from .base import Robot
from .limits import LimitRow, VelocityLimits, _positive, overridden

#: The kinds of rate limit and their unit (revolute joints).
KINDS = {"acceleration": "rad/s^2", "jerk": "rad/s^3"}

#: Published joint limits by model and kind, per joint name. Franka Emika Panda: "Robot and
#: interface specifications" of the Franka Control Interface (FCI) documentation, limits of the
#: joint space (q_ddot_max, q_dddot_max).
PUBLISHED: dict[str, dict[str, dict[str, float]]] = {
    "panda": {
        "acceleration": {f"panda_joint{k + 1}": a
                         for k, a in enumerate((15, 7.5, 10, 12.5, 15, 20, 20))},
        "jerk": {f"panda_joint{k + 1}": j
                 for k, j in enumerate((7500, 3750, 5000, 6250, 7500, 10000, 10000))},
    },
}  # fmt: skip


def published(robot: Robot, kind: str) -> np.ndarray:
    """The published ``kind`` limits of ``robot``'s coordinates, ``(nv,)`` (``inf`` where none)."""
    model = str(robot.spec().get("model", ""))
    table = PUBLISHED.get(model, {}).get(kind, {})
    return np.array([float(table.get(name, np.inf)) for name in robot.joint_names])


def rate_limits(
    robot: Robot,
    kind: str,
    value: float | Mapping[str, float] | None = None,
    scale: float = 1.0,
) -> VelocityLimits:
    """Resolve the ``kind`` (``"acceleration"`` or ``"jerk"``) limits of ``robot`` (grammar:
    the module doc); rows with source ``"published"``, ``"override"`` or ``"unlimited"``.

    Raises
    ------
    RobotError
        Unknown kind or joint name (with close matches), a non-positive value or scale.
    """
    if kind not in KINDS:
        raise RobotError(f"unknown rate limit {kind!r}: use one of {sorted(KINDS)}")
    model = published(robot, kind)
    published_source = ["published" if np.isfinite(m) else "unlimited" for m in model]
    limit, source = overridden(robot, model, published_source, value, kind)
    s = _positive(scale, f"{kind}_scale")
    rows = []
    for j, name in enumerate(robot.joint_names):
        unlimited = not np.isfinite(limit[j])
        note = "no published data: give one" if unlimited and ":" not in name else ""
        rows.append(LimitRow(name, float(np.inf if unlimited else limit[j] * s),
                             "unlimited" if unlimited else source[j], float(model[j]), s, note))
    return VelocityLimits(tuple(rows))
