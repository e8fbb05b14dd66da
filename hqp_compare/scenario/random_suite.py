"""Seeded random suites of planar arms: the ``[random]`` section of a scenario file (a
``[random.robot]`` with ``models`` selects the URDF-robot suite of :mod:`.random_robots`).

A suite of ``count`` cases is fully determined by its seed ``S`` and the section's parameters:
case ``i`` (id ``r0003`` for ``i = 3``) draws everything from its own generator
``default_rng(SeedSequence(S, spawn_key=(i,)))``, i.e. the ``i``-th child of ``SeedSequence(S)``.
It is therefore the same case on every machine, whatever the suite size, the selection
(``--case``) or the number of worker processes. The section, with its defaults::

    [random]
    count = 100                 # cases (overridden by --cases)
    seed = 0                    # integer >= 0 (overridden by --seed)

    [random.robot]
    links = [5, 12]             # number of links n, uniform over the integers of [min, max]
    link_length = [0.3, 1.0]    # m, each link uniform in [min, max]
    q0 = [-3.14159, 3.14159]    # rad, each joint of the initial configuration uniform
    singular_margin = 0.02      # smallest singular value / reach kept at q0 and the targets

    [random.tasks]
    pool = ["position:end", "orientation:end", "position:inner"]
    levels = [1, 3]             # tasks drawn from the pool (without replacement), above posture
    shuffle = false             # false: drawn tasks keep the pool's order of priority
    posture = 1.0               # probability of a joint-posture task at the bottom
    gain = [10.0, 100.0]        # 1/s, each task log-uniform in [min, max]

    [random.targets]
    displacement = 1.0          # rad: target configuration q* = q0 + U(-d, d) per joint
    conflicting = 0.3           # share of cases whose tasks get independent targets

    [random.limits]
    magnitude = [1.0, 5.0]      # rad/s: |lower_j| and upper_j uniform in [min, max]
    asymmetric = 0.5            # share of cases whose |lower_j| and upper_j are drawn apart
    velocity_scale = 1.0        # multiplies the drawn limits (no draw depends on it: a sweep
                                # over it keeps every case's other draws)

A range may be written as one number (a fixed value). A pool entry is a task kind of the
scenario files' vocabulary (``position``, ``orientation``) on the end effector (``:end``, the
default) or on the end of a link drawn per case (``:inner``, in ``2..n-1-c``, ``c`` the number
of end-effector tasks in the stack, so that the stack keeps full row rank generically); the older
names ``ee_position``, ``ee_orientation`` and ``point_position`` are accepted aliases. Tasks are
named ``ee_position``, ``ee_orientation``, ``link3_position``, ...;
``posture`` (``sigma = q``) is always the lowest priority. The tolerance of every task is
``[simulation].tolerance``.

Targets. In a *reachable* case every task's target is its value at one configuration ``q*``, so
all tasks are met together there (``e_k(q*) = 0`` for every ``k``). In a *conflicting* case task
``k`` gets its target from its own configuration ``q*_k = q0 + U(-d, d)``: each task alone is
reachable, but the lower ones generally cannot all be met with the higher ones (a posture task at
the bottom never can, up to a null set; two position/orientation tasks on a redundant arm
sometimes still can). Non-singularity: ``q0`` and every target
configuration are redrawn until the position Jacobian of every position task and of the end
effector has ``sigma_min >= singular_margin * sum(l)`` (:meth:`PlanarArm.is_singular`), and so
has the stacked Jacobian of the tasks above the posture when it has at most ``n`` rows.

Every case records what was drawn in :attr:`Case.params` (index, seed, stack, targets kind,
target configuration(s), limits kind, redraws) so ``hqp-compare run FILE --case r0003`` reruns it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ..errors import ScenarioError
from ..robots import PlanarArm
from ..simulation.case import Case
from ..tasks import POOL_ALIASES, Task, make_task
from .case_set import CaseSet, SuiteIds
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
from .section import Section

#: Link choices of a pool entry: the end effector, or a link drawn per case below it.
LINK_CHOICES = ("end", "inner")
#: The default pool, as ``kind:link`` entries (posture is separate: always at the bottom).
DEFAULT_POOL = ("position:end", "orientation:end", "position:inner")
#: Attempts at a non-singular configuration before giving up on a case.
MAX_DRAWS = 1000
#: The most links of a random planar arm (and of ``hqp-compare bench --sizes``): a step's
#: matrices take ``8 n^2`` bytes each (100,000 links: 74 GiB).
MAX_LINKS = 1000


@dataclass(frozen=True)
class RandomSettings:
    """Validated parameters of a ``[random]`` section (ranges as ``(min, max)``)."""

    links: tuple[int, int] = (5, 12)
    link_length: tuple[float, float] = (0.3, 1.0)
    q0: tuple[float, float] = (-math.pi, math.pi)
    singular_margin: float = 0.02
    pool: tuple[str, ...] = DEFAULT_POOL
    levels: tuple[int, int] = (1, 3)
    shuffle: bool = False
    posture: float = 1.0
    gain: tuple[float, float] = (10.0, 100.0)
    displacement: float = 1.0
    conflicting: float = 0.3
    magnitude: tuple[float, float] = (1.0, 5.0)
    asymmetric: float = 0.5
    velocity_scale: float = 1.0

    def summary(self) -> dict[str, object]:
        """JSON-ready form (for manifests)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


