"""The warnings of :mod:`hqp_compare.simulation.diagnostics`, with expectations computed
independently (ranks by numpy on pinocchio's Jacobians, limits from the model, reach from
forward kinematics), and their way into ``report.md`` and the CLI's output."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tomllib
from conftest import PAPER, ROOT

from hqp_compare.cli import main
from hqp_compare.kernels.backend import use_backend
from hqp_compare.robots import PlanarArm
from hqp_compare.scenario import load_scenario
from hqp_compare.simulation.diagnostics import case_warnings, direction_warnings, folder_warnings

pin = pytest.importorskip("pinocchio")

HEAD = """
[scenario]
name = "diagnostics"

[simulation]
dt = 0.01
horizon = {horizon}
tolerance = 1e-3
"""
CLIP = '\n[[strategies]]\nname = "clip"\n'


def scenario(tmp_path: Path, body: str, horizon: float = 0.1) -> Path:
    path = tmp_path / "case.toml"
    path.write_text(HEAD.format(horizon=horizon) + body + CLIP)
    return path


def case_of(tmp_path: Path, body: str):
    return load_scenario(scenario(tmp_path, body)).cases[0]


def planar(target: list[float]) -> str:
    """Three links of 1 m reaching for ``target`` [m]."""
    return f"""
[robot]
link_lengths = [1.0, 1.0, 1.0]
q0 = [0.3, 0.4, 0.5]

[limits]
lower = -2.0
upper = 2.0

[[tasks]]
name = "tip"
kind = "position"
target = {target}
gain = 10.0
"""


def ur5(tasks: str, q0: str = "[0.1, -1.2, 1.4, -0.8, 1.3, 0.2]", limits: str = "") -> str:
    return f'[robot]\nmodel = "ur5"\nq0 = {q0}\n\n[limits]\nvelocity_scale = 0.5\n{limits}\n{tasks}'


POSE = """
[[tasks]]
kind = "{kind}"
name = "tool"
frame = "tool0"
offset = {offset}
gain = 5.0
"""
POSTURE = '\n[[tasks]]\nkind = "posture"\nname = "posture"\ngain = 1.0\n'


def frame_jacobian(robot, q: np.ndarray, frame: str) -> np.ndarray:
    model = robot.model
    data = model.createData()
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    return pin.getFrameJacobian(model, data, model.getFrameId(frame), pin.LOCAL_WORLD_ALIGNED)


def null_space_warned(warnings: list[str]) -> bool:
    return any("no null space" in w for w in warnings)


@pytest.mark.parametrize("kind, offset, rows", [
    ("frame_pose", "{ position = [0.05, 0.0, 0.0], rpy = [0.0, 0.0, 0.1] }", slice(0, 6)),
    ("frame_position", "[0.05, 0.0, 0.0]", slice(0, 3)),
])  # fmt: skip
def test_a_level_of_full_rank_above_others_warns_about_the_null_space(tmp_path, kind, offset,
                                                                       rows):  # fmt: skip
    case = case_of(tmp_path, ur5(POSE.format(kind=kind, offset=offset) + POSTURE))
    rank = np.linalg.matrix_rank(frame_jacobian(case.robot, case.q0, "tool0")[rows])
    warnings = case_warnings(case)
    assert null_space_warned(warnings) == (rank == case.robot.nv)
    if rank == case.robot.nv:
        assert any("priority 1" in w and "'tool'" in w and f"rank {rank}" in w for w in warnings)


def test_the_last_level_needs_no_null_space(tmp_path):
    pose = POSE.format(kind="frame_pose", offset="{ rpy = [0.0, 0.0, 0.1] }")
    case = case_of(tmp_path, ur5(pose))
    assert not null_space_warned(case_warnings(case))


def test_planar_rows_as_many_as_joints_above_a_lower_task(tmp_path):
    body = planar([1.5, 1.5]) + ('\n[[tasks]]\nname = "angle"\nkind = "orientation"\n'
                                 'target = 0.5\ngain = 5.0\n')  # fmt: skip
    q0 = np.array([0.3, 0.4, 0.5])
    phi = np.cumsum(q0)
    # d p_3 / d q_j = sum_{i >= j} l_i [-sin phi_i, cos phi_i]; d angle / d q = [1, 1, 1]
    J = np.array([[-np.sin(phi[j:]).sum() for j in range(3)],
                  [np.cos(phi[j:]).sum() for j in range(3)], [1.0, 1.0, 1.0]])  # fmt: skip
    assert np.linalg.matrix_rank(J) == 3
    alone = case_warnings(case_of(tmp_path, body))
    assert not null_space_warned(alone)  # nothing below the orientation
    below = body + ('\n[[tasks]]\nname = "elbow"\nkind = "position"\nlink = 1\n'
                    'target = [0.5, 0.5]\ngain = 1.0\n')  # fmt: skip
    with_lower = case_warnings(case_of(tmp_path, below))
    assert any("priority 2 ('angle')" in w and "1 task(s)" in w for w in with_lower)


def on_limit_joints(robot, q: np.ndarray, tol: float = 1e-6) -> set[str]:
    """Joints of 1 coordinate whose ``q`` is within ``tol`` of the model's limits."""
    model = robot.model
    names = set()
    for j in range(1, model.njoints):
        joint = model.joints[j]
        if joint.nq != 1:
            continue
        i = joint.idx_q
        lo, hi = model.lowerPositionLimit[i], model.upperPositionLimit[i]
        if abs(lo) < 1e20 and abs(hi) < 1e20 and (q[i] - lo <= tol or hi - q[i] <= tol):
            names.add(model.names[j])
    return names


