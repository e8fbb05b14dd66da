"""Pinocchio's frame placements as one array: ``data.oMf`` is a vector of placements allocated
once with its ``Data``, each ``R`` (3 x 3, by columns) then ``p`` (3), so one strided view spans
them all, for :meth:`hqp_compare.robots.PinocchioRobot.placement_table` (the simulator's
compiled step reads it). The layout is checked on every frame's address and read back against
the placements before the view is handed out; any other layout gives None.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

#: Bytes of a double, and doubles per placement in ``data.oMf`` (``R`` then ``p``).
_DOUBLE, _ROW = 8, 12


def placement_table(model: pin.Model, data: pin.Data) -> np.ndarray | None:
    """Every frame's world placement ``data.oMf[f]`` of ``data`` (of ``model``) as one
    read-only view, ``(nframes, 12)``: ``R`` by columns then ``p`` per row; None when the
    model has mimic joints or the placements do not sit at one stride in that layout."""
    mimic = getattr(model, "mimic_joint_supports", None)
    if mimic is not None and any(mimic[j][-1] == j for j in range(1, model.njoints)):
        return None
    first = data.oMf[0].rotation
    start = first.__array_interface__["data"][0]
    stride = _ROW * _DOUBLE
    for f in range(len(data.oMf)):
        M = data.oMf[f]
        if (M.rotation.strides != (_DOUBLE, 3 * _DOUBLE)  # column-major 3 x 3
                or M.rotation.__array_interface__["data"][0] != start + f * stride
                or M.translation.__array_interface__["data"][0] != start + f * stride
                + 9 * _DOUBLE):  # fmt: skip
            return None
    table = np.lib.stride_tricks.as_strided(first, shape=(len(data.oMf), _ROW),
                                            strides=(stride, _DOUBLE))  # fmt: skip
    table.flags.writeable = False
    for f in range(len(data.oMf)):  # the layout read back against the placements themselves
        M = data.oMf[f]
        if not (np.array_equal(table[f, :9], M.rotation.ravel(order="F"))
                and np.array_equal(table[f, 9:], M.translation)):  # fmt: skip
            return None
    return table
