"""Time-varying desired positions: a line at constant velocity, a circle at constant rate.

A trajectory gives ``p_des(t)`` and its feed-forward ``p_dot_des(t)`` (paper eq. 4's
``sigma_dot_des``), both of shape ``(dim,)`` [m, m/s]. A task builds it from a small spec
anchored at the task's target position ``start`` (its desired position at ``t = 0``)::

    {"type": "line", "velocity": [vx, vy, vz]}
        p(t) = start + velocity t
    {"type": "circle", "radius": r, "rate": w, "normal": [0, 0, 1], "phase": 0.0,
     "centre": [cx, cy, cz]}
        p(t) = c + r (cos(phase + w t) u + sin(phase + w t) n x u)

For the circle, ``r > 0`` [m], ``w`` [rad/s] turns counter-clockwise about the unit
``normal`` (right-hand rule), ``u`` is the in-plane unit vector closest to world x (world y when
the normal is along x). Without ``centre`` the circle passes through ``start`` at ``t = 0``
(``c = start - r (cos(phase) u + sin(phase) n x u)``), so the target does not jump; with a
``centre`` it starts at the ``phase`` point of that circle. A 2-D task (e.g. a ground-projected
centre of mass) takes no ``normal``: its plane is its own (``u = x``, ``n x u = y``).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping

import numpy as np

from ..errors import RobotError


class Trajectory(ABC):
    """``p_des(t)`` and ``p_dot_des(t)`` of dimension ``dim``."""

    dim: int
    #: True when ``velocity(t)`` does not depend on ``t``.
    constant: bool = False

    @abstractmethod
    def position(self, t: float) -> np.ndarray:
        """``p_des(t)`` [m], ``(dim,)``."""

    @abstractmethod
    def velocity(self, t: float) -> np.ndarray:
        """``p_dot_des(t)`` [m/s], ``(dim,)``."""

    @abstractmethod
    def spec(self) -> dict[str, object]:
        """The parameters that rebuild it (absolute: ``centre`` included)."""


class Line(Trajectory):
    """``p(t) = start + velocity t``."""

    constant = True

    def __init__(self, start: np.ndarray, velocity: np.ndarray) -> None:
        self.start = np.array(start, dtype=float)
        self.rate = np.array(velocity, dtype=float)
        self.dim = self.start.size

    def position(self, t: float) -> np.ndarray:
        return self.start + self.rate * t

    def velocity(self, t: float) -> np.ndarray:
        return self.rate.copy()

    def spec(self) -> dict[str, object]:
        return {"type": "line", "velocity": self.rate.tolist()}


class Circle(Trajectory):
    """``p(t) = c + r (cos(theta) u + sin(theta) w)``, ``theta = phase + rate t``, ``w = n x u``
    (``u = x``, ``w = y`` in 2-D)."""

    def __init__(self, centre: np.ndarray, radius: float, rate: float, phase: float,
                 normal: np.ndarray | None) -> None:  # fmt: skip
        self.centre = np.array(centre, dtype=float)
        self.dim = self.centre.size
        self.radius, self.rate, self.phase = float(radius), float(rate), float(phase)
        if self.dim == 2:
            self.normal = None
            self.u, self.w = np.array([1.0, 0.0]), np.array([0.0, 1.0])
        else:
            n = np.asarray(normal, dtype=float)
            self.normal = n / np.linalg.norm(n)
            axis = np.eye(3)[0] if abs(self.normal[0]) < 0.9 else np.eye(3)[1]
            u = axis - axis.dot(self.normal) * self.normal
            self.u = u / np.linalg.norm(u)
            self.w = np.cross(self.normal, self.u)

    def position(self, t: float) -> np.ndarray:
        theta = self.phase + self.rate * t
        r = self.radius
        return self.centre + (r * math.cos(theta)) * self.u + (r * math.sin(theta)) * self.w

    def velocity(self, t: float) -> np.ndarray:
        theta = self.phase + self.rate * t
        s = self.radius * self.rate
        return (s * math.cos(theta)) * self.w - (s * math.sin(theta)) * self.u

    def spec(self) -> dict[str, object]:
        out: dict[str, object] = {"type": "circle", "radius": self.radius, "rate": self.rate,
                                  "phase": self.phase, "centre": self.centre.tolist()}  # fmt: skip
        if self.normal is not None:
            out["normal"] = self.normal.tolist()
        return out


_KEYS = {"line": {"type", "velocity"},
         "circle": {"type", "radius", "rate", "normal", "phase", "centre"}}  # fmt: skip


def _vector(spec: Mapping, key: str, dim: int, where: str) -> np.ndarray:
    value = np.atleast_1d(np.asarray(spec[key], dtype=float))
    if value.shape != (dim,) or not np.all(np.isfinite(value)):
        raise RobotError(f"{where}: `{key}` must be {dim} finite numbers, got {spec[key]!r}")
    return value


def _number(spec: Mapping[str, object], key: str, default: float | None = None) -> float:
    """``spec[key]`` as a float (``default`` when absent); a RobotError when not a number."""
    value = spec.get(key, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise RobotError(f"trajectory `{key}` must be a number, got {value!r}")
    return float(value)


def check_trajectory(spec: Mapping[str, object], dim: int, where: str) -> None:
    """Validate a trajectory spec for a ``dim``-D position (raises one-line ``RobotError``)."""
    kind = spec.get("type")
    if kind not in _KEYS:
        raise RobotError(f"{where}: trajectory `type` must be 'line' or 'circle', got {kind!r}")
    extra = sorted(set(spec) - _KEYS[kind])
    if extra:
        raise RobotError(f"{where}: unknown {kind} keys {extra}; allowed: {sorted(_KEYS[kind])}")
    if kind == "line":
        if "velocity" not in spec:
            raise RobotError(f"{where}: a line needs `velocity` ({dim} values, m/s)")
        _vector(spec, "velocity", dim, where)
        return
    for key in ("radius", "rate"):
        if key not in spec:
            raise RobotError(f"{where}: a circle needs `radius` [m] and `rate` [rad/s]")
    if not _number(spec, "radius") > 0:
        raise RobotError(f"{where}: circle `radius` must be > 0 m, got {spec['radius']!r}")
    if not np.isfinite(_number(spec, "rate")):
        raise RobotError(f"{where}: circle `rate` must be finite, got {spec['rate']!r}")
    if dim not in (2, 3):
        raise RobotError(f"{where}: a circle needs a 2-D or 3-D position, this task has {dim}")
    if "normal" in spec:
        if dim == 2:
            raise RobotError(f"{where}: a 2-D circle lies in its own plane: remove `normal`")
        if not np.linalg.norm(_vector(spec, "normal", 3, where)) > 0:
            raise RobotError(f"{where}: circle `normal` must be a non-zero vector")
    if "centre" in spec:
        _vector(spec, "centre", dim, where)


def make_trajectory(spec: Mapping[str, object], start: np.ndarray, where: str) -> Trajectory:
    """The trajectory of ``spec`` (see the module doc) anchored at ``start`` (``(dim,)``)."""
    start = np.asarray(start, dtype=float)
    dim = start.size
    check_trajectory(spec, dim, where)
    if spec["type"] == "line":
        return Line(start, _vector(spec, "velocity", dim, where))
    normal = _vector(spec, "normal", 3, where) if "normal" in spec else np.array([0.0, 0, 1])
    circle = Circle(np.zeros(dim), _number(spec, "radius"), _number(spec, "rate"),
                    _number(spec, "phase", 0.0), normal if dim == 3 else None)  # fmt: skip
    if "centre" in spec:
        circle.centre = _vector(spec, "centre", dim, where)
    else:
        circle.centre = start - circle.position(0.0)
    return circle