# --------------------------------------------------------------------------- validation


#: The task kinds of a planar arm a pool may draw (posture is set by ``posture``).
PLANAR_POOL_KINDS = ("orientation", "position")


def _pool(section: Section, pool: object) -> tuple[str, ...]:
    """The pool as ``kind:link`` entries: a task kind of a planar arm (posture aside: see
    :data:`~hqp_compare.tasks.TASK_KINDS`; the kinds of URDF robots are
    :mod:`.random_robots`') with ``:end`` (default) or ``:inner``, or one of the older names
    of :data:`~hqp_compare.tasks.POOL_ALIASES`."""
    if not isinstance(pool, list) or not pool or not all(isinstance(k, str) for k in pool):
        section.fail(f"must be a non-empty list of task kinds, got {pool!r}", "pool")
    kinds = list(PLANAR_POOL_KINDS)
    entries, unknown = [], []
    for entry in pool:
        kind, _, link = (":".join(POOL_ALIASES[entry]) if entry in POOL_ALIASES else entry
                         ).partition(":")  # fmt: skip
        link = link or "end"
        if kind not in kinds or link not in LINK_CHOICES:
            unknown.append(entry)
        entries.append(f"{kind}:{link}")
    if unknown:
        section.fail(f"unknown task kind(s) {unknown}; choose from {kinds}, each optionally "
                     f"with ':end' or ':inner' (posture is set by `posture`; the older names "
                     f"{sorted(POOL_ALIASES)} are accepted)", "pool")  # fmt: skip
    if len(set(entries)) != len(entries):
        section.fail(f"lists a kind twice: {pool!r}", "pool")
    return tuple(entries)