def test_q0_on_a_position_limit_warns_and_names_the_joint(tmp_path):
    body = """
[robot]
model = "z1"
q0 = "home"

[limits]
position = true
""" + POSTURE
    case = case_of(tmp_path, body)
    expected = on_limit_joints(case.robot, case.q0)
    assert expected  # the z1's home posture touches its limits
    warnings = [w for w in case_warnings(case) if "position limit" in w]
    named = {re.search(r"joint (\S+) on", w).group(1) for w in warnings}
    assert named == expected
    assert all("step box" in w for w in warnings)


def test_q0_near_but_inside_the_limits_does_not_warn(tmp_path):
    q0 = "[0.0, 1e-3, -1e-3, 0.0, 0.0, 0.0, -0.5]"  # home, 1 mrad inside joint2's and joint3's
    case = case_of(tmp_path, f'[robot]\nmodel = "z1"\nq0 = {q0}\n\n[limits]\nposition = true\n'
                   + POSTURE)  # fmt: skip
    assert on_limit_joints(case.robot, case.q0) == set()
    assert not [w for w in case_warnings(case) if "position limit" in w]


@pytest.mark.parametrize("target", [[2.0, 2.5], [1.5, 2.0], [0.0, 2.999], [0.0, 3.001]])
def test_planar_targets_beyond_the_sum_of_link_lengths_are_out_of_reach(tmp_path, target):
    warnings = case_warnings(case_of(tmp_path, planar(target)))
    assert any("out of reach" in w for w in warnings) == (np.hypot(*target) > 1.0 + 1.0 + 1.0)


def chain_length(robot, q: np.ndarray, frame: str) -> tuple[np.ndarray, float]:
    """The root joint's origin and the sum of the joint-to-joint distances to ``frame`` at
    ``q``, by forward kinematics."""
    model, data = robot.model, robot.model.createData()
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    fid = model.getFrameId(frame)
    chain, j = [], model.frames[fid].parentJoint
    while j > 0:
        chain.insert(0, j)
        j = model.parents[j]
    points = [data.oMi[j].translation for j in chain] + [data.oMf[fid].translation]
    return points[0], sum(np.linalg.norm(b - a) for a, b in zip(points, points[1:], strict=False))


@pytest.mark.parametrize("target", [[0.3, 0.2, 0.4], [0.9, 0.0, 0.3], [1.5, 0.3, 0.5],
                                    [0.2, -0.6, 1.5]])
def test_urdf_targets_farther_than_the_chain_is_long_are_out_of_reach(tmp_path, target):
    task = (f'\n[[tasks]]\nkind = "frame_position"\nname = "tool"\nframe = "tool0"\n'
            f'target = {target}\ngain = 5.0\n')  # fmt: skip
    case = case_of(tmp_path, ur5(task))
    root, length = chain_length(case.robot, case.q0, "tool0")
    far = np.linalg.norm(np.array(target) - root) > length
    assert any("out of reach" in w for w in case_warnings(case)) == far


def test_the_paper_case_gives_no_warning():
    assert case_warnings(load_scenario(PAPER).cases[0]) == []


