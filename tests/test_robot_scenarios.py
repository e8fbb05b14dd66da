"""Robot scenario files end to end: the grammar of [robot], [limits] and [[tasks]] for URDF
robots, per-step boxes from position limits, pose metrics, the robot's report and figure."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import ROOT

from hqp_compare import get_strategy
from hqp_compare.cli import main
from hqp_compare.metrics import run_metrics, task_metrics
from hqp_compare.robots.limits import limit_margins
from hqp_compare.scenario import ScenarioError, load_scenario
from hqp_compare.simulation import simulate

DATA = Path(__file__).parent / "data"

USER_ARM = """\
[scenario]
name = "arm"

[simulation]
dt = 0.01
horizon = {horizon}

[robot]
urdf = "three_link.urdf"
srdf = "three_link.srdf"
q0 = {{ shoulder = 0.2, elbow = 0.3, wrist = 0.02 }}

[limits]
velocity_scale = 0.5
position = true

[[tasks]]
kind = "frame_position"
name = "tool"
frame = "tool"
offset = [0.05, 0.0, -0.05]
gain = 5.0

[[tasks]]
kind = "posture"
name = "posture"
target = "ready"
gain = 1.0

[[strategies]]
name = "alpha"

[[strategies]]
name = "hqp"
"""


def user_arm(tmp_path: Path, horizon: float = 0.5, **replace: str) -> Path:
    """The user-URDF scenario, written beside copies of the shipped URDF and SRDF."""
    for name in ("three_link.urdf", "three_link.srdf"):
        (tmp_path / name).write_text((DATA / name).read_text())
    text = USER_ARM.format(horizon=horizon)
    for old, new in replace.items():
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / "arm.toml"
    path.write_text(text)
    return path


def short(path: Path, tmp_path: Path, horizon: float) -> Path:
    text = path.read_text()
    old = next(line for line in text.splitlines() if line.startswith("horizon"))
    out = tmp_path / path.name
    out.write_text(text.replace(old, f"horizon = {horizon}"))
    return out


def test_an_explicit_box_on_a_urdf_robot_is_reported(tmp_path):
    """``lower``/``upper`` instead of the model's limits: the report lists the box."""
    scenario = user_arm(tmp_path, horizon=0.05, **{
        "velocity_scale = 0.5": "lower = [-1.0, -2.0, -0.25]\nupper = [1.0, 2.0, 0.5]"})
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--out", str(out), "--jobs", "1",
                 "--no-progress"]) == 0  # fmt: skip
    report = (out / "report.md").read_text()
    assert "| coordinate   |   lower |   upper | origin   |" in report
    assert "| wrist        |   -0.25 |     0.5 | scenario |" in report


def test_user_urdf_by_path_q0_table_and_limits_record(tmp_path):
    case = load_scenario(user_arm(tmp_path)).cases[0]
    robot = case.robot
    assert (robot.nq, robot.nv) == (4, 3)  # the continuous elbow has (cos, sin)
    elbow = robot.joint("elbow")
    np.testing.assert_allclose(case.q0[elbow.idx_q : elbow.idx_q + 2], [np.cos(0.3), np.sin(0.3)])
    # velocity limits from the URDF, scaled; the report says where each came from
    np.testing.assert_allclose(case.upper, [1.0, 1.5, 0.25])
    rows = case.limits["velocity"]
    assert [r["origin"] for r in rows] == ["model, scaled x0.5"] * 3
    assert case.limits["position"] and case.step_box is not None
    # the posture target is the SRDF's "ready" posture, the tool target its start + offset
    posture, tool = case.tasks[1], case.tasks[0]
    np.testing.assert_allclose(posture.target, robot.reference("ready"))
    p0 = robot.configuration(case.q0).frame_placement(robot.frame_id("tool"))[1]
    np.testing.assert_allclose(tool.target, p0 + [0.05, 0.0, -0.05])


def test_position_limits_are_kept_by_every_bounded_strategy(tmp_path):
    # the wrist (prismatic, [0, 0.1] m) is driven against its upper limit by the offset
    path = user_arm(tmp_path, horizon=1.0, **{"offset = [0.05, 0.0, -0.05]":
                                              "offset = [0.3, 0.0, 0.0]"})  # fmt: skip
    case = load_scenario(path).cases[0]
    for name in ("alpha", "hqp", "sns", "clip"):
        trace = simulate(case, get_strategy(name), name)
        run = run_metrics(trace)
        assert trace.lower.shape == (case.steps, 3)  # the box changes at every step
        assert np.all(trace.lower <= 0) and np.all(trace.upper >= 0)
        assert run["max_bound_violation"] <= 1e-9, name
        assert run["position_limit_violation"] <= 1e-9, name
        margins = limit_margins(case.robot, trace.q)
        assert run["min_limit_margin"] == pytest.approx(margins.min())
        assert margins.min() < 0.01  # it did go to the limit
    unconstrained = run_metrics(simulate(case, get_strategy("unconstrained")))
    assert unconstrained["position_limit_violation"] > 1e-3  # without the box it goes past