def parse_random_section(section: Section) -> tuple[RandomSettings, int, int]:
    """Validate ``[random]``; returns the settings, the file's ``count`` and ``seed``."""
    d = RandomSettings()
    section.only("count", "seed", "robot", "tasks", "targets", "limits")
    count, seed = count_and_seed(section)

    robot = subsection(section, "robot")
    robot.only("links", "link_length", "q0", "singular_margin")
    links = value_range(robot, "links", d.links, positive=True, integer=True)
    if links[1] > MAX_LINKS:
        robot.fail(f"max {links[1]:,} exceeds the cap of {MAX_LINKS:,} links (an arm's "
                   f"matrices grow as the square of its links)", "links")  # fmt: skip
    link_length = value_range(robot, "link_length", d.link_length, positive=True)
    q0 = value_range(robot, "q0", d.q0)
    margin = robot.number("singular_margin", default=d.singular_margin, positive=True)
    if margin >= 1:
        robot.fail(f"must be < 1 (a share of the reach), got {margin:g}", "singular_margin")

    tasks = subsection(section, "tasks")
    tasks.only("pool", "levels", "shuffle", "posture", "gain")
    pool = _pool(tasks, tasks.table.get("pool", list(d.pool)))
    levels = value_range(tasks, "levels", d.levels, positive=True, integer=True)
    if levels[1] > len(pool):
        tasks.fail(f"max {levels[1]} exceeds the {len(pool)} kind(s) of `pool` (drawn without "
                   "replacement)", "levels")  # fmt: skip
    shuffle = flag(tasks, "shuffle", d.shuffle)
    posture = share(tasks, "posture", d.posture)
    gain = value_range(tasks, "gain", d.gain, positive=True)
    if any(entry.endswith(":inner") for entry in pool):  # room for links 2..n-1-c below c
        ee = min(levels[1] - 1, sum(entry.endswith(":end") for entry in pool))
        if links[0] < 3 + ee:
            robot.fail(f"min must be >= {3 + ee} for inner-link tasks below {ee} end-effector "
                       f"task(s), got {links[0]}", "links")  # fmt: skip
    elif "position:end" in pool and links[0] < 2:
        robot.fail(f"min must be >= 2 for an end-effector position task, got {links[0]}", "links")

    targets = subsection(section, "targets")
    targets.only("displacement", "conflicting")
    displacement = targets.number("displacement", default=d.displacement, positive=True)
    conflicting = share(targets, "conflicting", d.conflicting)

    limits = subsection(section, "limits")
    limits.only("magnitude", "asymmetric", "velocity_scale")
    magnitude = value_range(limits, "magnitude", d.magnitude, positive=True)
    asymmetric = share(limits, "asymmetric", d.asymmetric)
    velocity_scale = limits.number("velocity_scale", default=d.velocity_scale, positive=True)

    settings = RandomSettings(
        links=links, link_length=link_length, q0=q0, singular_margin=margin, pool=tuple(pool),
        levels=levels, shuffle=shuffle, posture=posture, gain=gain, displacement=displacement,
        conflicting=conflicting, magnitude=magnitude, asymmetric=asymmetric,
        velocity_scale=velocity_scale,
    )  # fmt: skip
    return settings, count, seed


# --------------------------------------------------------------------------- generation


@dataclass(frozen=True)
class _Slot:
    """One level of a drawn stack: task kind and the link it acts on (None: posture)."""

    kind: str
    link: int | None
    end: bool

    @property
    def name(self) -> str:
        if self.kind == "posture":
            return "posture"
        return f"ee_{self.kind}" if self.end else f"link{self.link}_{self.kind}"

    def task(self, arm: PlanarArm, tolerance: float) -> Task:
        """The slot's task on ``arm``, without its target yet."""
        extra = {} if self.link is None else {"link": self.link}
        return make_task(arm, self.kind, name=self.name, tolerance=tolerance, **extra)


def _regular(arm: PlanarArm, stack: list[_Slot], tasks: list[Task], q: np.ndarray,
             margin: float) -> bool:  # fmt: skip
    """True when ``q`` is at least ``margin`` (relative to the reach) from every singularity:
    the position Jacobian of the end effector and of every position task, and the stacked
    Jacobian of the tasks above the posture when it has at most ``n`` rows."""
    config = arm.configuration(q)
    reach = arm.link_lengths.sum()
    links = sorted({arm.n} | {s.link for s in stack if s.kind == "position" and s.link})
    for link in links:
        if np.linalg.svd(config.point_jacobian(link), compute_uv=False)[-1] < margin * reach:
            return False
    J = np.vstack([t.jacobian(config) for s, t in zip(stack, tasks, strict=True)
                   if s.kind != "posture"])  # fmt: skip
    if J.shape[0] > arm.n:
        return True  # more rows than joints: no full row rank to keep (targets stay consistent)
    return bool(np.linalg.svd(J, compute_uv=False)[-1] >= margin * reach)


def _draw_regular(draw, arm, stack, tasks, margin, what: str, cid: str) -> tuple[np.ndarray, int]:
    """``draw()`` until :func:`_regular`; returns the configuration and the number of redraws."""
    for attempt in range(MAX_DRAWS):
        q = draw()
        if _regular(arm, stack, tasks, q, margin):
            return q, attempt
    raise ScenarioError(
        f"case {cid}: no {what} at least singular_margin={margin:g} from singularities in "
        f"{MAX_DRAWS} draws; lower [random.robot].singular_margin"
    )


