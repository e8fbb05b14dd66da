"""placo (PyPI ``placo``, Rhoban) as a peer of ``weighted``, in an environment of its own.

placo pins its own pinocchio (placo 0.10 requires pin 3.8; this project runs on pin 4.1), so
it is run in a Python of another environment: the bench's ``--peer-python PATH`` (or the
environment variable :data:`PYTHON_VARIABLE`), e.g. ``python -m venv /tmp/placo-venv &&
/tmp/placo-venv/bin/pip install placo``; a placo importable here is used in this Python. The
peer writes the case's problem (the URDF file, the tasks, the limits) and the configurations
to a temporary folder, runs :mod:`.placo_worker` there as a script, and reads back the
commands and the times the worker took of each step with ``time.perf_counter`` (its
kinematics: ``state.q`` and ``update_kinematics``; its solve: ``KinematicsSolver.solve``
alone; the whole step: both, and in between the targets moved and the box set in Python, the
alignment below, about three quarters of panda's step): the process start is not timed.

placo's kinematics QP (``KinematicsSolver``, read from placo's source, ``kinematics_solver``,
``problem``, ``position_task``, ``orientation_task``, ``joints_task``) is, in the displacement
``dq = dt qdot``, ``sum_k w_k ||A_k dq - b_k||^2 + r ||dq||^2`` over its soft tasks, under
its hard constraints, solved by eiquadprog (a dual active-set method). Its tasks are ours:
world-aligned, position and orientation decoupled (``p_des - p`` with the
``LOCAL_WORLD_ALIGNED`` Jacobian, ``log3(R_des R')`` with the angular rows, ``q_des - q``).
Aligned with ``weighted`` when

- the weights are ours, ``w_k`` (placo weighs the squared residual, as we do);
- the damping is absolute: ``r = eps`` of the step (``Weighted.damping``), placo's problem
  regularization;
- the gain: placo asks each task for its whole error in one step (``A dq = e``), so each step
  every target is moved ``lambda_k dt`` of the way from the current value (by placo's
  kinematics), making ``b_k = lambda_k dt e_k``;
- the box is one hard ``JointSpaceHalfSpacesConstraint``, our step box (velocity limits,
  position limits with gain 0.5) times ``dt`` about ``q``; placo's own limits are off (its
  joint limits have no gain);
- the floating base placo always adds is masked, as are our locked joints (held at 0 in placo,
  which is exact when no task's frame depends on them: panda's fingers).

Supported: fixed-base robots of revolute and prismatic joints (a model of example-robot-data,
or a URDF), tasks ``frame_pose``, ``frame_position``, ``posture`` with fixed targets, the
position box or none, symmetric finite velocity limits.
"""

from __future__ import annotations

import functools
import json
import os
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ...robots.limits import PositionLimitBox
from ...simulation import Case
from ...strategies.weighted import DEFAULT_WEIGHTS

#: The environment variable naming the Python of placo's environment (``--peer-python``).
PYTHON_VARIABLE = "HQP_COMPARE_PEER_PYTHON"
#: The task kinds with an aligned placo task.
KINDS = ("frame_pose", "frame_position", "posture")
#: The worker script, run by placo's Python.
WORKER = Path(__file__).with_name("placo_worker.py")
#: Longest wait for the worker [s]: a version check, and a run (its set-up and steps).
VERSION_TIMEOUT, RUN_TIMEOUT = 120.0, 1800.0


def python() -> str | None:
    """The Python that runs placo: ``$HQP_COMPARE_PEER_PYTHON`` when set, else this one when
    placo is importable here, else None."""
    configured = os.environ.get(PYTHON_VARIABLE)
    if configured:
        return configured
    import importlib.util

    return sys.executable if importlib.util.find_spec("placo") is not None else None


@functools.cache
def _version(executable: str) -> tuple[str | None, str | None]:
    """``(placo's version, None)`` in ``executable``, or ``(None, why not)``."""
    try:
        done = subprocess.run([executable, str(WORKER), "--version"], capture_output=True,
                              text=True, timeout=VERSION_TIMEOUT, check=False)  # fmt: skip
    except (OSError, subprocess.TimeoutExpired) as exc:
        return None, f"{executable} does not run: {exc}"
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["no output"])[-1]
        return None, f"placo does not import in {executable}: {last}"
    return done.stdout.strip(), None


def unavailable() -> str | None:
    """Why placo cannot run (one line), or None when it can."""
    executable = python()
    if executable is None:
        return (f"placo is not installed here and no --peer-python (or ${PYTHON_VARIABLE}) "
                "names a Python that has it (it pins pinocchio 3.8: python -m venv "
                "/tmp/placo-venv && /tmp/placo-venv/bin/pip install placo)")  # fmt: skip
    return _version(executable)[1]


def version() -> str:
    """placo's version in its Python."""
    executable = python()
    found = _version(executable)[0] if executable else None
    return found or "?"


def _urdf(robot) -> Path | None:
    """The robot's URDF file: example-robot-data's for a named model, else None."""
    spec = robot.spec()
    if "model" in spec:
        from ...robots.catalog import model_files

        return model_files(str(spec["model"]))[0]
    return None


