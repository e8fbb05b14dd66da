"""The depth of a URDF's kinematic tree, checked before pinocchio parses it.

pinocchio's URDF parser recurses once per joint of a chain and overflows the C stack, killing
the process with a segfault, beyond a depth set by the stack size: between 3,750 and 3,781
joints with Linux's default 8 MB stack, between 800 and 1,500 with a 2 MB one (measured with
pinocchio 4.1 on chains of revolute joints; a tree of 20,000 links of small depth parses). A deeper
URDF is refused with one line, long before that.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

from ..errors import RobotError

#: The deepest chain of joints a URDF may have (real robots have tens).
MAX_DEPTH = 500


def chain_depth(urdf_text: str) -> int | None:
    """The number of joints on the longest path from the root link; None if the text is no
    XML pinocchio could read (its parser names the problem) or the joints form a cycle."""
    try:
        root = ET.fromstring(urdf_text)
    except (ET.ParseError, ValueError):
        return None
    parent: dict[str, str] = {}
    for joint in root.iter("joint"):
        p, c = joint.find("parent"), joint.find("child")
        if p is not None and c is not None:
            parent[c.get("link", "")] = p.get("link", "")
    depth: dict[str, int] = {}
    for link in parent:
        path: list[str] = []
        while link in parent and link not in depth:
            if len(path) > len(parent):
                return None  # a cycle
            path.append(link)
            link = parent[link]
        known = depth.get(link, 0)
        for i, name in enumerate(reversed(path), start=1):
            depth[name] = known + i
    return max(depth.values(), default=0)


def check_depth(urdf_text: str, label: str) -> None:
    """A one-line RobotError for a URDF deeper than :data:`MAX_DEPTH` joints."""
    depth = chain_depth(urdf_text)
    if depth is not None and depth > MAX_DEPTH:
        raise RobotError(f"robot {label}: the URDF has a chain of {depth} joints, more than the "
                         f"{MAX_DEPTH} its parser is safe with (pinocchio crashes beyond about "
                         "3,700): split or shorten it")  # fmt: skip
