"""Seeded random suites over URDF robots: a ``[random]`` section whose ``[random.robot]`` has
``models``.

Case ``i`` of seed ``S`` draws everything from :func:`~.random_common.case_rng` ``(S, i)``, so it
is the same case whatever ``--cases``, ``--case`` or ``--jobs``; cases are built when read. The
section, with its defaults::

    [random]
    count = 100                 # cases r0000.. (overridden by --cases)
    seed = 0                    # integer >= 0 (overridden by --seed)

    [random.robot]
    models = ["panda", "ur5"]   # required: each case draws one, uniformly (see .suite_models:
                                # a robot name, a .urdf file or a table with `frames`)
    q0 = "uniform"              # or "reference": the model's reference posture
    margin = 0.05               # share of each limited joint's range kept clear at both ends
    singular_margin = 0.01      # least singular value kept at drawn configurations

    [random.tasks]
    levels = [1, 3]             # levels below the feet, uniform over the integers of [min, max]
    pose = 0.5                  # share of cases whose hand task is the 6-D pose (else 3-D position)
    gain = [5.0, 50.0]          # 1/s, log-uniform per level

    [random.targets]
    displacement = 0.5          # rad: target configuration q* = q0 (+) U(-d, d), see below
    conflicting = 0.3           # share of cases whose tasks get independent targets

    [random.limits]
    velocity_scale = [0.2, 0.6] # of the model's velocity limits, uniform per case
    position = true             # fold the position limits into each step's velocity box
    position_gain = 0.5         # of the position box, in (0, 1] (with position = true)
    acceleration = true | a     # acceleration limits: published data (none where a model has
    acceleration_scale = 1.0    #   none) or a for every joint; braking replaces position_gain
    jerk = true | j             # jerk limits likewise (with acceleration limits)
    jerk_scale = 1.0

    [random.inequalities]       # optional: obstacles and support polygons
                                # (.random_inequalities)

A range may be written as one number. Unknown keys are errors naming the file and key.

Stack (highest priority first, one level each unless said):

The frames (hands, second frame, feet) come from the model: :mod:`~hqp_compare.robots.suite_frames`.

1. humanoids (free-flyer): both feet's poses (``frame_pose``, one level, priority 1), held at
   their pose at ``q0``;
2. the hand: its pose (6-D, ``[m; rad]``) with probability ``pose``, else its position (3-D, m);
   a humanoid's hand is the left or the right one, drawn;
3. optionally, the position of a second frame: past the elbow of an arm (its origin moves in 3-D,
   unlike a point of a spherical shoulder's upper arm), the other hand of a humanoid;
4. optionally, the posture (``sigma = q``, base excluded) at the bottom.

``L`` levels are drawn in ``levels`` (at most 3): the hand, plus ``L - 1`` of (second frame,
posture), drawn without replacement and kept in this order. Task tolerances are
``[simulation].tolerance`` (both parts of a pose).

Configurations. Limited coordinates (revolute and prismatic joints with finite limits) have an
inner box ``[lo + m (hi - lo), hi - m (hi - lo)]``, ``m = margin``. ``q0 = "uniform"`` draws each
limited coordinate uniformly in its inner box, each continuous joint's angle in ``[-pi, pi)``,
and keeps the reference base pose; ``"reference"`` is the model's reference posture with each
revolute coordinate moved by a multiple of ``2 pi`` into its limits when it is outside (kinova's
``arm_up`` has joint 3 at ``-pi/2``, outside ``[0.33, 5.95]``: the same posture as
``3 pi / 2``). A target configuration is ``q* = q0 (+) v``, ``v_j ~ U(-d, d)`` on the displaced
coordinates, which are then clipped into their inner box. The displaced coordinates are the
actuated ones, except for humanoids the base and the joints between the base and a foot: the
feet stay where the first level holds them, so a reachable humanoid target keeps both feet.

Targets are frame values, ``target = task.value(robot.configuration(q*))``. *Reachable*: every
task takes its target from one ``q*``, so ``e_k(q*) = 0`` for all ``k``. *Conflicting*: task
``k`` from its own ``q*_k``. Non-singularity: a uniform ``q0`` and every ``q*`` are redrawn
until the feet's Jacobian ``J_f`` and every other level's ``J_k N_f`` above the posture
(``N_f = I - J_f^+ J_f``, ``I`` for an arm) have least singular values of at least
``singular_margin`` (m or rad per rad); a reference ``q0`` is kept as it is. The stack as a whole
is not tested: it is rank-deficient by construction on these arms (the tool point lies on the
last joint's axis, and the last joints' axes meet at the second frame, so the two positions
have 5 independent rows), which makes the second frame compete with the hand.

Limits: the model's velocity limits times ``velocity_scale`` (an unlimited free-flyer base stays
unlimited) and, with ``position = true``, the position box of :class:`PositionLimitBox`; with
``acceleration`` (or ``acceleration_scale``) given, the viable box of
:mod:`~hqp_compare.robots.viable_box` instead (``docs/limits.md``).

:attr:`Case.params` records the draws: index, seed, model, q0, stack, hand frame, targets,
velocity scale, target configuration(s) and redraws.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import ScenarioError
from ..robots.limits import POSITION_GAIN, PositionLimitBox, velocity_limits
from ..robots.viable_box import rate_box
from ..simulation.case import Case, StepBox
from ..tasks import Task, make_task
from .case_set import CaseSet, SuiteIds
from .limits_section import rate_setting
from .random_common import (
    case_id,
    case_rng,
    count_and_seed,
    flag,
    overrides,
    share,
    subsection,
    value_range,
)
from .random_inequalities import (
    InequalitySettings,
    add_inequalities,
    inequality_rng,
    parse_inequalities,
)
from .section import Section
from .suite_models import SuiteModel, parse_model, suite_robot

if TYPE_CHECKING:
    from ..robots.pinocchio_robot import PinocchioRobot
    from ..robots.suite_frames import SuiteFrames

#: Attempts at a non-singular configuration before giving up on a case.
MAX_DRAWS = 1000
#: Joint kinds whose coordinate is an angle (moved by 2 pi into its limits).
REVOLUTE = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")


@dataclass(frozen=True)
class RobotSuiteSettings:
    """Validated parameters of the section (ranges as ``(min, max)``)."""

    models: tuple[SuiteModel, ...]
    q0: str = "uniform"
    margin: float = 0.05
    singular_margin: float = 0.01
    levels: tuple[int, int] = (1, 3)
    pose: float = 0.5
    gain: tuple[float, float] = (5.0, 50.0)
    displacement: float = 0.5
    conflicting: float = 0.3
    velocity_scale: tuple[float, float] = (0.2, 0.6)
    position: bool = True
    position_gain: float = POSITION_GAIN
    acceleration: bool | float | None = None
    acceleration_scale: float = 1.0
    jerk: bool | float | None = None
    jerk_scale: float = 1.0
    inequalities: InequalitySettings | None = None

    def summary(self) -> dict[str, object]:
        """JSON-ready form (for manifests): ``models`` as written (``inequalities`` only when
        given)."""
        out = {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}
        if self.inequalities is None:
            del out["inequalities"]
        return {**out, "models": [m.summary() for m in self.models]}


def is_robot_suite(section: Section) -> bool:
    """True when ``[random]`` has ``[random.robot].models`` (this module's grammar)."""
    robot = section.table.get("robot")
    return isinstance(robot, Mapping) and "models" in robot


# --------------------------------------------------------------------------- validation


def _models(section: Section, folder: Path) -> tuple[SuiteModel, ...]:
    value = section.table.get("models")
    if not isinstance(value, list) or not value:
        section.fail(f"must be a non-empty list of robots (names, .urdf files or tables), got "
                     f"{value!r}", "models")  # fmt: skip
    models = tuple(parse_model(section, i + 1, v, folder) for i, v in enumerate(value))
    if len(set(models)) != len(models):
        section.fail(f"lists a model twice: {value!r}", "models")
    return models


def parse_robot_suite(section: Section, folder: Path = Path(".")
                      ) -> tuple[RobotSuiteSettings, int, int]:  # fmt: skip
    """Validate ``[random]`` (URDF paths relative to ``folder``); returns the settings, the
    file's ``count`` and ``seed``."""
    section.only("count", "seed", "robot", "tasks", "targets", "limits", "inequalities")
    count, seed = count_and_seed(section)
    robot = subsection(section, "robot")
    robot.only("models", "q0", "margin", "singular_margin")
    d = RobotSuiteSettings(models=_models(robot, folder))
    q0 = robot.string("q0", default=d.q0, choices=("uniform", "reference"))
    margin = robot.number("margin", default=d.margin, nonneg=True)
    if margin >= 0.5:
        robot.fail(f"must be below 0.5 (a share of each joint's range), got {margin:g}", "margin")
    singular = robot.number("singular_margin", default=d.singular_margin, nonneg=True)

    tasks = subsection(section, "tasks")
    tasks.only("levels", "pose", "gain")
    levels = value_range(tasks, "levels", d.levels, positive=True, integer=True)
    if levels[1] > 3:
        tasks.fail(f"max is 3 (hand, second frame, posture), got {levels[1]}", "levels")
    pose = share(tasks, "pose", d.pose)
    gain = value_range(tasks, "gain", d.gain, positive=True)

    targets = subsection(section, "targets")
    targets.only("displacement", "conflicting")
    displacement = targets.number("displacement", default=d.displacement, positive=True)
    conflicting = share(targets, "conflicting", d.conflicting)

    limits = subsection(section, "limits")
    limits.only("velocity_scale", "position", "position_gain", "acceleration",
                "acceleration_scale", "jerk", "jerk_scale")  # fmt: skip
    rates: dict[str, tuple[bool | float | None, float]] = {}
    for kind in ("acceleration", "jerk"):
        value, rate_scale = rate_setting(limits, kind)
        if isinstance(value, Mapping):
            limits.fail("must be true or a number (joint names differ between models)", kind)
        rates[kind] = value, rate_scale
    if rates["jerk"][0] is not None and rates["acceleration"][0] is None:
        limits.fail("jerk limits need acceleration limits (acceleration = true or a value)",
                    "jerk")  # fmt: skip
    if rates["acceleration"][0] is not None and limits.has("position_gain"):
        limits.fail("does not apply with acceleration limits: braking bounds the approach to a "
                    "position limit", "position_gain")  # fmt: skip
    scale = value_range(limits, "velocity_scale", d.velocity_scale, positive=True)
    position = flag(limits, "position", d.position)
    gain_p = limits.number("position_gain", default=d.position_gain, positive=True)
    if gain_p > 1:
        limits.fail(f"must be in (0, 1], got {gain_p:g}", "position_gain")
    if not position and limits.has("position_gain"):
        limits.fail("applies with `position = true` only", "position_gain")

    settings = RobotSuiteSettings(
        models=d.models, q0=q0, margin=margin, singular_margin=singular, levels=levels,
        pose=pose, gain=gain, displacement=displacement, conflicting=conflicting,
        velocity_scale=scale, position=position, position_gain=gain_p,
        acceleration=rates["acceleration"][0], acceleration_scale=rates["acceleration"][1],
        jerk=rates["jerk"][0], jerk_scale=rates["jerk"][1],
        inequalities=parse_inequalities(section),
    )  # fmt: skip
    return settings, count, seed


# --------------------------------------------------------------------------- robots


@dataclass(frozen=True)
class _Geometry:
    """Index sets of one robot: velocity indices ``*_v``, configuration indices ``*_q``.

    ``limited_q``, ``lower``, ``upper``: the position-limited coordinates and their inner box
    [rad or m]; ``revolute``: which of them are angles; ``continuous_v``: the actuated
    coordinates without limits (continuous joints); ``displaced_v``: the coordinates a target
    displaces; ``displaced``: which limited coordinates are displaced.
    """

    limited_q: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    revolute: np.ndarray
    continuous_v: np.ndarray
    displaced_v: np.ndarray
    displaced: np.ndarray


@functools.cache
def _geometry(entry: SuiteModel, margin: float) -> _Geometry:
    """The index sets of the robot of ``entry`` with an inner box of ``margin`` (a share of
    each range); the legs (joints between the base and a foot) are not displaced."""
    robot, frames = suite_robot(entry)
    iq, iv = robot.limited_q_index, robot.limited_v_index
    lo, hi = robot.position_lower[iq], robot.position_upper[iq]
    span = hi - lo
    kind = {j.idx_v: j.kind for j in robot.joints}
    revolute = np.array([kind.get(int(v)) in REVOLUTE for v in iv], dtype=bool)
    actuated = np.arange(robot.base_nv, robot.nv)
    continuous = np.setdiff1d(actuated, iv)
    legs: set[int] = set()
    model = robot.model
    for foot in frames.feet:
        for joint in model.supports[model.frames[robot.frame_id(foot)].parentJoint]:
            j = model.joints[joint]
            if j.nv and j.shortname() != "JointModelFreeFlyer":
                legs.update(range(j.idx_v, j.idx_v + j.nv))
    displaced_v = np.array([v for v in actuated if v not in legs], dtype=int)
    return _Geometry(limited_q=iq, lower=lo + margin * span, upper=hi - margin * span,
                     revolute=revolute, continuous_v=continuous, displaced_v=displaced_v,
                     displaced=np.isin(iv, displaced_v))  # fmt: skip


def _reference(robot: PinocchioRobot, geo: _Geometry, cid: str) -> np.ndarray:
    """The reference posture with revolute coordinates moved by ``2 pi k`` into their limits;
    raises when a coordinate stays outside."""
    q = robot.reference()
    iq = robot.limited_q_index
    lo, hi = robot.position_lower[iq], robot.position_upper[iq]
    x = q[iq]
    turns = np.ceil((lo - x) / (2 * math.pi))  # the least k with x + 2 pi k >= lo
    moved = np.where(geo.revolute & ((x < lo) | (x > hi)), x + 2 * math.pi * turns, x)
    outside = np.flatnonzero((moved < lo) | (moved > hi))
    if outside.size:
        name = robot.joint_names[int(robot.limited_v_index[outside[0]])]
        raise ScenarioError(f"case {cid}: the reference posture of {robot.name} is outside the "
                            f"position limits of {name}: use q0 = 'uniform'")  # fmt: skip
    q[iq] = moved
    return q


# --------------------------------------------------------------------------- generation


@dataclass(frozen=True)
class _Level:
    """One priority level of a drawn stack: its slot name and tasks (without targets yet)."""

    slot: str
    tasks: tuple[Task, ...]


def _stack(robot: PinocchioRobot, model: SuiteFrames, s: RobotSuiteSettings,
           rng: np.random.Generator, tolerance: float) -> tuple[list[_Level], str]:  # fmt: skip
    """The levels of a case and its hand frame (draws: hand side, levels, extras, pose)."""
    side = int(rng.integers(len(model.hands)))
    hand = model.hands[side]
    second = model.second if model.second is not None else model.hands[1 - side]
    count = int(rng.integers(s.levels[0], s.levels[1] + 1))
    extras = np.sort(rng.choice(2, size=count - 1, replace=False))
    pose = bool(rng.random() < s.pose)
    levels: list[_Level] = []
    if model.feet:
        feet = tuple(make_task(robot, "frame_pose", name=f"{foot}_pose", frame=foot,
                               tolerance=tolerance) for foot in model.feet)  # fmt: skip
        levels.append(_Level("feet_pose", feet))
    kind = "frame_pose" if pose else "frame_position"
    suffix = kind.removeprefix("frame_")
    task = make_task(robot, kind, name=f"{hand}_{suffix}", frame=hand, tolerance=tolerance)
    levels.append(_Level(f"hand_{suffix}", (task,)))
    if 0 in extras:
        task = make_task(robot, "frame_position", name=f"{second}_position", frame=second,
                         tolerance=tolerance)  # fmt: skip
        levels.append(_Level("second_position", (task,)))
    if 1 in extras:
        levels.append(_Level("posture", (make_task(robot, "posture", name="posture",
                                                   tolerance=tolerance),)))  # fmt: skip
    return levels, hand


def _regular(robot: PinocchioRobot, levels: list[_Level], q: np.ndarray, margin: float) -> bool:
    """True when, at ``q``, the feet's Jacobian ``J_f`` (humanoids) and every other level's
    ``J_k N_f`` above the posture have least singular values ``>= margin``, ``N_f = I - J_f^+
    J_f`` the null-space projector of the feet (``I`` for an arm): each level can move in every
    direction of its task while the feet stay put."""
    config = robot.configuration(q)
    null = np.eye(robot.nv)
    blocks = []
    for level in levels:
        if level.slot == "posture":
            continue
        J = np.vstack([t.jacobian(config) for t in level.tasks])
        if level.slot == "feet_pose":
            null -= np.linalg.pinv(J) @ J
            blocks.append(J)
        else:
            blocks.append(J @ null)
    return all(np.linalg.svd(J, compute_uv=False)[-1] >= margin for J in blocks)


def _draw_regular(
    draw: Callable[[], np.ndarray],
    robot: PinocchioRobot,
    levels: list[_Level],
    margin: float,
    what: str,
    cid: str,
) -> tuple[np.ndarray, int]:
    """``draw()`` until :func:`_regular`; returns the configuration and the number of redraws."""
    for attempt in range(MAX_DRAWS):
        q = draw()
        if _regular(robot, levels, q, margin):
            return q, attempt
    raise ScenarioError(f"case {cid}: no {what} at least singular_margin={margin:g} from "
                        f"singularities in {MAX_DRAWS} draws; lower [random.robot]."
                        "singular_margin")  # fmt: skip


def generate_robot_case(s: RobotSuiteSettings, seed: int, index: int, dt: float, horizon: float,
                        tolerance: float) -> Case:  # fmt: skip
    """Case ``index`` of the suite of ``seed``: a pure function of its arguments.

    The draws, in this order from :func:`case_rng`: the model; the stack (hand side, levels,
    extras, pose or position); reachable or conflicting; the velocity scale; the gains (one per
    level); ``q0``; the target configuration(s). Inequality levels
    (:mod:`.random_inequalities`) draw from a generator of their own, after these.
    """
    cid = case_id(index)
    rng = case_rng(seed, index)
    entry = s.models[int(rng.integers(len(s.models)))]
    (robot, frames), geo = suite_robot(entry), _geometry(entry, s.margin)
    levels, hand = _stack(robot, frames, s, rng, tolerance)
    tasks = [task for level in levels for task in level.tasks]
    priorities = [k + 1 for k, level in enumerate(levels) for _ in level.tasks]
    conflicting = bool(rng.random() < s.conflicting)
    scale = float(rng.uniform(*s.velocity_scale))
    gains = np.exp(rng.uniform(np.log(s.gain[0]), np.log(s.gain[1]), size=len(levels)))

    def uniform() -> np.ndarray:
        v = np.zeros(robot.nv)
        v[geo.continuous_v] = rng.uniform(-math.pi, math.pi, size=geo.continuous_v.size)
        q = robot.integrate(robot.reference(), v, 1.0)
        q[geo.limited_q] = rng.uniform(geo.lower, geo.upper)
        return q

    redraws = 0
    if s.q0 == "uniform":
        q0, redraws = _draw_regular(uniform, robot, levels, s.singular_margin,
                                    "initial configuration", cid)  # fmt: skip
    else:
        q0 = _reference(robot, geo, cid)
    moved_q = geo.limited_q[geo.displaced]
    lo, hi = geo.lower[geo.displaced], geo.upper[geo.displaced]

    def target() -> np.ndarray:
        v = np.zeros(robot.nv)
        v[geo.displaced_v] = rng.uniform(-s.displacement, s.displacement, geo.displaced_v.size)
        q = robot.integrate(q0, v, 1.0)
        q[moved_q] = np.clip(q[moved_q], lo, hi)
        return q

    configs = []
    for _ in range(len(tasks) if conflicting else 1):
        q_star, extra = _draw_regular(target, robot, levels, s.singular_margin,
                                      "target configuration", cid)  # fmt: skip
        configs.append(q_star)
        redraws += extra
    for k, task in enumerate(tasks):
        task.gain = float(gains[priorities[k] - 1])
        q_star = configs[k if conflicting else 0]
        task.set_target(task.value(robot.configuration(q_star)), None)
    added: dict[str, object] | None = None
    if s.inequalities is not None:
        tasks, priorities, added = add_inequalities(
            robot, tasks, priorities, q0, hand, frames.feet, s.inequalities,
            inequality_rng(seed, index), tolerance)  # fmt: skip

    limits = velocity_limits(robot, None, scale)
    record: dict[str, object] = {"velocity": limits.to_dict(), "velocity_scale": scale,
                                 "position": s.position}  # fmt: skip
    step_box: StepBox | None = PositionLimitBox(robot, s.position_gain) if s.position else None
    if s.acceleration is not None:
        step_box, rates = rate_box(robot, s.acceleration, s.acceleration_scale, s.jerk,
                                   s.jerk_scale, s.position)  # fmt: skip
        record.update(rates)
    elif s.position:
        record["position_gain"] = s.position_gain
    params: dict[str, object] = {
        "index": index,
        "seed": seed,
        "model": robot.name,
        "q0": s.q0,
        "stack": [level.slot for level in levels],
        "hand": hand,
        "targets": "conflicting" if conflicting else "reachable",
        "velocity_scale": scale,
        "target_configurations": [q.tolist() for q in configs],
        "redraws": redraws,
        **({} if added is None else {"inequalities": added}),
    }
    return Case(id=cid, robot=robot, q0=q0, tasks=tasks, lower=-limits.limit, upper=limits.limit,
                dt=dt, horizon=horizon, params=params, priorities=priorities,
                step_box=step_box,
                limits=record)  # fmt: skip


def build_robot_cases(
    section: Section,
    dt: float,
    horizon: float,
    tolerance: float,
    cases: int | None = None,
    seed: int | None = None,
    folder: Path = Path("."),
) -> tuple[CaseSet, int, dict[str, object]]:
    """Validate the section and return its lazy cases ``r0000 .. r{count-1}``, the seed used
    and the settings for the manifest (``cases``, ``seed``: ``--cases``, ``--seed``; URDF
    files relative to ``folder``)."""
    settings, count, file_seed = parse_robot_suite(section, folder)
    count, seed = overrides(section, count, file_seed, cases, seed)
    ids = SuiteIds(count, case_id)
    built = CaseSet(ids, lambda i: generate_robot_case(settings, seed, i, dt, horizon, tolerance))
    return built, seed, {"count": count, "random": settings.summary()}
