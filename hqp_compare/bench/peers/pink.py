"""pink (PyPI ``pin-pink``) as a peer of ``weighted``: the same QP, built and solved by pink.

pink solves, in the configuration displacement ``dq`` of one step (``qdot = dq / dt``),

    minimize    1/2 dq' (delta I + sum_k J_k' C_k^2 J_k) dq + sum_k (alpha_k e_k)' C_k^2 J_k dq
    subject to  G dq <= h                  (its limits: configuration, velocity)

that is ``sum_k ||C_k (J_k dq + alpha_k e_k)||^2 + delta ||dq||^2`` with ``C_k`` the task's
*cost* (a diagonal), ``alpha_k`` its *gain* (per step) and ``delta`` an *absolute* Tikhonov
damping (``pink.solve_ik``, ``Task.compute_qp_objective``, read from pink 4.4). With
``dq = dt x`` and pink's error the opposite of ours (``J_k dq = -alpha_k e_k`` is its task
law), this is ``dt^2`` times ``weighted``'s objective
``sum_k w_k ||J_k x - lambda_k e_k||^2 + eps ||x||^2`` when

- ``C_k = sqrt(w_k)``: the costs are the square roots of our weights (a level's weight for
  each of its tasks, :func:`~hqp_compare.bench.peers.task_weights_of`);
- ``alpha_k = lambda_k dt``: pink's gain is our gain [1/s] over one step;
- ``delta = eps = rho max_i (J'WJ)_ii``: pink's damping is absolute, ours relative to the
  step's Hessian, so the peer is given ``Weighted.damping`` of the step;
- the box is pink's own limits: ``ConfigurationLimit`` with our position-limit gain (0.5,
  pink's default too: ``gain (q_max - q) / dt`` inside the limits, as our
  :class:`~hqp_compare.robots.limits.PositionLimitBox`) and ``VelocityLimit`` with our scaled
  velocity limits (``dq <= dt v_max``);
- the solver is ours (daqp), its primal tolerance ``dt`` times ours (:data:`PRIMAL_TOL`): in
  pink's units, a displacement.

The tasks: ``posture`` is pink's ``PostureTask`` (``e = q - q_des``, ``J = I``, the floating
base left out, as ours), ``com`` pink's ``ComTask`` (a zero cost on the axes ours leaves
out). pink's ``FrameTask`` is another task (a body twist ``log6`` of the pose error, with its
``Jlog6``), so ``frame_pose`` and ``frame_position`` are pink tasks written here
(:class:`_WorldFrameTask`, a subclass of pink's ``Task`` read from pink's ``Configuration``):
world-aligned, position and orientation decoupled, as :mod:`hqp_compare.tasks.frame`. Other
task kinds, moving targets and other step boxes have no aligned pink formulation here: the
case is skipped (:func:`unsupported`).

pink works on a copy of the robot's pinocchio model (it hangs its limits on the model) and
its own data: its kinematics (``Configuration.update``: ``computeJointJacobians``,
``updateFramePlacements``) are its own.
"""

from __future__ import annotations

import importlib.metadata
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from ...robots.limits import PositionLimitBox
from ...simulation import Case
from ...strategies.weighted import DEFAULT_WEIGHTS

#: The task kinds with an aligned pink task.
KINDS = ("frame_pose", "frame_position", "posture", "com")
#: The solver pink is given: ours (``weighted`` solves on daqp by default).
SOLVER = "daqp"
#: daqp's primal feasibility tolerance in velocity units [rad/s]: pink's QP is in the
#: displacement ``dq = dt qdot``, so daqp's default ``primal_tol`` (1e-6, absolute) lets a
#: bound be crossed by up to ``1e-6 / dt`` rad/s (1e-3 at T = 1 ms; 2e-5 rad/s seen on talos,
#: a limit left inactive). pink is given ``primal_tol = PRIMAL_TOL dt``; ``weighted``'s
#: answers are certified on their active set (:mod:`hqp_compare.qp.tolerances`).
PRIMAL_TOL = 1e-9