def unsupported(case: Case) -> str | None:
    """Why ``case`` has no aligned placo formulation (one line), or None when it has one."""
    from ...robots.pinocchio_robot import PinocchioRobot

    robot = case.robot
    if not isinstance(robot, PinocchioRobot):
        return f"{type(robot).__name__} is no pinocchio robot"
    if robot.base_nv or any(j.nq != 1 or j.nv != 1 for j in robot.joints):
        return "placo's peer takes fixed-base robots of revolute and prismatic joints"
    spec = robot.spec()
    if "model" not in spec and "urdf" not in spec:
        return "the robot has no URDF for placo"
    for task in case.tasks:
        if task.kind not in KINDS:
            return f"task {task.name!r}: kind {task.kind!r} has no aligned placo task"
        if not task.static:
            return f"task {task.name!r}: a moving target"
    if case.step_box is not None and type(case.step_box) is not PositionLimitBox:
        return f"step box {type(case.step_box).__name__} is no placo constraint here"
    lower, upper = np.asarray(case.lower, float), np.asarray(case.upper, float)
    if not np.array_equal(lower, -upper) or not np.all(np.isfinite(upper) & (upper > 0)):
        return "the placo peer takes finite velocity limits symmetric about zero"
    return None


def _problem(case: Case, weights: Sequence[float], folder: Path) -> dict[str, object]:
    """The JSON spec of the worker (the URDF written into ``folder`` when it is text)."""
    import pinocchio as pin

    from . import task_weights_of

    robot = case.robot
    spec = robot.spec()
    urdf = _urdf(robot)
    if urdf is None:
        urdf = folder / "robot.urdf"
        urdf.write_text(str(spec["urdf"]))
    names = list(robot.joint_names)
    tasks: list[dict[str, object]] = []
    for task, w in zip(case.tasks, task_weights_of(case, weights), strict=True):
        entry: dict[str, object] = {"kind": task.kind, "name": task.name, "gain": task.gain,
                                    "weight": float(w)}  # fmt: skip
        if task.kind == "posture":
            entry["joints"] = dict(zip(names, np.asarray(task.target, float).tolist(),
                                       strict=True))  # fmt: skip
        else:
            entry["frame"] = task.frame  # type: ignore[attr-defined]
            entry["position"] = np.asarray(task.target[:3], float).tolist()
            if task.kind == "frame_pose":
                entry["rotation"] = pin.Quaternion(np.asarray(task.target[3:], float)) \
                    .matrix().tolist()  # fmt: skip
        tasks.append(entry)
    locked = spec.get("locked_joints")
    masked = [str(j) for j in locked] if isinstance(locked, list) else []
    return {"urdf": str(urdf), "joints": names, "masked": masked, "dt": case.dt, "tasks": tasks}


def time_steps(case: Case, Q: np.ndarray, dampings: np.ndarray,
               weights: Sequence[float] = DEFAULT_WEIGHTS,
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """placo's commands at the configurations ``Q`` (N x n) with the dampings ``dampings``
    (N), and the wall times [s] of each step's kinematics, solve and whole step, taken by the
    worker: ``(qdot (N x n), kinematics (N), solve (N), step (N))``; NaN commands where placo
    raised. A PeerError when the worker fails."""
    from . import PeerError

    executable = python()
    if executable is None:
        raise PeerError(str(unavailable()))
    robot = case.robot
    box = case.step_box
    upper = np.asarray(case.upper, float)
    q_min = np.asarray(robot.position_lower, float)
    q_max = np.asarray(robot.position_upper, float)
    limited = np.asarray(robot.position_limited, bool)
    if not isinstance(box, PositionLimitBox):  # no position box: the velocity limits alone
        limited = np.zeros_like(limited)
    q_min, q_max = np.where(limited, q_min, -np.inf), np.where(limited, q_max, np.inf)
    gain = box.gain if isinstance(box, PositionLimitBox) else 1.0
    with tempfile.TemporaryDirectory(prefix="hqp-placo-") as tmp:
        folder = Path(tmp)
        (folder / "spec.json").write_text(json.dumps(_problem(case, weights, folder)))
        np.savez(folder / "data.npz", Q=np.asarray(Q, float), D=np.asarray(dampings, float),
                 upper=upper, q_min=q_min, q_max=q_max, position_gain=gain)  # fmt: skip
        argv = [executable, str(WORKER), str(folder / "spec.json"), str(folder / "data.npz"),
                str(folder / "out.npz")]  # fmt: skip
        try:
            done = subprocess.run(argv, capture_output=True, text=True, timeout=RUN_TIMEOUT,
                                  check=False)  # fmt: skip
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise PeerError(f"placo's worker did not finish: {exc}") from None
        if done.returncode != 0 or not (folder / "out.npz").is_file():
            last = (done.stderr.strip().splitlines() or ["no output"])[-1]
            raise PeerError(f"placo's worker failed (exit {done.returncode}): {last}")
        with np.load(folder / "out.npz") as out:
            return out["qdot"], out["kinematics"], out["solve"], out["step"]
