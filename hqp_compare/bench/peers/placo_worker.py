"""The placo side of the placo peer, run as a script by a Python whose environment holds placo
(placo pins its own pinocchio, so it usually lives in an environment of its own; see
:mod:`hqp_compare.bench.peers.placo`). It imports numpy, pinocchio and placo only, never
``hqp_compare``.

    python placo_worker.py --version              # prints placo's version
    python placo_worker.py SPEC.json DATA.npz OUT.npz

``SPEC.json``: the URDF file, the joints in our order, the masked (locked) joints, ``dt`` and
the tasks (kind, frame, target, gain, weight); ``DATA.npz``: the configurations ``Q`` (N x n,
our joints), the dampings ``D`` (N), the velocity limits ``upper`` (n), the position limits
``q_min``, ``q_max`` (n, +-inf where none) and the position-limit gain ``position_gain``.
``OUT.npz``: ``qdot`` (N x n, NaN where placo raised) and the wall times [s] of each step's
parts (N each, ``time.perf_counter``): ``kinematics`` (``state.q``, ``update_kinematics``),
``solve`` (``KinematicsSolver.solve`` alone) and ``step`` (the whole step: the kinematics, the
targets moved and the box set in Python, the solve).

The problem is that of ``weighted`` (the module doc of the adapter says why): placo's tasks are
world-aligned and decoupled as ours (its ``PositionTask``: ``p_des - p`` with the
``LOCAL_WORLD_ALIGNED`` Jacobian; its ``OrientationTask``: ``log3(R_des R')`` with the
angular rows; its ``JointsTask``: ``q_des - q``), soft, weighted ``w`` (placo's objective is
``sum_k w_k ||A_k dq - b_k||^2 + r ||dq||^2``, ``r`` its problem's regularization), in the
displacement ``dq`` of one step; but placo asks each task for its whole error in one step
(``A dq = e``), so each step the worker moves each target to ``lambda dt`` of the way from the
current value (``p + lambda dt (p_des - p)``; ``exp3(lambda dt log3(R_des R')) R``;
``q + lambda dt (q_des - q)``), which makes placo's ``b`` our ``lambda dt e``. The box is one
hard ``JointSpaceHalfSpacesConstraint`` whose bounds are our step box ``[lo, hi]`` times ``dt``
about ``q``; placo's own joint and velocity limits are off (its joint limits have no gain).
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
import xml.etree.ElementTree as ET

# run as a script, this folder comes first on the path, and its placo.py (the adapter) would
# shadow placo itself
_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or os.curdir) != _HERE]


def _kinematic_urdf(path: str) -> str:
    """A copy of the URDF without visual and collision elements (placo loads their meshes)."""
    tree = ET.parse(path)
    for link in tree.getroot().iter("link"):
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                link.remove(element)
    out = os.path.join(tempfile.mkdtemp(prefix="placo-peer-"), "robot.urdf")
    tree.write(out)
    return out


def main(argv: list[str]) -> int:
    if argv == ["--version"]:
        from importlib.metadata import version

        import placo  # noqa: F401

        print(version("placo"))
        return 0
    import numpy as np
    import pinocchio as pin
    import placo

    spec_path, data_path, out_path = argv
    with open(spec_path) as f:
        spec = json.load(f)
    data = np.load(data_path)
    Q, D = data["Q"], data["D"]
    upper, q_min, q_max = data["upper"], data["q_min"], data["q_max"]
    gain = float(data["position_gain"])
    dt = float(spec["dt"])
    robot = placo.RobotWrapper(_kinematic_urdf(spec["urdf"]), placo.Flags.ignore_collisions)
    solver = placo.KinematicsSolver(robot)
    solver.mask_fbase(True)
    solver.enable_joint_limits(False)
    solver.enable_velocity_limits(False)
    solver.dt = dt
    for name in spec["masked"]:
        solver.mask_dof(name)
    joints = spec["joints"]
    n = len(joints)
    qi = np.array([robot.get_joint_offset(j) for j in joints])
    vi = np.array([robot.get_joint_v_offset(j) for j in joints])
    tasks = []
    for task in spec["tasks"]:
        weight, kind = float(task["weight"]), task["kind"]
        if kind in ("frame_pose", "frame_position"):
            position = solver.add_position_task(task["frame"], np.array(task["position"]))
            position.configure(task["name"] + " position", "soft", weight)
            orientation = None
            if kind == "frame_pose":
                orientation = solver.add_orientation_task(task["frame"],
                                                          np.array(task["rotation"]))  # fmt: skip
                orientation.configure(task["name"] + " orientation", "soft", weight)
            tasks.append((task, position, orientation))
        else:  # posture
            posture = solver.add_joints_task()
            posture.configure(task["name"], "soft", weight)
            tasks.append((task, posture, None))
    A = np.zeros((2 * n, robot.model.nq))
    A[np.arange(n), qi] = 1.0
    A[n + np.arange(n), qi] = -1.0
    box = solver.add_joint_space_half_spaces_constraint(A, np.zeros(2 * n))
    box.configure("box", "hard", 1.0)
    targets = [(np.array(t["position"]) if "position" in t else None,
                np.array(t["rotation"]) if "rotation" in t else None,
                np.array([t["joints"][j] for j in joints]) if "joints" in t else None)
               for t, _, _ in tasks]  # fmt: skip
    N = Q.shape[0]
    qdot = np.full((N, n), np.nan)
    kinematics, solve, whole = np.empty(N), np.empty(N), np.empty(N)
    clock = time.perf_counter
    state = robot.state.q.copy()
    for i in range(N):
        q = Q[i]
        start = clock()
        state[qi] = q
        robot.state.q = state
        robot.update_kinematics()
        middle = clock()
        try:
            for (task, first, second), (p_des, R_des, q_des) in zip(tasks, targets, strict=True):
                s = task["gain"] * dt  # our gain over one step: placo asks for the whole error
                if q_des is not None:
                    first.set_joints(dict(zip(joints, (q + s * (q_des - q)).tolist(),
                                              strict=True)))  # fmt: skip
                    continue
                T = robot.get_T_world_frame(task["frame"])
                p = T[:3, 3]
                first.target_world = p + s * (p_des - p)
                if second is not None:
                    R = T[:3, :3]
                    second.R_world_frame = pin.exp3(s * pin.log3(R_des @ R.T)) @ R
            lo = np.maximum(-upper, np.minimum(gain * (q_min - q) / dt, 0.0))
            hi = np.minimum(upper, np.maximum(gain * (q_max - q) / dt, 0.0))
            box.b = np.concatenate((q + dt * hi, -(q + dt * lo)))
            solver.problem.regularization = float(D[i])
            aligned = clock()
            dq = solver.solve(False)
            solved = clock()
            qdot[i] = dq[vi] / dt
        except Exception as exc:  # placo's QP failed: a failed step (NaN)
            aligned = solved = clock()
            print(f"placo step {i}: {type(exc).__name__}: {exc}", file=sys.stderr)
        kinematics[i], solve[i], whole[i] = middle - start, solved - aligned, solved - start
    np.savez(out_path, qdot=qdot, kinematics=kinematics, solve=solve, step=whole)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