def unavailable() -> str | None:
    """Why pink cannot run here (one line), or None when it can."""
    try:
        import pink  # noqa: F401
    except ImportError as exc:
        return f"pink is not installed ({exc}); pip install pin-pink, or pip install -e '.[peers]'"
    return None


def version() -> str:
    """pink's installed version."""
    return importlib.metadata.version("pin-pink")


def unsupported(case: Case) -> str | None:
    """Why ``case`` has no aligned pink formulation (one line), or None when it has one."""
    from ...robots.pinocchio_robot import PinocchioRobot

    robot = case.robot
    if not isinstance(robot, PinocchioRobot):
        return f"{type(robot).__name__} is no pinocchio robot"
    curved = any(j.curved and j.idx_v >= robot.base_nv for j in robot.joints)
    for task in case.tasks:
        if task.kind not in KINDS:
            return f"task {task.name!r}: kind {task.kind!r} has no aligned pink task"
        if not task.static:
            return f"task {task.name!r}: a moving target (pink's tasks hold a fixed target)"
        if task.kind == "posture" and (task.dim != robot.nv - robot.base_nv or curved):
            return (f"task {task.name!r}: pink's posture leaves the floating base out and is "
                    "the identity on the joints")  # fmt: skip
    if case.step_box is not None and type(case.step_box) is not PositionLimitBox:
        return f"step box {type(case.step_box).__name__} is no pink limit"
    lower, upper = np.asarray(case.lower, float), np.asarray(case.upper, float)
    if not np.array_equal(lower, -upper) or np.any(upper <= 0):
        return "pink's velocity limit is symmetric about zero and positive"
    return None


class _PinkStep:
    """The pink problem of one case (:func:`prepare`): its configuration, tasks and limits."""

    def __init__(self, case: Case, weights: Sequence[float]) -> None:
        import pink
        import pinocchio as pin
        from pink.limits import ConfigurationLimit, VelocityLimit

        from ...robots.pinocchio_robot import PinocchioRobot
        from . import task_weights_of

        reason = unsupported(case)
        if reason is not None:
            raise ValueError(f"pink: case {case.id!r}: {reason}")
        robot = case.robot
        assert isinstance(robot, PinocchioRobot)  # checked by unsupported
        model = pin.Model(robot.model)  # a copy: pink sets attributes on its model
        self.model, self.dt = model, case.dt
        self.configuration = pink.Configuration(model, model.createData(), np.asarray(case.q0))
        cost = np.sqrt(task_weights_of(case, weights))
        self.tasks = [_pink_task(task, float(c), case.dt, pink, pin)
                      for task, c in zip(case.tasks, cost, strict=True)]  # fmt: skip
        self.limits: list[Any] = [VelocityLimit(model, np.asarray(case.upper, float))]
        if isinstance(case.step_box, PositionLimitBox):
            self.limits.insert(0, ConfigurationLimit(model, config_limit_gain=case.step_box.gain))
        self._solve_ik = pink.solve_ik

    def kinematics(self, q: np.ndarray) -> None:
        self.configuration.update(q)

    def solve(self, damping: float) -> np.ndarray:
        qdot: np.ndarray = self._solve_ik(self.configuration, self.tasks, self.dt, solver=SOLVER,
                                          damping=damping, limits=self.limits,
                                          primal_tol=PRIMAL_TOL * self.dt)  # fmt: skip
        return qdot


def prepare(case: Case, weights: Sequence[float] = DEFAULT_WEIGHTS) -> _PinkStep:
    """pink's problem for ``case`` aligned with ``weighted(weights)`` (see the module doc);
    ValueError when the case is :func:`unsupported`."""
    return _PinkStep(case, weights)


