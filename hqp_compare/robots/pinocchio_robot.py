"""A robot backed by a ``pinocchio.Model``: configuration space, limits and frame kinematics.

Conventions
-----------
- ``q`` (``nq``) and ``v`` (``nv``) follow pinocchio: a free-flyer root stores
  ``[x, y, z, qx, qy, qz, qw]`` and moves with ``[v; w]`` expressed in the base frame; a
  continuous joint stores ``(cos, sin)`` and moves with one angular rate.
- ``q (+) v dt = pinocchio.integrate(model, q, v dt)``, ``q1 (-) q0 =
  pinocchio.difference(model, q0, q1)``: exact on the manifold.
- Spatial quantities are ``[linear; angular]``; frame Jacobians are world-aligned
  (``LOCAL_WORLD_ALIGNED``): ``J v = [p_dot; w]`` with ``p_dot`` the velocity of the frame
  origin [m/s] and ``w`` the angular velocity [rad/s], both in world axes.

Importing this module imports pinocchio; :mod:`hqp_compare.robots` imports it lazily.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import RobotError
from .base import Configuration, Robot
from .limits import UNLIMITED
from .placement_table import placement_table

#: Names of the velocity coordinates of multi-DoF joints (``joint:suffix``).
_SUFFIXES = {
    "JointModelFreeFlyer": ("x", "y", "z", "wx", "wy", "wz"),
    "JointModelSpherical": ("wx", "wy", "wz"),
    "JointModelSphericalZYX": ("rz", "ry", "rx"),
    "JointModelPlanar": ("x", "y", "wz"),
    "JointModelTranslation": ("x", "y", "z"),
}
#: Suffixes of the configuration coordinates of the joints whose ``nq`` differs from ``nv``.
_Q_SUFFIXES = {
    "JointModelFreeFlyer": ("x", "y", "z", "qx", "qy", "qz", "qw"),
    "JointModelSpherical": ("qx", "qy", "qz", "qw"),
    "JointModelPlanar": ("x", "y", "cos", "sin"),
}


#: The unit-norm coordinates of a joint kind, as ``(start, stop)`` in its ``q`` block: a
#: free-flyer's and a spherical joint's quaternion, the ``(cos, sin)`` of a planar or
#: continuous joint.
_UNIT_PART = {
    "JointModelFreeFlyer": (3, 7), "JointModelSpherical": (0, 4), "JointModelPlanar": (2, 4),
    "JointModelRUBX": (0, 2), "JointModelRUBY": (0, 2), "JointModelRUBZ": (0, 2),
    "JointModelRevoluteUnboundedUnaligned": (0, 2),
}  # fmt: skip


@dataclass(frozen=True)
class Joint:
    """One joint of the model: ``q[idx_q : idx_q + nq]`` and ``v[idx_v : idx_v + nv]``."""

    name: str
    kind: str
    idx_q: int
    nq: int
    idx_v: int
    nv: int

    @property
    def curved(self) -> bool:
        """Whether ``difference`` is not linear on this joint (free-flyer, spherical, planar):
        its derivative is then not ``-I``. A continuous joint's is exactly ``-1``."""
        return self.nq != self.nv and self.nv > 1

    @property
    def additive(self) -> bool:
        """Whether the joint integrates by a sum, ``q (+) v = q + v`` (revolute, prismatic,
        translation; not a continuous joint's ``(cos, sin)``)."""
        return self.kind in _ADDITIVE


#: Frame types by the name a task's ``frame_type`` gives (pinocchio's ``FrameType``, lower case).
FRAME_TYPES = {"body": pin.FrameType.BODY, "joint": pin.FrameType.JOINT,
               "fixed_joint": pin.FrameType.FIXED_JOINT, "op_frame": pin.FrameType.OP_FRAME,
               "sensor": pin.FrameType.SENSOR}  # fmt: skip
_TYPE_NAMES = {value: key for key, value in FRAME_TYPES.items()}

#: An error about an unknown frame or joint lists them all when the robot has at most this many.
LISTED = 30


@dataclass(frozen=True)
class Frame:
    """One frame of the model: its name, its type (a key of :data:`FRAME_TYPES`) and the joint
    it moves with."""

    name: str
    type: str
    joint: str


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


