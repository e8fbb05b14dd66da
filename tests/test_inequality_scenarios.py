"""Inequality tasks from TOML: a file with every kind loads and runs, a bad entry's error names
its key (task_section.py's _BLAMABLE), and the committed inequality scenarios load."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT

from hqp_compare import get_strategy
from hqp_compare.metrics.inequality_metrics import inequality_rows
from hqp_compare.scenario import ScenarioError, load_scenario
from hqp_compare.simulation import simulate
from hqp_compare.tasks.inequality import InequalityTask

SOLE = "[[0.1, 0.065, 0.0], [0.1, -0.065, 0.0], [-0.11, 0.065, 0.0], [-0.11, -0.065, 0.0]]"
#: One entry per inequality kind of a URDF robot (TALOS), two obstacles (sphere and capsule).
ENTRIES = {
    "frame_bounds": 'frame = "gripper_right_base_link"\naxes = "xz"\nlower = [-inf, 0.3]\n'
                    "upper = [1.5, inf]",
    "frame_plane": 'frame = "gripper_left_base_link"\npoint = [0.0, 0.0, 0.2]\n'
                   "normal = [0.0, 0.0, 1.0]\nmargin = 0.01",
    "obstacle": 'frames = ["arm_right_4_link", "gripper_right_base_link"]\nlink_radius = 0.05\n'
                "obstacle = { centre = [0.6, -0.3, 0.9], radius = 0.1 }\nmargin = 0.01",
    "com_support": f'feet = [{{ frame = "left_sole_link", points = {SOLE} }}, '
                   f'{{ frame = "right_sole_link", points = {SOLE} }}]\nmargin = 0.02',
    "joint_range": 'joints = ["arm_left_4_joint", "arm_right_4_joint"]\nlower = [-1.5, -1.5]\n'
                   "upper = [0.0, 0.0]",
}
CAPSULE = ('frames = ["arm_left_4_link", "gripper_left_base_link"]\nlink_radius = 0.05\n'
           "obstacle = { start = [0.6, 0.5, 0.6], end = [0.6, 0.5, 1.2], radius = 0.05 }")


def talos_file(tmp_path: Path, entries: dict[str, str], extra: str = "") -> Path:
    """A TALOS scenario of 0.03 s: one level of ``entries`` (kind -> body), a hand pose, then
    posture."""
    tasks = "".join(f'[[tasks]]\nkind = "{kind.split(":")[0]}"\nname = "{kind}"\n{body}\n'
                    f"gain = 5.0\npriority = 1\n\n" for kind, body in entries.items())
    path = tmp_path / "every.toml"
    path.write_text(f'''[scenario]
name = "every-inequality"
[simulation]
dt = 0.01
horizon = 0.03
[robot]
model = "talos"
q0 = "half_sitting"
[limits]
velocity_scale = 0.5
{tasks}{extra}
[[tasks]]
kind = "frame_position"
name = "hand"
frame = "gripper_right_base_link"
offset = [0.2, 0.0, 0.1]
gain = 5.0
priority = 2

[[tasks]]
kind = "posture"
name = "posture"
gain = 1.0
priority = 3

[[strategies]]
name = "hqp"
''')
    return path


def test_a_file_with_every_inequality_kind_loads_and_runs(tmp_path):
    path = talos_file(tmp_path, {**ENTRIES, "obstacle:capsule": CAPSULE})
    case = load_scenario(path).cases[0]
    kinds = {t.name: t.kind for t in case.tasks if isinstance(t, InequalityTask)}
    assert kinds == {"frame_bounds": "frame_bounds", "frame_plane": "frame_plane",
                     "obstacle": "obstacle", "obstacle:capsule": "obstacle",
                     "com_support": "com_support", "joint_range": "joint_range"}  # fmt: skip
    by = {t.name: t for t in case.tasks}
    np.testing.assert_array_equal(by["frame_bounds"].lower, [-np.inf, 0.3])
    np.testing.assert_array_equal(by["frame_bounds"].upper, [1.5, np.inf])
    np.testing.assert_allclose(by["frame_plane"].lower, [0.2 + 0.01])  # n'point + margin
    assert by["com_support"].dim >= 4  # one row per edge of the soles' hull
    assert case.priorities[: len(kinds)] == [1] * len(kinds)
    trace = simulate(case, get_strategy("hqp"), "hqp")
    rows = inequality_rows(case, trace)
    assert set(rows) == set(kinds) and all(r["violation_time"] == 0.0 for r in rows.values())


@pytest.mark.parametrize("kind, old, new, key", [
    ("obstacle", "link_radius = 0.05", 'link_radius = "thick"', "link_radius"),
    ("obstacle", "obstacle = { centre = [0.6, -0.3, 0.9], radius = 0.1 }",
     "obstacle = { radius = 0.1 }", "obstacle"),
    ("obstacle", 'frames = ["arm_right_4_link", "gripper_right_base_link"]', "frames = []",
     "frames"),
    ("com_support", "margin = 0.02", "margin = 0.5", "margin"),
    ("com_support", "feet = [", 'feet = ["left_sole_link", ', "feet"),
    ("frame_plane", "normal = [0.0, 0.0, 1.0]", "normal = [0.0, 0.0, 0.0]", "normal"),
    ("frame_plane", "point = [0.0, 0.0, 0.2]", "point = [0.0, 0.2]", "point"),
    ("frame_bounds", "lower = [-inf, 0.3]", "lower = [2.0, 0.3]", "lower"),
    ("joint_range", "lower = [-1.5, -1.5]", "lower = [-9.0, -1.5]", "lower"),
])  # fmt: skip
def test_a_bad_entry_names_its_key(tmp_path, kind, old, new, key):
    # the task is named after its kind ("obstacle", "margin"...): the name names no key
    body = ENTRIES[kind]
    assert old in body
    path = talos_file(tmp_path, {kind: body.replace(old, new)})
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert f"[[tasks]][1].{key}:" in message and "\n" not in message


@pytest.mark.parametrize("name", ["paper-obstacle", "panda-obstacles", "talos-support"])
def test_the_committed_inequality_scenarios_load(name):
    scenario = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    case = scenario.cases[0]
    above = [p for t, p in zip(case.tasks, case.priorities, strict=True) if t.inequality]
    assert above and max(above) < max(case.priorities)  # an inequality above the reach
