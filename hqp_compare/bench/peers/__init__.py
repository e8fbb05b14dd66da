"""Peers of the bench: other inverse-kinematics libraries timed on the same problems.

A peer solves, at each configuration a run of our ``weighted`` strategy visited, the problem
that ``weighted`` solved there, built with its own kinematics and its own solver path; the
bench times its whole step (its kinematics update, then its solve) and checks that its answer
is ours (:func:`~hqp_compare.bench.benchmark.bench_peer`). Peers are optional packages: a
missing one is skipped with a one-line reason.

The registry :data:`PEERS` is plain data (:class:`PeerSpec`); each peer is a module of this
package exposing

- ``unavailable() -> str | None``: why the peer cannot run here (its package missing, or a
  version that conflicts), None when it can;
- ``version() -> str``: the installed version;
- ``unsupported(case) -> str | None``: why a bench case has no aligned formulation in the peer
  (a task kind it lacks, a moving target, a limit it cannot express), None when it has one;
- ``time_steps(case, Q, dampings, weights) -> (qdot, kinematics, solve, step)``: the peer's
  commands at the configurations ``Q`` and the wall times [s] of each step's kinematics
  update, its solve and its whole step, timed by the peer (in its own process for a peer in
  an environment of its own: placo, :mod:`.placo`).

pink (:mod:`.pink`) runs in this process; placo pins another pinocchio than ours and runs in
an environment of its own, through :mod:`.placo_worker` (``--peer-python``).

The helpers here build what the alignment needs on our side: the weight of each task
(:func:`task_weights_of`: a level's weight, as ``weighted`` gives it) and the problem
``weighted`` solves at a configuration (:func:`step_problem`), whose absolute damping
(``Weighted.damping``) the peer is given.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from dataclasses import dataclass
from types import ModuleType
from typing import Protocol

import numpy as np

from ...problem import StepProblem
from ...simulation import Case
from ...strategies.level_weights import task_weights
from ...strategies.weighted import DEFAULT_WEIGHTS


@dataclass(frozen=True)
class PeerSpec:
    """One peer: its ``name`` (its ``strategy`` label in the bench table), the module of this
    package that adapts it, its pip distribution, the strategy of ours whose formulation it
    is aligned with, and a one-line description."""

    name: str
    module: str
    distribution: str
    twin: str
    description: str


#: The peers the bench knows, by name.
PEERS: dict[str, PeerSpec] = {
    "pink": PeerSpec("pink", "pink", "pin-pink", "weighted",
                     "pink (pinocchio + qpsolvers): one weighted QP in the configuration "
                     "displacement, the tasks' costs the square roots of our weights"),
    "placo": PeerSpec("placo", "placo", "placo", "weighted",
                      "placo (pinocchio + eiquadprog, C++): soft tasks weighted as ours, in the "
                      "configuration displacement, in an environment of its own"),
}  # fmt: skip


class PeerError(Exception):
    """A peer's run failed (its process, its output): the bench says so in one line."""


class PeerStep(Protocol):
    """A peer's problem for one case: :meth:`kinematics` then :meth:`solve`, every step."""

    def kinematics(self, q: np.ndarray) -> None:
        """The peer's own kinematics update at ``q``."""

    def solve(self, damping: float) -> np.ndarray:
        """The peer's command ``qdot`` [rad/s], shape ``(nv,)``, at the last
        :meth:`kinematics` configuration, with absolute Tikhonov damping ``damping``."""


def peer_module(name: str) -> ModuleType:
    """The adapter module of peer ``name`` (importing it does not import the peer)."""
    return importlib.import_module(f"{__name__}.{PEERS[name].module}")


def unavailable(name: str) -> str | None:
    """Why peer ``name`` cannot run here (one line), or None when it can."""
    if name not in PEERS:
        return f"unknown peer {name!r} (known: {', '.join(PEERS)})"
    reason: str | None = peer_module(name).unavailable()
    return reason


def task_weights_of(case: Case, weights: Sequence[float] = DEFAULT_WEIGHTS) -> np.ndarray:
    """The weight ``w`` of each task of ``case``, shape ``(p,)``: its level's weight in
    ``weighted`` (one weight per level with rows, highest first, :func:`task_weights`)."""
    levels = case.levels()
    level_rows = [sum(case.tasks[k].dim for k in ks) for ks in levels]
    w_levels = np.ones(len(levels))
    has_rows = np.array(level_rows) > 0
    w_levels[has_rows] = task_weights(weights, int(np.count_nonzero(has_rows)))
    w = np.empty(len(case.tasks))
    for level, ks in enumerate(levels):
        w[ks] = w_levels[level]
    return w


def step_problem(case: Case, q: np.ndarray, t: float = 0.0,
                 previous_qdot: np.ndarray | None = None) -> StepProblem:  # fmt: skip
    """The step problem the simulator builds at ``q`` (time ``t``): each level's stacked
    ``J_k`` and ``v_k = sigma_dot_des,k(t) + lambda_k e_k``, the case's box with its step box
    (the position limits) folded in."""
    robot = case.robot
    config = robot.configuration(np.asarray(q, dtype=float))
    jacobians, velocities = [], []
    for ks in case.levels():
        tasks = [case.tasks[k] for k in ks]
        jacobians.append(np.vstack([task.jacobian(config) for task in tasks]))
        velocities.append(np.concatenate([task.desired_velocity(t) + task.gain
                                          * task.error(config, t) for task in tasks]))  # fmt: skip
    lower, upper = np.asarray(case.lower, float), np.asarray(case.upper, float)
    if case.step_box is not None:
        previous = np.zeros(robot.nv) if previous_qdot is None else previous_qdot
        lower, upper = case.step_box.box(np.asarray(q, float), previous, lower, upper, case.dt)
    return StepProblem(jacobians, velocities, lower, upper, q=np.asarray(q, float), dt=case.dt)
