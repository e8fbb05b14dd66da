"""The simulator's step on a pinocchio robot, around pinocchio's own kinematics: the
bookkeeping and Euler update of step ``i - 1`` (:func:`record_step`), then, once pinocchio has
written the kinematics of ``q_i`` into its ``Data``, every task's error, Jacobian and desired
velocity and the step's velocity box (:func:`evaluate_tasks`).

The tasks are those of :mod:`hqp_compare.tasks` with a constant target: a frame's position,
orientation or pose, the posture of additive joints, the centre of mass. Each value is the
same floating-point expression as the task's own method, so the same bits:

- a frame's world-aligned Jacobian (pinocchio's ``LOCAL_WORLD_ALIGNED``), on the columns of
  the joints that support the frame: ``J_lin = J_o,lin - p x J_o,ang``, ``J_ang = J_o,ang``,
  with ``J_o = data.J`` (the joints' columns in the world frame) and ``p`` the frame's origin
  (zero on the other columns);
- ``e = target - p`` (position), ``target - q`` on the posture's rows, ``target - c`` (centre
  of mass); an orientation error ``log3(R_des R^T)`` from the BLAS product ``R_des R^T``,
  which comes computed as the tasks compute it, by the tasks' :func:`~hqp_compare.kernels.
  rotations.log3`;
- ``v = gain e + sigma_dot_des``.
"""

from __future__ import annotations

import math

import numpy as np

from .backend import jit
from .box import fold_position_limits
from .rotations import log3

#: Task kinds of :func:`evaluate_tasks` (``ipar`` at :data:`HEAD`).
FRAME_POSITION, FRAME_ORIENTATION, FRAME_POSE, POSTURE, COM = 0, 1, 2, 3, 4
#: ``ipar[:HEAD] = (n, nq, additive, p, M, N, limited)``.
HEAD = 7


@jit
def record_step(i: int, H: np.ndarray, u: np.ndarray, q: np.ndarray, fpar: np.ndarray,
                ipar: np.ndarray) -> int:  # fmt: skip
    """Bookkeeping of step ``i - 1`` (``i > 0``), ``u`` its command: 0 (nothing written) if
    ``u`` is not finite; else ``H[i - 1, qdot] = u`` and, on a robot whose joints all
    integrate by a sum (``ipar[2]``), ``q_i = q_{i-1} + u T`` into ``H[i, q]`` and ``q``
    (``(nq,)``, the array handed to pinocchio). Returns 1.

    ``H``'s columns are the simulator's (``q`` (``nq``), ``qdot`` (``n``), ...), ``fpar[0] = T``.
    """
    n, nq, additive = ipar[0], ipar[1], ipar[2]
    for j in range(n):
        if not (abs(u[j]) < math.inf):
            return 0
    for j in range(n):
        H[i - 1, nq + j] = u[j]
    if additive:
        dt = fpar[0]
        for j in range(n):
            x = H[i - 1, j] + u[j] * dt
            H[i, j] = x
            q[j] = x
    return 1