def test_pose_parts_are_reported_and_judged_separately(tmp_path):
    case = load_scenario(short(ROOT / "scenarios" / "panda.toml", tmp_path, 0.4)).cases[0]
    pose = case.tasks[0]
    assert pose.parts["position"][1] == 1e-3 and pose.parts["orientation"][1] == 1e-2
    trace = simulate(case, get_strategy("unconstrained"))
    row = task_metrics(trace)[0]
    parts = trace.part_norms[0]
    assert row["final_position_error"] == pytest.approx(parts["position"][-1])
    assert row["final_orientation_error"] == pytest.approx(parts["orientation"][-1])
    e = trace.error_norm[-1, 0]
    assert e == pytest.approx(np.hypot(parts["position"][-1], parts["orientation"][-1]))
    # met when both parts are within their own tolerances (not the norm of the whole error)
    met = (parts["position"] <= 1e-3) & (parts["orientation"] <= 1e-2)
    first = np.flatnonzero(~met)[-1] + 1
    assert row["converged"] and row["convergence_time"] == pytest.approx(trace.t[first])


def test_talos_feet_share_the_first_level(tmp_path):
    case = load_scenario(short(ROOT / "scenarios" / "talos.toml", tmp_path, 0.05)).cases[0]
    assert case.robot.free_flyer and (case.robot.nq, case.robot.nv) == (39, 38)
    assert case.priorities == [1, 1, 2, 3, 4]
    assert [len(level) for level in case.levels()] == [2, 1, 1, 1]
    assert np.all(np.isinf(case.upper[:6]))  # the free-flyer base is unlimited
    trace = simulate(case, get_strategy("alpha"))
    rows = task_metrics(trace)
    assert [r["priority"] for r in rows] == [1, 1, 2, 3, 4]
    assert rows[0]["final_error"] < 1e-4 and rows[1]["final_error"] < 1e-4  # feet held


def test_robot_run_writes_report_with_limits_and_stick_figure(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", str(user_arm(tmp_path, horizon=0.2)), "--out", str(out), "--jobs", "1",
                 "--no-progress"]) == 0  # fmt: skip
    manifest = json.loads((out / "manifest.json").read_text())
    robot = manifest["scenario"]["case"]["robot"]
    assert robot["nq"] == 4 and len(robot["urdf_sha256"]) == 64 and robot["pinocchio"]
    assert robot["joint_names"] == ["shoulder", "elbow", "wrist"]
    report = (out / "report.md").read_text()
    assert "## Velocity limits used (scale x0.5" in report and "| wrist" in report
    assert (out / "figures" / "robot.png").stat().st_size > 5000
    assert "![robot](figures/robot.png)" in report
    traces = pd.read_parquet(out / "traces.parquet")
    assert {"qdot[wrist]", "qdot_min[wrist]", "qdot_max[shoulder]"} <= set(traces.columns)
    assert len([c for c in traces if c.startswith("q[")]) == 4
    assert len([c for c in traces if c.startswith("qdot[")]) == 3
    assert main(["report", str(out)]) == 0  # the report verb rebuilds the robot from its spec


@pytest.mark.parametrize(
    "old, new, message",
    [
        ('urdf = "three_link.urdf"', 'urdf = "missing.urdf"', r"\[robot\]\.urdf: no such file"),
        ('urdf = "three_link.urdf"', 'model = "nosuchrobot"\nurdf = "x"', "not both"),
        ("shoulder = 0.2,", "shoulda = 0.2,", r"\[robot\]\.q0: .*no joint 'shoulda'"),
        ('frame = "tool"', 'frame = "toool"', r"\[\[tasks\]\]\[1\]\..*no frame 'toool'"),
        ("velocity_scale = 0.5", "velocity = { elbo = 1.0 }", r"\[limits\]\.velocity: .*'elbo'"),
        ("velocity_scale = 0.5", "velocity_scale = -1.0", r"\[limits\]\.velocity_scale: must"),
        ("position = true", "position = 1", r"\[limits\]\.position: must be true or false"),
        ('target = "ready"', 'target = "unready"', r"\[\[tasks\]\]\[2\]\.target: .*'unready'"),
        ('kind = "frame_position"', 'kind = "position"', r"\[\[tasks\]\]\[1\]\.kind: must be one"),
        ('offset = [0.05, 0.0, -0.05]', 'offset = [0.05, 0.0]', r"\[\[tasks\]\]\[1\]\..*offset"),
        ('name = "tool"', 'name = "tool"\npriority = 1', "give every task a `priority`"),
    ],
)  # fmt: skip
def test_bad_robot_scenarios_are_named_errors(tmp_path, old, new, message):
    path = user_arm(tmp_path, **{old: new})
    with pytest.raises(ScenarioError, match=message):
        load_scenario(path)


def test_unknown_model_is_one_line_through_the_cli(tmp_path, capsys):
    path = user_arm(tmp_path, **{'urdf = "three_link.urdf"\nsrdf = "three_link.srdf"':
                                 'model = "nosuchrobot"'})  # fmt: skip
    assert main(["run", str(path), "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nosuchrobot" in err[0] and "Traceback" not in err[0]