def time_steps(case: Case, Q: np.ndarray, dampings: np.ndarray,
               weights: Sequence[float] = DEFAULT_WEIGHTS,
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """pink's commands at the configurations ``Q`` (N x nq) with the dampings ``dampings``
    (N), and the wall times [s] of each step's kinematics update, solve and both
    (``time.perf_counter``, the simulator's BLAS threads): ``(qdot (N x nv), kinematics (N),
    solve (N), step (N))``; a step pink raises on (``NoSolutionFound``) has a NaN command."""
    from ...simulation.clik import blas_limits

    step = prepare(case, weights)
    N = Q.shape[0]
    kinematics, solve = np.empty(N), np.empty(N)
    qdot = np.full((N, case.robot.nv), np.nan)
    clock = time.perf_counter
    with blas_limits():
        for i in range(N):
            start = clock()
            step.kinematics(Q[i])
            middle = clock()
            try:
                qdot[i] = step.solve(float(dampings[i]))
            except Exception:  # pink's solver failed (NoSolutionFound): a failed step
                pass
            end = clock()
            kinematics[i], solve[i] = middle - start, end - middle
    return qdot, kinematics, solve, kinematics + solve


def solve_step(case: Case, q: np.ndarray, damping: float,
               weights: Sequence[float] = DEFAULT_WEIGHTS) -> np.ndarray:  # fmt: skip
    """pink's ``qdot`` [rad/s] at ``q``, from scratch (prepare, kinematics, solve)."""
    step = prepare(case, weights)
    step.kinematics(np.asarray(q, dtype=float))
    return step.solve(damping)


def _pink_task(task, cost: float, dt: float, pink, pin):
    """The pink task aligned with our ``task``: cost ``sqrt(w)``, gain ``lambda dt``."""
    gain = task.gain * dt
    if task.kind == "posture":
        posture = pink.tasks.PostureTask(cost=cost, gain=gain)
        posture.set_target(np.asarray(task.target, dtype=float))
        return posture
    if task.kind == "com":
        axes = ["xyz".index(a) for a in task.axes]
        costs = np.zeros(3)
        costs[axes] = cost
        com = pink.tasks.ComTask(cost=costs, gain=gain)
        target = np.zeros(3)
        target[axes] = task.target
        com.set_target(target)
        return com
    rotation = pin.Quaternion(task.target[3:]).matrix() if task.kind == "frame_pose" else None
    return _world_frame_task(pink, pin)(task.frame_id, task.target[:3], rotation, cost, gain)


_WORLD_FRAME_TASK: Any = None


def _world_frame_task(pink, pin):
    """:class:`_WorldFrameTask`, defined on first use (its base class is pink's)."""
    global _WORLD_FRAME_TASK
    if _WORLD_FRAME_TASK is not None:
        return _WORLD_FRAME_TASK

    local_world_aligned = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    get_frame_jacobian, log3 = pin.getFrameJacobian, pin.log3

    base: Any = pink.tasks.Task

    class _WorldFrameTask(base):
        """A frame's world position, or pose with the orientation decoupled (our
        ``frame_position``, ``frame_pose``) as a pink task: pink's error is the opposite of
        ours, ``-[p_des - p; log3(R_des R')]``, and its Jacobian ours, the rows of the
        ``LOCAL_WORLD_ALIGNED`` frame Jacobian, both read from pink's configuration."""

        def __init__(self, frame_id: int, position: np.ndarray, rotation: np.ndarray | None,
                     cost: float, gain: float) -> None:  # fmt: skip
            super().__init__(cost=cost, gain=gain)
            self.frame_id = frame_id
            self.position = np.array(position, dtype=float)
            self.rotation = None if rotation is None else np.array(rotation, dtype=float)
            self.rows = 3 if rotation is None else 6

        def compute_error(self, configuration) -> np.ndarray:
            M = configuration.data.oMf[self.frame_id]
            e = np.empty(self.rows)
            np.subtract(M.translation, self.position, out=e[:3])
            if self.rotation is not None:
                e[3:] = -log3(self.rotation @ M.rotation.T)
            return e

        def compute_jacobian(self, configuration) -> np.ndarray:
            J = get_frame_jacobian(configuration.model, configuration.data, self.frame_id,
                                   local_world_aligned)  # fmt: skip
            return np.asarray(J[: self.rows])

        def __repr__(self) -> str:
            return f"WorldFrameTask(frame_id={self.frame_id}, rows={self.rows})"

    _WORLD_FRAME_TASK = _WorldFrameTask
    return _WORLD_FRAME_TASK