class PinocchioRobot(Robot):
    """A :class:`~hqp_compare.robots.Robot` on a ``pinocchio.Model``.

    Parameters
    ----------
    model
        The kinematic model (its ``Data`` is created here and reused by every step).
    name
        Label of the robot (e.g. ``"panda"``).
    spec
        The dict that rebuilds this robot through
        :func:`hqp_compare.robots.catalog.robot_from_spec` (``{}`` when built by hand).
    references
        Named configurations (shape ``(nq,)``), e.g. the SRDF's; ``default_reference`` names
        the one :meth:`reference` returns by default (``None``: the neutral configuration).
    manifest
        Provenance for :meth:`describe` (URDF hash, package versions).

    Attributes
    ----------
    joints
        The model's joints (universe excluded), in model order.
    joint_names
        One name per velocity coordinate, ``(nv,)``: a 1-DoF joint's own name; a multi-DoF
        joint's name with a suffix, e.g. ``root_joint:x .. root_joint:z`` (base linear velocity
        [m/s], base axes) and ``root_joint:wx .. root_joint:wz`` (angular, [rad/s]).
    base_nv
        Velocity coordinates of a free-flyer root (6), or 0 for a fixed base.
    velocity_limit
        ``model.velocityLimit`` [rad/s or m/s], ``(nv,)``; values ``>= 1e20`` become ``inf``.
    position_lower, position_upper
        ``model.lower/upperPositionLimit``, ``(nq,)``; ``-inf``/``inf`` where meaningless.
    position_limited
        ``(nv,)``: coordinates of joints with ``nq = nv`` (revolute, prismatic) whose limits
        are finite and below ``1e20`` in magnitude; free-flyer, continuous and spherical joints
        never are.
    limited_v_index, limited_q_index
        Velocity and configuration indices of the limited coordinates (aligned).
    """

    limited_v_index: np.ndarray
    limited_q_index: np.ndarray

    def __init__(
        self,
        model: pin.Model,
        name: str = "robot",
        spec: Mapping[str, object] | None = None,
        references: Mapping[str, np.ndarray] | None = None,
        default_reference: str | None = None,
        manifest: Mapping[str, object] | None = None,
        rebuild: Callable[[Mapping[str, object]], PinocchioRobot] | None = None,
    ) -> None:
        self.model = model
        self._rebuild = rebuild
        self.data = model.createData()
        self.name = name
        self._spec = dict(spec or {})
        self._manifest = dict(manifest or {})
        self.nq, self.nv = int(model.nq), int(model.nv)
        self.joints = tuple(
            Joint(model.names[j], model.joints[j].shortname(), model.joints[j].idx_q,
                  model.joints[j].nq, model.joints[j].idx_v, model.joints[j].nv)
            for j in range(1, model.njoints)
        )  # fmt: skip
        self._joint_by_name = {j.name: j for j in self.joints}
        names: list[str] = []
        for j in self.joints:
            if j.nv == 1:
                names.append(j.name)
            else:
                suffixes = _SUFFIXES.get(j.kind, tuple(str(i) for i in range(j.nv)))
                names.extend(f"{j.name}:{s}" for s in suffixes)
        self.joint_names = tuple(names)
        first = self.joints[0] if self.joints else None
        self.free_flyer = first is not None and first.kind == "JointModelFreeFlyer"
        #: Every joint one whose integration is ``q + v`` (revolute, prismatic, translation).
        self.additive = all(j.additive for j in self.joints)
        self.base_nv = 6 if self.free_flyer else 0

        vel = np.array(model.velocityLimit, dtype=float)
        vel[np.abs(vel) >= UNLIMITED] = np.inf
        lower = np.array(model.lowerPositionLimit, dtype=float)
        upper = np.array(model.upperPositionLimit, dtype=float)
        limited = np.zeros(self.nv, dtype=bool)
        meaningful = np.zeros(self.nq, dtype=bool)
        for j in self.joints:
            if j.nq != j.nv:  # free flyer, continuous, spherical: a manifold, no box
                continue
            qs = slice(j.idx_q, j.idx_q + j.nq)
            ok = (np.isfinite(lower[qs]) & np.isfinite(upper[qs])
                  & (np.abs(lower[qs]) < UNLIMITED) & (np.abs(upper[qs]) < UNLIMITED))  # fmt: skip
            meaningful[qs] = ok
            limited[j.idx_v : j.idx_v + j.nv] = ok
        bad = meaningful & (lower > upper)
        if np.any(bad):
            k = int(np.flatnonzero(bad)[0])
            raise RobotError(
                f"robot {name!r}: position limits of q[{k}] are inverted ({lower[k]} > "
                f"{upper[k]}): fix the URDF's <limit lower upper>"
            )
        lower[~meaningful] = -np.inf
        upper[~meaningful] = np.inf
        self.velocity_limit = _readonly(vel)
        self.position_lower = _readonly(lower)
        self.position_upper = _readonly(upper)
        limited.flags.writeable = False
        self.position_limited = limited
        self.limited_v_index = np.flatnonzero(limited)
        self.limited_q_index = np.flatnonzero(meaningful)
        self.limited_v_index.flags.writeable = False
        self.limited_q_index.flags.writeable = False

        self.references = {k: _readonly(v) for k, v in (references or {}).items()}
        for key, value in self.references.items():
            if value.shape != (self.nq,):
                raise RobotError(f"robot {name!r}: reference {key!r} must have nq={self.nq} values")
        if default_reference is not None and default_reference not in self.references:
            raise RobotError(
                f"robot {name!r}: no reference configuration {default_reference!r}; known: "
                f"{sorted(self.references)}"
            )
        self.default_reference = default_reference
        self.frames = tuple(Frame(f.name, _TYPE_NAMES.get(f.type, str(f.type)),
                                  model.names[f.parentJoint]) for f in model.frames)  # fmt: skip
        self._frame_ids: dict[str, list[int]] = {}
        for i, frame in enumerate(self.frames):
            self._frame_ids.setdefault(frame.name, []).append(i)
        self._current: PinocchioConfiguration | None = None
        self._q_shape = (self.nq,)
        #: Per frame id, read-only views ``(R, R^T, p)`` of ``data.oMf[id]``'s rotation, its
        #: transpose and translation (:meth:`PinocchioConfiguration.frame_arrays`).
        self._frame_views: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._com_views: tuple[np.ndarray, np.ndarray] | None = None
        self._placements: np.ndarray | None | bool = False  # not looked for yet
        self.total_mass = float(pin.computeTotalMass(model))

    # -- configuration space -------------------------------------------------------------

    def neutral(self) -> np.ndarray:
        return pin.neutral(self.model)

    def integrate(self, q: np.ndarray, v: np.ndarray, dt: float) -> np.ndarray:
        if self.additive:  # q + v dt, as pinocchio's revolute and prismatic joints compute it
            return _add(q, _multiply(v, dt))
        return _integrate(self.model, q, _multiply(v, dt))  # v * dt, with less overhead

    def difference(self, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        return pin.difference(self.model, q0, q1)

    def check_configuration(self, q: np.ndarray, tol: float = 1e-3) -> np.ndarray:
        """``q`` (``(nq,)``) with each joint's unit-norm coordinates (a quaternion, a
        ``(cos, sin)`` pair) normalised; a RobotError naming the joint when their norm is off
        by more than ``tol`` (e.g. an all-zero quaternion)."""
        q = np.array(q, dtype=float)
        for j in self.joints:
            unit = _UNIT_PART.get(j.kind)
            if unit is None:
                continue
            part = q[j.idx_q + unit[0] : j.idx_q + unit[1]]
            norm = float(np.linalg.norm(part))
            if not abs(norm - 1.0) <= tol:
                raise RobotError(
                    f"joint {j.name!r}: q[{j.idx_q + unit[0]}:{j.idx_q + unit[1]}] = "
                    f"{np.round(part, 6).tolist()} has norm {norm:.3g}, not 1 (a quaternion "
                    "[x, y, z, w] or a (cos, sin) pair): e.g. [0, 0, 0, 1] for no rotation"
                )
            part /= norm
        return q

    def difference_jacobian(self, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        """``d(q1 (-) q0) / d q0`` along ``q0 (+) v``, shape ``(nv, nv)``
        (``pinocchio.dDifference(..., ARG0)``): block diagonal, ``-I`` on the joints that are
        not :attr:`Joint.curved`."""
        return pin.dDifference(self.model, q0, q1, pin.ARG0)

    def reference(self, name: str | None = None) -> np.ndarray:
        """The named reference configuration (``(nq,)``, a copy); ``None``: the default one
        (the SRDF's reference posture when known, otherwise :meth:`neutral`)."""
        key = self.default_reference if name is None else name
        if key is None:
            return self.neutral()
        try:
            return self.references[key].copy()
        except KeyError:
            raise RobotError(
                f"robot {self.name!r}: no reference configuration {key!r}; known: "
                f"{sorted(self.references) or 'none (no SRDF)'}"
            ) from None

    def configuration(self, q: np.ndarray) -> PinocchioConfiguration:
        return PinocchioConfiguration(self, q)

    # -- names ---------------------------------------------------------------------------

    @property
    def coordinate_names(self) -> tuple[str, ...]:
        """One name per configuration coordinate, ``(nq,)``: a joint's velocity names where
        its ``nq = nv``, else its name with a suffix, e.g. ``root_joint:x .. root_joint:z``,
        ``root_joint:qx .. root_joint:qw`` (the base quaternion), ``wheel:cos``,
        ``wheel:sin`` (a continuous joint)."""
        names: list[str] = []
        for j in self.joints:
            if j.nq == j.nv:
                names.extend(self.joint_names[j.idx_v : j.idx_v + j.nv])
                continue
            default = ("cos", "sin") if j.nq == 2 else tuple(str(i) for i in range(j.nq))
            names.extend(f"{j.name}:{s}" for s in _Q_SUFFIXES.get(j.kind, default))
        return tuple(names)

    def joint(self, name: str) -> Joint:
        """The joint called ``name``; raises with the closest names when unknown."""
        try:
            return self._joint_by_name[name]
        except KeyError:
            raise RobotError(self._unknown("joint", name, self._joint_by_name)) from None

    def frame_id(self, name: str, frame_type: str | None = None) -> int:
        """Index in ``model.frames`` of the frame ``name``, of type ``frame_type`` (a key of
        :data:`FRAME_TYPES`; needed when several frames share the name, e.g. a link and the
        fixed joint that carries it); one-line errors naming the choices, or the close
        matches of an unknown name."""
        ids = self._frame_ids.get(name)
        if not ids:
            raise RobotError(self._unknown("frame", name, self._frame_ids))
        types = [self.frames[i].type for i in ids]
        if frame_type is None:
            if len(ids) == 1:
                return ids[0]
            raise RobotError(f"robot {self.name!r}: {len(ids)} frames are named {name!r}: give "
                             f"frame_type = {' or '.join(map(repr, types))}")  # fmt: skip
        if frame_type not in FRAME_TYPES:
            raise RobotError(f"frame_type must be one of {', '.join(FRAME_TYPES)}, got "
                             f"{frame_type!r}")  # fmt: skip
        if frame_type not in types:
            raise RobotError(f"robot {self.name!r} has no {frame_type!r} frame named {name!r}: "
                             f"give frame_type = {' or '.join(map(repr, types))}")  # fmt: skip
        return ids[types.index(frame_type)]

    @property
    def frame_names(self) -> tuple[str, ...]:
        """Every frame of the model (joints, links, fixed joints), in model order."""
        return tuple(f.name for f in self.frames)

    def _unknown(self, what: str, name: str, known) -> str:
        """The error about the unknown frame or joint ``name``: close matches, and every name
        of ``known`` when there are few, else the command that lists them."""
        known = list(known)
        close = difflib.get_close_matches(name, known, n=5, cutoff=0.5)
        text = f"robot {self.name!r} has no {what} {name!r}" + (
            f"; close matches: {close}" if close else "")  # fmt: skip
        if len(known) <= LISTED:
            return f"{text}; its {what}s: {', '.join(known)}"
        source = self._spec.get("model") or self._manifest.get("urdf_path")
        command = f"hqp-compare robot {source}" if source else "robot.frames, robot.joints"
        return f"{text}; `{command}` lists its {len(known)} {what}s"

    # -- provenance ----------------------------------------------------------------------

    def spec(self) -> dict[str, object]:
        return dict(self._spec)

    def __reduce__(self):
        """Pickled as its spec, rebuilt (once per process) by ``robot_from_spec``."""
        if not self._spec or self._rebuild is None:
            raise RobotError(f"robot {self.name!r} was built by hand (no spec): build it with "
                             "load_robot or load_urdf to send it to another process")  # fmt: skip
        return self._rebuild, (self._spec,)

    def describe(self) -> dict[str, object]:
        """A JSON-ready record for a run manifest: provenance (URDF sha256, package versions),
        dimensions, joint names and the model's limits (``None`` for ``inf``)."""

        def listed(a: np.ndarray) -> list[float | None]:
            return [float(x) if np.isfinite(x) else None for x in a]

        return {
            "name": self.name,
            **self._manifest,
            "pinocchio": pin.__version__,
            "nq": self.nq,
            "nv": self.nv,
            "free_flyer": self.free_flyer,
            "joint_names": list(self.joint_names),
            "velocity_limit": listed(self.velocity_limit),
            "position_lower": listed(self.position_lower),
            "position_upper": listed(self.position_upper),
            "references": sorted(self.references),
            "default_reference": self.default_reference,
        }

    def skeleton(self, q: np.ndarray, frames: Sequence[str] = ()) -> tuple[np.ndarray, list[int]]:
        """World positions [m] of the joint frames' origins at ``q`` and of the named
        ``frames``, ``(J, 3)``, and each point's parent index in that array (``-1`` for the
        root; a frame hangs from its joint): a stick figure of the kinematic tree (the world
        "universe" joint left out)."""
        model, data = self.model, self.model.createData()
        pin.forwardKinematics(model, data, np.asarray(q, dtype=float))
        pin.updateFramePlacements(model, data)
        points = [data.oMi[j].translation for j in range(1, model.njoints)]
        parents = [int(model.parents[j]) - 1 for j in range(1, model.njoints)]
        for name in frames:
            # a name several frames share: its first one (a link and the fixed joint that
            # carries it are placed alike)
            fid = self._frame_ids[name][0] if name in self._frame_ids else self.frame_id(name)
            points.append(data.oMf[fid].translation)
            parents.append(int(model.frames[fid].parentJoint) - 1)
        return np.array(points), parents

    def __repr__(self) -> str:
        return f"PinocchioRobot({self.name!r}, nq={self.nq}, nv={self.nv})"

    # -- the shared data, as arrays (the simulator's compiled step) ------------------------

    def placement_table(self) -> np.ndarray | None:
        """Every frame's world placement ``data.oMf[f]`` as one read-only view, shape
        ``(nframes, 12)``: row ``f`` holds ``R`` column by column (9) then ``p`` (3), and
        follows the values the kinematics write. None when the placements do not sit at one
        stride in memory with that layout (checked on every frame's address), or the model
        has mimic joints (whose Jacobian columns add up).

        ``data.oMf`` is a vector of placements allocated once with ``data``; the view spans it
        from its first element, so it is valid as long as this robot's ``data`` (which it
        keeps alive)."""
        if self._placements is False:
            self._placements = placement_table(self.model, self.data)
        return self._placements  # type: ignore[return-value]

    def joint_jacobians(self) -> np.ndarray:
        """``data.J``, ``(6, nv)``: the joints' Jacobian columns in the world frame that
        ``computeJointJacobians`` writes (a read-only view into the shared data)."""
        J = self.data.J
        J.flags.writeable = False
        return J

    def com_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """``(data.com[0], data.Jcom)``, ``(3,)`` and ``(3, nv)``: the centre of mass [m] and its
        Jacobian that ``jacobianCenterOfMass`` writes (read-only views into the shared data)."""
        if self._com_views is None:
            com, Jcom = self.data.com[0], self.data.Jcom
            com.flags.writeable = Jcom.flags.writeable = False
            self._com_views = (com, Jcom)
        return self._com_views

    def invalidate(self) -> None:
        """Mark the shared data as overwritten by a caller: the configuration built last
        recomputes its kinematics when it is read again."""
        self._current = None


class PinocchioConfiguration(Configuration):
    """The kinematics of one ``q``: joint Jacobians and frame placements, computed once
    (``computeJointJacobians`` + ``updateFramePlacements``); frame Jacobians and the centre of
    mass are computed on first request and cached in this configuration.

    The robot's ``Data`` is shared: building a newer configuration of the same robot
    overwrites it, so a configuration recomputes its kinematics if it is read again after
    that (correct, just slower; the simulator reads one configuration per step).
    """

    __slots__ = ("_model", "_data", "_jac", "_com", "_com_jac")
    robot: PinocchioRobot

    def __init__(self, robot: PinocchioRobot, q: np.ndarray) -> None:
        if type(q) is not np.ndarray or q.dtype is not _F64:
            q = np.asarray(q, dtype=float)
        if q.shape != robot._q_shape:
            raise RobotError(f"robot {robot.name!r}: q must have nq={robot.nq} values, got "
                             f"shape {q.shape}")  # fmt: skip
        # Configuration.__init__, inlined (built once per simulated step)
        self.robot, self.q = robot, q
        self._model = model = robot.model
        self._data = data = robot.data
        self._jac: dict[int, np.ndarray] = {}
        self._com: np.ndarray | None = None
        self._com_jac: np.ndarray | None = None
        _joint_jacobians(model, data, q)
        _frame_placements(model, data)
        robot._current = self

    def _compute(self) -> None:
        _joint_jacobians(self._model, self._data, self.q)
        _frame_placements(self._model, self._data)
        self.robot._current = self

    def _fresh(self) -> pin.Data:
        if self.robot._current is not self:
            self._compute()
        return self._data

    def placement(self, frame_id: int) -> pin.SE3:
        """The frame's world placement ``oMf`` (``.rotation``, ``.translation``): a view into
        the robot's shared data, valid until the robot's next configuration is built; copy
        what you keep (the tasks' fast path)."""
        return self._fresh().oMf[frame_id]

    def frame_arrays(self, frame_id: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(R, R^T, p)`` of the frame's world placement ``oMf``: its rotation (3, 3), the
        transpose and its origin [m] (3,), as :meth:`placement` gives them but as read-only
        views into the robot's shared data made once per robot (no object built per call):
        valid until the robot's next configuration is built; copy what you keep."""
        if self.robot._current is not self:
            self._compute()
        views = self.robot._frame_views.get(frame_id)
        if views is None:
            views = self.robot._frame_views[frame_id] = _views(self._data.oMf[frame_id])
        return views

    def frame_placement(self, frame_id: int) -> tuple[np.ndarray, np.ndarray]:
        """``(R, p)``: rotation (3, 3) from frame to world axes and origin position [m] (3,)
        in the world frame (copies)."""
        M = self.placement(frame_id)
        return M.rotation.copy(), M.translation.copy()

    def frame_jacobian(self, frame_id: int) -> np.ndarray:
        """World-aligned frame Jacobian, ``(6, nv)``: rows ``[p_dot; w]`` in world axes
        (read-only, cached in this configuration)."""
        J = self._jac.get(frame_id)
        if J is None:
            if self.robot._current is not self:
                self._compute()
            J = _frame_jacobian(self._model, self._data, frame_id, _WORLD_ALIGNED)
            J.setflags(write=False)
            self._jac[frame_id] = J
        return J

    def _centre_of_mass(self) -> None:
        data = self._fresh()
        _com_jacobian(self._model, data, False)  # reuses the joint Jacobians
        views = self.robot.com_arrays()
        self._com = views[0].copy()
        self._com_jac = views[1].copy()
        self._com.setflags(write=False)
        self._com_jac.setflags(write=False)

    def com(self) -> np.ndarray:
        """Centre of mass [m] in the world frame, ``(3,)`` (read-only, cached)."""
        if self._com is None:
            self._centre_of_mass()
        assert self._com is not None
        return self._com

    def com_jacobian(self) -> np.ndarray:
        """``d com / dt = J_com v``, ``(3, nv)`` (read-only, cached)."""
        if self._com_jac is None:
            self._centre_of_mass()
        assert self._com_jac is not None
        return self._com_jac


# pinocchio's functions of a step, bound once
_joint_jacobians = pin.computeJointJacobians
_frame_placements = pin.updateFramePlacements
_frame_jacobian = pin.getFrameJacobian
_com_jacobian = pin.jacobianCenterOfMass
_WORLD_ALIGNED = pin.LOCAL_WORLD_ALIGNED
_F64 = np.dtype(np.float64)
_integrate = pin.integrate
_multiply = np.multiply
_add = np.add
#: Joint kinds whose configuration is integrated by a sum, ``q (+) v = q + v``.
_ADDITIVE = frozenset(
    ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelPX", "JointModelPY",
     "JointModelPZ", "JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned",
     "JointModelTranslation")
)  # fmt: skip


def _views(M: pin.SE3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Read-only ``(R, R^T, p)`` views of the placement ``M`` held in a ``Data`` (they follow
    its later values)."""
    R, p = M.rotation, M.translation
    R.flags.writeable = p.flags.writeable = False
    return R, R.T, p