def generate_case(
    settings: RandomSettings, seed: int, index: int, dt: float, horizon: float, tolerance: float
) -> Case:
    """Case ``index`` of the suite of ``seed``: a pure function of its arguments.

    The draws, in this order from :func:`case_rng`: number of links and lengths; the stack
    (levels, kinds, point links, posture); reachable or conflicting; symmetric or asymmetric
    limits; ``q0``; target configuration(s); gains; limits.
    """
    s = settings
    cid = case_id(index)
    rng = case_rng(seed, index)
    n = int(rng.integers(s.links[0], s.links[1] + 1))
    arm = PlanarArm(rng.uniform(*s.link_length, size=n))
    levels = int(rng.integers(s.levels[0], s.levels[1] + 1))
    picks = rng.choice(len(s.pool), size=levels, replace=False)
    if not s.shuffle:
        picks = np.sort(picks)
    entries = [s.pool[int(j)].split(":") for j in picks]
    # a point at link n-1 (n-2) is tied to the end effector's pose (position): keep the stack of
    # generically full row rank by drawing the link in 2..n-1-c, c = end-effector tasks drawn
    top = n - 1 - sum(link == "end" for _, link in entries)
    stack = [_Slot(kind, n if link == "end" else int(rng.integers(2, top + 1)), link == "end")
             for kind, link in entries]  # fmt: skip
    if rng.random() < s.posture:
        stack.append(_Slot("posture", None, False))
    conflicting = bool(rng.random() < s.conflicting)
    asymmetric = bool(rng.random() < s.asymmetric)
    tasks = [slot.task(arm, tolerance) for slot in stack]

    q0, redraws = _draw_regular(lambda: rng.uniform(*s.q0, size=n), arm, stack, tasks,
                                s.singular_margin, "initial configuration", cid)  # fmt: skip
    d = s.displacement
    draw_target = lambda: q0 + rng.uniform(-d, d, size=n)  # noqa: E731
    configs = []
    for _ in range(len(stack) if conflicting else 1):
        q_star, extra = _draw_regular(draw_target, arm, stack, tasks, s.singular_margin,
                                      "target configuration", cid)  # fmt: skip
        configs.append(q_star)
        redraws += extra
    gains = np.exp(rng.uniform(np.log(s.gain[0]), np.log(s.gain[1]), size=len(stack)))
    upper = rng.uniform(*s.magnitude, size=n)
    lower = -(rng.uniform(*s.magnitude, size=n) if asymmetric else upper)
    upper, lower = upper * s.velocity_scale, lower * s.velocity_scale  # after every draw

    names: dict[str, int] = {}
    for k, (slot, task) in enumerate(zip(stack, tasks, strict=True)):
        q_star = configs[k if conflicting else 0]
        names[slot.name] = names.get(slot.name, 0) + 1
        if names[slot.name] > 1:
            task.name = f"{slot.name}_{names[slot.name]}"
        task.gain = float(gains[k])
        task.set_target(task.value(arm.configuration(q_star)), None)
    params: dict[str, object] = {
        "index": index,
        "seed": seed,
        "targets": "conflicting" if conflicting else "reachable",
        "limits": "asymmetric" if asymmetric else "symmetric",
        "stack": [slot.name for slot in stack],
        "target_configurations": [q.tolist() for q in configs],
        "redraws": redraws,
    }
    return Case(id=cid, robot=arm, q0=q0, tasks=tasks, lower=lower, upper=upper, dt=dt,
                horizon=horizon, params=params)  # fmt: skip


def build_random_cases(
    section: Section,
    dt: float,
    horizon: float,
    tolerance: float,
    cases: int | None = None,
    seed: int | None = None,
) -> tuple[CaseSet, int, dict[str, object]]:
    """Validate a ``[random]`` section and generate its cases.

    Parameters
    ----------
    section
        The ``[random]`` table.
    dt, horizon, tolerance
        From ``[simulation]``.
    cases, seed
        Overrides of the file's ``count`` and ``seed`` (``--cases``, ``--seed``).

    Returns
    -------
    cases, seed, extra
        The cases ``r0000 .. r{count-1}`` (generated when read), the seed used, and the
        settings for the manifest.
    """
    settings, count, file_seed = parse_random_section(section)
    count, seed = overrides(section, count, file_seed, cases, seed)
    ids = SuiteIds(count, case_id)
    suite = CaseSet(ids, lambda i: generate_case(settings, seed, i, dt, horizon, tolerance))
    return suite, seed, {"count": count, "random": settings.summary()}
