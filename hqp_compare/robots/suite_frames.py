"""The frames a random robot suite puts its tasks on, derived from the kinematic model.

Definitions (``model`` a ``pinocchio.Model``, the free-flyer root never counts as a joint):

- a *chain* ends at a leaf joint (no child joint): its joints are the leaf's supports from the
  root; its length ``n`` is their number;
- a chain's *end frame*: the SRDF's ``<end_effector parent_link=...>`` frame attached to one of
  its joints when the SRDF names one, else the body frame on its leaf joint farthest from the
  joint's origin (``|p|`` of the frame's placement in the joint frame; ties: the last in model
  order, the child): the tool point past a flange (ur5 ``tool0`` 0.082 m, tied with
  ``ee_link`` and later), not a joint's own link at 0 m;
- a fixed base (an arm): the *hand* is the end frame of the longest chain (the first on ties);
  the *second* frame is the body frame of joint ``ceil(n / 2) + 1`` of the hand's chain (``n``
  its joints): past the elbow, so its origin moves in 3-D (panda ``panda_link5``, ur5
  ``wrist_1_link``); the joints off the hand's chain are *locked* (panda's fingers);
  a chain of fewer than 4 joints has no frame past the elbow that is not on the hand's joint
  (``second`` is ``None``);
- a free flyer (a humanoid): chains ending on the same frame count once; the *feet* are the
  end frames of the two chains ending lowest (world ``z`` at the reference posture); the first
  hand ends the longest other chain, the second hand the chain, of the rest, sharing the fewest
  joints with the first (then the longest): the other arm, not a finger of the same hand (talos
  ``gripper_*``, romeo); each pair in model order; nothing is locked. A quadruped's other two
  feet become its "hands": give ``frames`` for another choice.

Targets come from the forward kinematics of drawn configurations, so the reach of every task
is the model's own: no per-robot reach is chosen.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import RobotError
from .pinocchio_robot import PinocchioRobot


@dataclass(frozen=True)
class SuiteFrames:
    """The frames of a robot's random stack: ``hands`` (an arm has one), the ``second`` frame
    of an arm (``None`` for a humanoid: its other hand), the ``feet`` of a humanoid."""

    hands: tuple[str, ...]
    second: str | None = None
    feet: tuple[str, ...] = ()


def srdf_end_effectors(srdf_text: str | None) -> tuple[str, ...]:
    """The ``parent_link`` of each ``<end_effector>`` of an SRDF, in file order."""
    if not srdf_text:
        return ()
    tags = re.findall(r"<end_effector\b[^>]*>", srdf_text)
    return tuple(m.group(1) for t in tags if (m := re.search(r'parent_link="([^"]+)"', t)))


def _is_body(frame: pin.Frame) -> bool:
    return frame.type == pin.FrameType.BODY


def _chains(model: pin.Model) -> list[list[int]]:
    """Per leaf joint, in model order: its supporting joints (root first, no free flyer)."""
    parents = {int(model.parents[j]) for j in range(1, model.njoints)}
    return [[int(k) for k in model.supports[j]
             if k and model.joints[k].shortname() != "JointModelFreeFlyer"]
            for j in range(1, model.njoints) if j not in parents]  # fmt: skip


def _end_frame(model: pin.Model, chain: list[int], named: Sequence[str]) -> int:
    """The end frame's index of ``chain`` (see the module's definitions)."""
    for name in named:
        if model.existFrame(name):
            fid = model.getFrameId(name)
            if int(model.frames[fid].parentJoint) in chain:
                return fid
    bodies = [i for i, f in enumerate(model.frames) if f.parentJoint == chain[-1] and _is_body(f)]
    if not bodies:
        raise RobotError(f"joint {model.names[chain[-1]]!r} carries no link: give `frames`")
    return max(bodies, key=lambda i: (round(float(np.linalg.norm(
        model.frames[i].placement.translation)), 9), i))  # fmt: skip


def derive_frames(robot: PinocchioRobot, end_effectors: Sequence[str] = ()
                  ) -> tuple[SuiteFrames, tuple[str, ...]]:  # fmt: skip
    """The frames of ``robot``'s random stack and the joints to lock (an arm's joints off its
    hand's chain), from the model and the SRDF's ``end_effectors`` (module docstring)."""
    model = robot.model
    chains = [c for c in _chains(model) if c]
    if not chains:
        raise RobotError(f"robot {robot.name!r} has no joint chain to put a hand task on")
    ends = [_end_frame(model, c, end_effectors) for c in chains]
    name = lambda i: str(model.frames[i].name)  # noqa: E731
    if not robot.free_flyer:
        k = max(range(len(chains)), key=lambda c: (len(chains[c]), -c))
        hand = ends[k]
        chain = [int(j) for j in model.supports[model.frames[hand].parentJoint] if j]
        second = None
        if len(chain) >= 4:
            joint = chain[math.ceil(len(chain) / 2)]  # joint ceil(n/2) + 1, counted from 1
            second = next((name(i) for i, f in enumerate(model.frames)
                           if f.parentJoint == joint and _is_body(f)), None)  # fmt: skip
        locked = tuple(str(model.names[j]) for j in range(1, model.njoints)
                       if j not in chain and model.joints[j].nv)  # fmt: skip
        return SuiteFrames((name(hand),), second), locked
    unique = [c for c in range(len(chains)) if ends[c] not in ends[:c]]
    if len(unique) < 4:
        raise RobotError(f"robot {robot.name!r}: a free-flyer model needs two feet and two hands "
                         f"(four chains from the base), it has {len(unique)}: give `frames = "
                         "{ hands = [...], feet = [...] }` or `free_flyer = false`")  # fmt: skip
    data = model.createData()
    pin.framesForwardKinematics(model, data, robot.reference())
    feet = sorted(sorted(unique, key=lambda c: (data.oMf[ends[c]].translation[2], c))[:2])
    rest = [c for c in unique if c not in feet]
    first = min(rest, key=lambda c: (-len(chains[c]), c))
    other = min((c for c in rest if c != first),
                key=lambda c: (len(set(chains[c]) & set(chains[first])), -len(chains[c]), c))
    hands = sorted((first, other))
    return SuiteFrames(tuple(name(ends[c]) for c in hands),
                       feet=tuple(name(ends[c]) for c in feet)), ()  # fmt: skip
