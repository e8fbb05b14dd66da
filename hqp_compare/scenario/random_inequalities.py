"""Inequality tasks added to the cases of a random robot suite: ``[random.inequalities]``.

With its defaults (none of it is drawn without the section, so the suite's cases stay the
same)::

    [random.inequalities]
    obstacle = 0.0          # share of cases with a sphere on the hand's way to its target
    radius = [0.03, 0.08]   # m, the sphere's radius, uniform
    link_radius = 0.02      # m, the sphere kept around the hand frame's origin
    margin = 0.01           # m, kept between the two
    support = false         # humanoids: the centre of mass inside the feet's support polygon
    sole = [0.2, 0.1]       # m, length (foot x) and width (foot y) of each sole, centred
    support_margin = 0.02   # m, the polygon shrunk by it
    gain = 20.0             # 1/s, the velocity dampers' gain

The draws come from a generator of their own, child ``(index, 1)`` of ``SeedSequence(seed)``,
after the case is drawn: a case with inequalities is the case without them plus its
inequality levels. An obstacle (with probability ``obstacle``) is a sphere centred on the hand
origin's straight path from ``p0`` (at ``q0``) to its target ``p*``, at ``c = p0 + u (p* - p0) +
w``, ``u ~ U(0.35, 0.65)``, ``w`` perpendicular to the path with ``|w| ~ U(0, r / 2)``; its radius
``r ~ U(radius)`` is cut to ``min(|c - p0|, |c - p*|) - link_radius - margin - 0.01`` so that
neither end is inside (no obstacle when that leaves less than ``radius[0] / 2``). It is one
level just above the hand's. The support polygon (humanoids, with ``support``) is the hull of
the soles' corners at ``q0``, one level just below the feet; a case whose ``q0`` has the centre
of mass outside it starts in violation (the rows then ask it back at ``gain`` times the
violation).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..tasks import Task, make_task
from .random_common import flag, share, subsection, value_range
from .section import Section

if TYPE_CHECKING:
    from ..robots.pinocchio_robot import PinocchioRobot

#: Where along the path the obstacle's centre is drawn (share of the way, uniform).
PATH_SHARE = (0.35, 0.65)
#: Room [m] left between the obstacle's clearance and the path's ends.
END_ROOM = 0.01


@dataclass(frozen=True)
class InequalitySettings:
    """Validated ``[random.inequalities]`` (ranges as ``(min, max)``)."""

    obstacle: float = 0.0
    radius: tuple[float, float] = (0.03, 0.08)
    link_radius: float = 0.02
    margin: float = 0.01
    support: bool = False
    sole: tuple[float, float] = (0.2, 0.1)
    support_margin: float = 0.02
    gain: float = 20.0


def parse_inequalities(section: Section) -> InequalitySettings | None:
    """The settings of ``[random.inequalities]``, None without the section."""
    if not section.has("inequalities"):
        return None
    table = subsection(section, "inequalities")
    table.only("obstacle", "radius", "link_radius", "margin", "support", "sole",
               "support_margin", "gain")  # fmt: skip
    d = InequalitySettings()
    sole = table.vector("sole", size=2, default=list(d.sole), positive=True)
    return InequalitySettings(
        obstacle=share(table, "obstacle", d.obstacle),
        radius=value_range(table, "radius", d.radius, positive=True),
        link_radius=table.number("link_radius", default=d.link_radius, nonneg=True),
        margin=table.number("margin", default=d.margin, nonneg=True),
        support=flag(table, "support", d.support),
        sole=(float(sole[0]), float(sole[1])),
        support_margin=table.number("support_margin", default=d.support_margin, nonneg=True),
        gain=table.number("gain", default=d.gain, positive=True),
    )


def inequality_rng(seed: int, index: int) -> np.random.Generator:
    """The generator of case ``index``'s inequalities: child ``(index, 1)`` of the seed."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index, 1)))


def obstacle_on_path(p0: np.ndarray, p1: np.ndarray, s: InequalitySettings,
                     rng: np.random.Generator) -> tuple[np.ndarray, float] | None:  # fmt: skip
    """A sphere ``(centre, radius)`` on the way from ``p0`` to ``p1`` (module docstring), or
    None when the way is too short to hold one."""
    u = float(rng.uniform(*PATH_SHARE))
    r = float(rng.uniform(*s.radius))
    way = p1 - p0
    axis = way / max(float(np.linalg.norm(way)), 1e-12)
    w = rng.normal(size=3)
    w -= (w @ axis) * axis
    w *= rng.uniform(0.0, r / 2) / max(float(np.linalg.norm(w)), 1e-12)
    centre = p0 + u * way + w
    room = float(min(np.linalg.norm(centre - p0), np.linalg.norm(centre - p1)))
    r = min(r, room - s.link_radius - s.margin - END_ROOM)
    return (centre, float(r)) if r >= s.radius[0] / 2 else None


def add_inequalities(robot: PinocchioRobot, tasks: list[Task], priorities: list[int],
                     q0: np.ndarray, hand: str, feet: tuple[str, ...], s: InequalitySettings,
                     rng: np.random.Generator, tolerance: float
                     ) -> tuple[list[Task], list[int], dict[str, object]]:  # fmt: skip
    """The case's tasks and priorities with its inequality levels inserted, and what the case
    record keeps of them (``obstacle``: centre and radius, or None; ``support``: bool)."""
    tasks, priorities = list(tasks), list(priorities)
    record: dict[str, object] = {}
    config = robot.configuration(q0)

    def insert(task: Task, level: int) -> None:  # a new level ``level``, those below shifted
        at = next((i for i, p in enumerate(priorities) if p >= level), len(tasks))
        priorities[:] = [p + 1 if p >= level else p for p in priorities]
        tasks.insert(at, task)
        priorities.insert(at, level)

    if feet and s.support:
        length, width = s.sole
        corners = [[x, y, 0.0] for x in (-length / 2, length / 2) for y in (-width / 2, width / 2)]
        support = make_task(robot, "com_support", name="com_support", gain=s.gain,
                            tolerance=tolerance, margin=s.support_margin,
                            feet=[{"frame": f, "points": corners} for f in feet])  # fmt: skip
        support.set_target_from(config)
        insert(support, 2)  # just below the feet
        record["support"] = True
    if s.obstacle > 0 and rng.random() < s.obstacle:
        k = next(i for i, t in enumerate(tasks) if getattr(t, "frame", None) == hand)
        start = config.frame_placement(robot.frame_id(hand))[1]
        sphere = obstacle_on_path(start, np.asarray(tasks[k].target[:3], dtype=float), s, rng)
        if sphere is not None:
            centre, radius = sphere
            task = make_task(robot, "obstacle", name="obstacle", frames=[hand], gain=s.gain,
                             tolerance=tolerance, link_radius=s.link_radius, margin=s.margin,
                             obstacle={"centre": centre.tolist(), "radius": radius})  # fmt: skip
            insert(task, priorities[k])  # just above the hand
        record["obstacle"] = None if sphere is None else {"centre": sphere[0].tolist(),
                                                          "radius": sphere[1]}  # fmt: skip
    return tasks, priorities, record