def test_the_checks_import_no_numba_and_see_the_compiled_kinematics_bits():
    """The main process checks the cases with the kernels' Python source: it never imports
    numba (a subprocess), and the planar kinematics it uses are the compiled ones to the bit."""
    code = ("import sys; from hqp_compare.scenario import load_scenario; "
            "from hqp_compare.scenario.loader import scenario_summary; "
            f"scenario_summary(load_scenario({str(PAPER)!r})); "
            "print('numba' in sys.modules)")  # fmt: skip
    pytest.importorskip("numba")
    env = {**os.environ, "HQP_COMPARE_BACKEND": "numba"}  # the default a user has
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True, env=env)  # fmt: skip
    assert done.stdout.strip() == "False"
    arm = PlanarArm(np.array([1.0, 0.7, 0.5, 0.9, 0.3, 0.4]))
    for q in np.random.default_rng(3).uniform(-10.0, 10.0, (200, 6)):
        with use_backend("numba"):
            compiled = arm.configuration(q)
        with use_backend("numpy"):
            source = arm.configuration(q)
        for link in range(1, 7):
            assert np.array_equal(compiled.point(link), source.point(link))
            assert np.array_equal(compiled.point_jacobian(link), source.point_jacobian(link))


def test_an_undefined_direction_error_of_an_active_task_warns():
    rows = [  # strategy, task, converged, convergence time, direction error
        ("alpha", "a", False, np.nan, np.nan), ("alpha", "b", True, 0.0, np.nan),
        ("sns", "a", True, 0.2, np.nan), ("hqp", "a", False, np.nan, 0.1),
        ("clip", "a", False, np.nan, np.nan),
    ]  # fmt: skip
    tasks = pd.DataFrame(rows, columns=["strategy", "task", "converged", "convergence_time",
                                        "direction_error"]).assign(case="c1", priority=1)
    runs = pd.DataFrame({"case": "c1", "strategy": ["alpha", "sns", "hqp", "clip"],
                         "status": ["ok", "ok", "ok", "failed"]})  # fmt: skip
    warnings = direction_warnings(tasks, runs)
    assert [w.split(":")[0] for w in warnings] == ["alpha", "sns"]  # clip's failure is said
    assert "'a'" in warnings[0] and "1/1" in warnings[0]


def test_a_suite_names_the_case_of_each_warning_and_caps_the_list():
    specs = [{"id": f"r{k:04d}", "warnings": [f"w{k}"]} for k in range(12)]
    manifest = {"scenario": {"cases": 12}}
    tasks = pd.DataFrame(columns=["case", "strategy", "task", "converged", "convergence_time",
                                  "direction_error"])  # fmt: skip
    runs = pd.DataFrame(columns=["case", "strategy", "status"])
    found = folder_warnings(manifest, specs, tasks, runs, limit=10)
    assert found[0] == "case r0000: w0" and len(found) == 11 and "2 more" in found[-1]


def test_warnings_reach_the_cli_and_report_md_and_survive_resume_and_report(tmp_path, capsys):
    path = scenario(tmp_path, planar([3.0, 2.5]), horizon=0.02)
    out = tmp_path / "out"
    args = ["run", str(path), "--out", str(out), "--jobs", "1", "--no-progress", "--no-traces"]
    assert main(args) == 0
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if "out of reach" in line]
    assert len(lines) == 1 and lines[0].startswith("hqp-compare run: warning: task 'tip'")
    assert "3.905 m" in lines[0] and " 3 m" in lines[0]  # |(3, 2.5)| and 1 + 1 + 1
    message = lines[0].removeprefix("hqp-compare run: warning: ")
    assert f"- **warning**: {message}" in (out / "report.md").read_text()
    assert main(args) == 0  # a resume: nothing recomputed, the same warning
    assert lines == [line for line in capsys.readouterr().err.splitlines() if "reach" in line]
    (out / "report.md").unlink()
    assert main(["report", str(out)]) == 0
    assert f"- **warning**: {message}" in (out / "report.md").read_text()


def test_a_reachable_planar_run_prints_no_warning(tmp_path, capsys):
    path = scenario(tmp_path, planar([1.5, 1.5]), horizon=0.02)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--jobs", "1", "--no-progress",
                 "--no-traces"]) == 0  # fmt: skip
    assert "warning" not in capsys.readouterr().err
    assert "**warning**" not in (out / "report.md").read_text()


def toml_blocks(path: Path) -> list[str]:
    return re.findall(r"```toml\n(.*?)```", path.read_text(), flags=re.S)


@pytest.mark.parametrize("index", range(len(toml_blocks(ROOT / "docs" / "robots.md"))))
def test_every_toml_example_of_robots_md_parses(tmp_path, index):
    """Every block is valid TOML; a whole scenario (one with strategies) also loads."""
    block = toml_blocks(ROOT / "docs" / "robots.md")[index]
    data = tomllib.loads(block)
    if "strategies" not in data:  # a fragment of a section, shown on its own
        return
    path = tmp_path / "example.toml"
    path.write_text(block)
    loaded = load_scenario(path)
    assert loaded.cases[0].tasks