@jit
def evaluate_tasks(
    i: int,
    H: np.ndarray,
    J: np.ndarray,
    fpar: np.ndarray,
    ipar: np.ndarray,
    Jo: np.ndarray,
    frames: np.ndarray,
    rotation_products: np.ndarray,
    com: np.ndarray,
    Jcom: np.ndarray,
    boxes: np.ndarray,
) -> None:
    """Task evaluation of step ``i`` at ``q_i = H[i, :nq]`` from the kinematics pinocchio wrote:
    ``Jo`` (``data.J``, ``(6, n)``), ``frames`` (every frame's ``R`` column by column then
    ``p``, ``(nframes, 12)``), ``com`` and ``Jcom`` (``data.com[0]``, ``data.Jcom``) and
    ``rotation_products`` (``(slots, 3, 3)``, ``R_des R^T`` of the orientation tasks in task
    order, whose ``log3`` is their error). Writes ``J`` (``(M, n)``), the errors ``e`` and, for
    ``i < N``, the desired velocities ``v`` into
    ``H[i]``; unless ``boxes`` is empty (``(2, 0, n)``), for ``i < N`` also the step's box
    ``boxes[:, i]`` (``(2, N, n)``): ``[lower, upper]`` with the position limits of the
    ``limited`` coordinates folded in.

    ``ipar = (n, nq, additive, p, M, N, limited, kinds[p], frame[p], starts[p + 1],
    support[p, n], index[M], q_index[limited], v_index[limited])``: ``frame`` a frame task's
    row in ``frames``; ``support`` 1 on the columns of the joints that move the frame;
    ``index`` per row a posture row's configuration coordinate, a centre-of-mass row's axis.
    ``fpar = (T, target[M], feed[M], gains[p], lower[n], upper[n], q_min[limited],
    q_max[limited], k[limited])``.
    """
    n, nq, p, M, N, limited = ipar[0], ipar[1], ipar[3], ipar[4], ipar[5], ipar[6]
    kinds = ipar[HEAD : HEAD + p]
    frame = ipar[HEAD + p : HEAD + 2 * p]
    starts = ipar[HEAD + 2 * p : HEAD + 3 * p + 1]
    support = ipar[HEAD + 3 * p + 1 : HEAD + 3 * p + 1 + p * n]
    index = ipar[HEAD + 3 * p + 1 + p * n : HEAD + 3 * p + 1 + p * n + M]
    rest = HEAD + 3 * p + 1 + p * n + M
    q_index = ipar[rest : rest + limited]
    v_index = ipar[rest + limited : rest + 2 * limited]
    target = fpar[1 : 1 + M]
    feed = fpar[1 + M : 1 + 2 * M]
    gains = fpar[1 + 2 * M : 1 + 2 * M + p]
    at = 1 + 2 * M + p
    lower, upper = fpar[at : at + n], fpar[at + n : at + 2 * n]
    at += 2 * n
    q_min, q_max = fpar[at : at + limited], fpar[at + limited : at + 2 * limited]
    k = fpar[at + 2 * limited : at + 3 * limited]
    ce, cv = nq + n, nq + n + M
    slot = 0
    for t in range(p):
        a, b, kind = starts[t], starts[t + 1], kinds[t]
        if kind == FRAME_POSITION or kind == FRAME_ORIENTATION or kind == FRAME_POSE:
            f = frame[t]
            p0, p1, p2 = frames[f, 9], frames[f, 10], frames[f, 11]
            lin = a if kind != FRAME_ORIENTATION else -1
            ang = a + 3 if kind == FRAME_POSE else (a if kind == FRAME_ORIENTATION else -1)
            for j in range(n):
                if support[t * n + j] == 0:
                    for r in range(a, b):
                        J[r, j] = 0.0
                    continue
                w0, w1, w2 = Jo[3, j], Jo[4, j], Jo[5, j]
                if lin >= 0:
                    J[lin, j] = Jo[0, j] - (p1 * w2 - p2 * w1)
                    J[lin + 1, j] = Jo[1, j] - (p2 * w0 - p0 * w2)
                    J[lin + 2, j] = Jo[2, j] - (p0 * w1 - p1 * w0)
                if ang >= 0:
                    J[ang, j] = w0
                    J[ang + 1, j] = w1
                    J[ang + 2, j] = w2
            if lin >= 0:
                H[i, ce + lin] = target[lin] - p0
                H[i, ce + lin + 1] = target[lin + 1] - p1
                H[i, ce + lin + 2] = target[lin + 2] - p2
            if ang >= 0:
                log3(rotation_products[slot], H[i, ce + ang : ce + ang + 3])
                slot += 1
        elif kind == POSTURE:
            for r in range(a, b):
                for j in range(n):
                    J[r, j] = 0.0
                J[r, index[r] - (nq - n)] = 1.0
                H[i, ce + r] = target[r] - H[i, index[r]]
        else:  # COM
            for r in range(a, b):
                for j in range(n):
                    J[r, j] = Jcom[index[r], j]
                H[i, ce + r] = target[r] - com[index[r]]
        if i < N:
            g = gains[t]
            for r in range(a, b):
                H[i, cv + r] = g * H[i, ce + r] + feed[r]
    if i < boxes.shape[1]:  # the step's box asked for (i < N)
        lo, hi = boxes[0, i], boxes[1, i]
        for j in range(n):
            lo[j] = lower[j]
            hi[j] = upper[j]
        fold_position_limits(H[i, :nq], q_index, v_index, q_min, q_max, k, lo, hi)
