"""The random suite over URDF robots: determinism, valid targets and limits, the stack, errors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("pinocchio")

from hqp_compare.cli import main  # noqa: E402
from hqp_compare.robots import load_robot  # noqa: E402
from hqp_compare.robots.suite_frames import derive_frames  # noqa: E402
from hqp_compare.scenario import ScenarioError, load_scenario  # noqa: E402
from hqp_compare.scenario.random_robots import _Level, _regular  # noqa: E402
from hqp_compare.scenario.suite_models import OVERRIDES, SuiteModel, suite_robot  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "scenarios" / "random-robots.toml"
DATA = Path(__file__).resolve().parent / "data"
#: The models of the committed suite.
MODELS = ("panda", "ur5", "xarm7", "kinova", "talos", "g1")


def frames_of(name: str):
    """The stack frames of catalog model ``name``, as a suite listing ``"name"`` gets them."""
    return suite_robot(SuiteModel(given=json.dumps(name), model=name))[1]
HUMANOIDS = ("talos", "g1")

SUITE = """\
[scenario]
name = "tiny-robots"

[simulation]
dt = 0.005
horizon = {horizon}
tolerance = 1e-3

[random]
count = {count}
seed = 11

[random.robot]
models = {models}
q0 = "{q0}"

[random.tasks]
levels = [1, 3]
gain = [5.0, 50.0]

[random.targets]
displacement = 0.5
conflicting = 0.4

[random.limits]
velocity_scale = [0.2, 0.6]
position = true

[[strategies]]
name = "clip"

[[strategies]]
name = "hqp"
"""


def write(path: Path, count: int = 24, q0: str = "uniform", models=tuple(MODELS),
          horizon: float = 0.05) -> Path:  # fmt: skip
    path.write_text(SUITE.format(count=count, q0=q0, models=json.dumps(list(models)),
                                 horizon=horizon))  # fmt: skip
    return path


@pytest.fixture(scope="module")
def suite(tmp_path_factory):
    return load_scenario(write(tmp_path_factory.mktemp("suite") / "tiny.toml"))


def limited(robot, q):
    """``(q, lower, upper)`` on the position-limited coordinates."""
    i = robot.limited_q_index
    return np.asarray(q)[i], robot.position_lower[i], robot.position_upper[i]


def test_case_i_does_not_depend_on_the_suite_size(tmp_path):
    path = write(tmp_path / "tiny.toml", count=8)
    full = [c.spec() for c in load_scenario(path).cases]
    assert [c.spec() for c in load_scenario(path, cases=3).cases] == full[:3]
    assert load_scenario(path, cases=20).cases[7].spec() == full[7]
    assert load_scenario(path).cases[5].spec() == full[5]  # alone, not after cases 0-4
    assert load_scenario(path, seed=12).cases[0].spec() != full[0]


def test_params_record_the_draws(suite):
    for case in suite.cases:
        p = case.params
        assert p["model"] == case.robot.name and p["model"] in MODELS
        assert p["targets"] in ("reachable", "conflicting")
        assert len(p["stack"]) == len(case.levels())
        assert 0.2 <= p["velocity_scale"] <= 0.6 and p["redraws"] >= 0
        assert case.spec()["params"] == p


def test_recorded_target_configurations_meet_the_tasks(suite):
    """Reachable: every task has zero error at the one q*; conflicting: task k at its q*_k."""
    kinds = set()
    for case in suite.cases:
        configs = case.params["target_configurations"]
        reachable = case.params["targets"] == "reachable"
        kinds.add(case.params["targets"])
        assert len(configs) == (1 if reachable else len(case.tasks))
        for k, task in enumerate(case.tasks):
            config = case.robot.configuration(np.array(configs[0 if reachable else k]))
            assert np.linalg.norm(task.error(config, 0.0)) < 1e-9, (case.id, task.name)
    assert kinds == {"reachable", "conflicting"}


def test_q0_and_targets_are_within_the_position_limits(suite):
    for case in suite.cases:
        for q in [case.q0] + [np.array(q) for q in case.params["target_configurations"]]:
            x, lo, hi = limited(case.robot, q)
            assert np.all((x >= lo) & (x <= hi)), case.id
        x, lo, hi = limited(case.robot, case.q0)
        margin = 0.05 * (hi - lo)  # uniform q0: inside the inner box
        assert np.all((x >= lo + margin - 1e-12) & (x <= hi - margin + 1e-12)), case.id


def test_reference_q0_is_moved_into_the_limits_by_whole_turns(tmp_path):
    scenario = load_scenario(write(tmp_path / "ref.toml", count=3, q0="reference",
                                   models=["kinova"]))  # fmt: skip
    case = scenario.cases[0]
    robot = case.robot
    x, lo, hi = limited(robot, case.q0)
    assert np.all((x >= lo) & (x <= hi))
    turns = (case.q0 - robot.reference()) / (2 * math.pi)  # arm_up has joint 3 at -pi/2
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-12)
    assert np.any(np.round(turns) != 0)
    fid = robot.frame_id("j2s6s200_end_effector")  # the same posture
    np.testing.assert_allclose(robot.configuration(case.q0).frame_placement(fid)[1],
                               robot.configuration(robot.reference()).frame_placement(fid)[1],
                               atol=1e-12)  # fmt: skip


def test_every_model_appears_and_the_stacks_have_their_order(suite):
    assert {c.params["model"] for c in suite.cases} == set(MODELS)
    order = ("feet_pose", "hand_pose", "hand_position", "second_position", "posture")
    for case in suite.cases:
        stack = case.params["stack"]
        assert [order.index(s) for s in stack] == sorted(order.index(s) for s in stack)
        assert ("feet_pose" in stack) == (case.params["model"] in HUMANOIDS)
        assert stack[int("feet_pose" in stack)].startswith("hand_")
        assert 1 <= len(stack) - ("feet_pose" in stack) <= 3
        hand = case.tasks[len(frames_of(case.params["model"]).feet)]
        assert hand.frame == case.params["hand"] in frames_of(case.params["model"]).hands


def test_humanoid_feet_share_priority_one_and_hold_their_q0_pose(suite):
    humanoids = [c for c in suite.cases if c.params["model"] in HUMANOIDS]
    assert humanoids
    for case in humanoids:
        feet = frames_of(case.params["model"]).feet
        assert [t.frame for t in case.tasks[:2]] == list(feet)
        assert [t.kind for t in case.tasks[:2]] == ["frame_pose"] * 2
        assert case.priorities[:2] == [1, 1] and min(case.priorities[2:]) == 2
        assert case.levels()[0] == [0, 1] and case.tasks[0].gain == case.tasks[1].gain
        config = case.robot.configuration(case.q0)
        for task in case.tasks[:2]:
            assert np.linalg.norm(task.error(config, 0.0)) < 1e-9


def test_limits_scale_the_model_and_fold_in_the_position_box(suite):
    for case in suite.cases:
        robot, scale = case.robot, case.params["velocity_scale"]
        np.testing.assert_allclose(case.upper, robot.velocity_limit * scale)
        np.testing.assert_array_equal(case.lower, -case.upper)
        assert np.isinf(case.upper[: robot.base_nv]).all()
        assert case.step_box is not None and case.limits["position"] is True
        lo, hi = case.step_box(case.q0, case.lower, case.upper, case.dt)
        assert np.all(lo <= 0) and np.all(hi >= 0)


def test_drawn_configurations_are_regular(suite):
    """A uniform q0 and every target configuration are at least singular_margin (0.01) from a
    singularity of each level above the posture (in the feet's null space)."""
    for case in suite.cases:
        pairs = zip(case.params["stack"], case.levels(), strict=True)
        levels = [_Level(slot, tuple(case.tasks[k] for k in ks)) for slot, ks in pairs]
        for q in [case.q0] + [np.array(q) for q in case.params["target_configurations"]]:
            assert _regular(case.robot, levels, q, 0.01), case.id


@pytest.mark.parametrize(
    ("old", "new", "where"),
    [
        ('q0 = "uniform"', 'q0 = "uniform"\nlinks = 3', "[random.robot]: unknown key(s) ['links']"),
        ("levels = [1, 3]", "levels = [1, 3]\npool = []",
         "[random.tasks]: unknown key(s) ['pool']"),
        ("conflicting = 0.4", "conflicting = 0.4\nasymmetric = 0.5",
         "[random.targets]: unknown key(s) ['asymmetric']"),
        ("position = true", "position = true\nmagnitude = 2.0",
         "[random.limits]: unknown key(s) ['magnitude']"),
        ('"talos", "g1"]', '"talos", "iiwa"]',
         "[random.robot].models: entry 6 (iiwa): unknown robot 'iiwa'"),
        ('"talos", "g1"]', '"talos", { model = "g1", frames = { hand = "x" } }]',
         "[random.robot].models[6].frames: unknown key(s) ['hand']"),
        ('"talos", "g1"]', '"talos", "gone.urdf"]',
         "[random.robot].models[6].urdf: no such file"),
        ('"talos", "g1"]', '"talos", { model = "g1", frames = { hands = ["left_rubber_hand"] } }]',
         "[random.robot].models: entry 6 (g1): frames: an arm has one hand"),

        ('models = ["panda"', 'models = ["panda", "panda"', "[random.robot].models: lists a model"),
        ('q0 = "uniform"', 'q0 = "neutral"', "[random.robot].q0: must be one of"),
        ("levels = [1, 3]", "levels = [1, 4]", "[random.tasks].levels: max is 3"),
        ("position = true", "position = false\nposition_gain = 0.5",
         "[random.limits].position_gain: applies with `position = true` only"),
    ],
)  # fmt: skip
def test_unknown_keys_models_and_bad_values_are_named(tmp_path, old, new, where):
    path = write(tmp_path / "bad.toml")
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(info.value).startswith(f"bad.toml: {where}"), str(info.value)
    assert "\n" not in str(info.value)


def test_shipped_suite_loads():
    scenario = load_scenario(SHIPPED)
    assert scenario.settings["random"]["models"] == list(MODELS)
    assert "hqp-cvxpy" not in {s.name for s in scenario.strategies}
    assert scenario.cases[0].params["model"] in MODELS


def test_a_short_run_through_the_cli(tmp_path, capsys):
    path = write(tmp_path / "tiny.toml", count=3, horizon=0.05)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--jobs", "1", "--no-progress"]) == 0
    runs = pd.read_csv(out / "runs.csv")
    assert len(runs) == 6 and (runs["status"] == "ok").all()
    assert (runs[runs["strategy"] == "hqp"]["max_bound_violation"] < 1e-9).all()
    cases = [json.loads(line) for line in (out / "cases.jsonl").read_text().splitlines()]
    assert [c["params"]["model"] for c in cases] == [
        c.params["model"] for c in load_scenario(path).cases
    ]
    out = capsys.readouterr().out
    assert "success priority 1" in out and "undisturbed priority 1" in out


def test_committed_suite_draws_the_recorded_cases():
    """The first 20 cases of the committed suite, with frames derived from the models, are
    the cases its committed results were run on (written before the derivation existed)."""
    lines = (ROOT / "results" / "random-robots" / "cases.jsonl").read_text().splitlines()
    recorded = {r["id"]: r for r in map(json.loads, lines)}
    cases = load_scenario(SHIPPED, cases=20).cases
    assert len(cases) == 20
    for case in cases:
        spec = json.loads(json.dumps(case.spec()))
        expected = {k: v for k, v in recorded[case.id].items() if k != "warnings"}
        assert spec == expected, case.id


#: The frames the suite used before they were derived: (hands, second, feet, locked).
FORMER_TABLE = {
    "panda": (("panda_hand_tcp",), "panda_link5", (), ("panda_finger_joint1",
                                                       "panda_finger_joint2")),
    "ur5": (("tool0",), "wrist_1_link", (), ()),
    "xarm7": (("link_eef",), "link5", (), ()),
    "kinova": (("j2s6s200_end_effector",), "j2s6s200_link_4", (), ()),
    "talos": (("gripper_left_base_link", "gripper_right_base_link"), None,
              ("left_sole_link", "right_sole_link"), ()),
    "g1": (("left_rubber_hand", "right_rubber_hand"), None,
           ("left_ankle_roll_link", "right_ankle_roll_link"), ()),
}  # fmt: skip


@pytest.mark.parametrize("name", MODELS)
def test_derived_frames_are_the_former_table_but_talos_hands(name):
    from hqp_compare.robots.catalog import model_files
    from hqp_compare.robots.suite_frames import srdf_end_effectors

    srdf = model_files(name)[1]
    frames, locked = derive_frames(load_robot(name),
                                   srdf_end_effectors(srdf.read_text() if srdf else None))
    hands, second, feet, former_locked = FORMER_TABLE[name]
    assert (frames.second, frames.feet, locked) == (second, feet, former_locked)
    if name == "talos":  # the arm chains end on the gripper joint: the override keeps the table
        assert frames.hands == ("gripper_left_motor_double_link", "gripper_right_motor_double_link")
        assert OVERRIDES["talos"]["hands"] == hands
    else:
        assert frames.hands == hands and name not in OVERRIDES
    suite = frames_of(name)
    assert (suite.hands, suite.second, suite.feet) == (hands, second, feet)
    robot, _ = suite_robot(SuiteModel(given=json.dumps(name), model=name))
    assert robot.spec()["locked_joints"] == list(former_locked)


def test_any_catalog_model_and_a_user_urdf(tmp_path):
    (tmp_path / "arm.urdf").write_text((DATA / "three_link.urdf").read_text())
    entry = '{ urdf = "arm.urdf", frames = { second = "slider" } }'
    path = write(tmp_path / "any.toml", count=24, models=["ur10", "z1"])
    text = path.read_text().replace('"z1"]', f'"z1", {entry}]')
    path.write_text(text.replace("levels = [1, 3]", "levels = [1, 3]\npose = 0.0"))  # 3 DoF
    scenario = load_scenario(path)
    assert scenario.settings["random"]["models"][2] == {"urdf": "arm.urdf",
                                                        "frames": {"second": "slider"}}
    seen = set()
    for case in scenario.cases:
        seen.add(case.params["model"])
        assert case.tasks[0].frame == {"ur10": "tool0", "z1": "gripperMover",
                                       "three_link": "tool"}[case.params["model"]]  # fmt: skip
        if "second_position" in case.params["stack"]:
            assert case.tasks[1].frame == {"ur10": "wrist_1_link", "z1": "link05",
                                           "three_link": "slider"}[case.params["model"]]
    assert seen == {"ur10", "z1", "three_link"}
    # without the override, the three-joint arm has no frame past its elbow
    path.write_text(path.read_text().replace(entry, '"arm.urdf"'))
    with pytest.raises(ScenarioError, match=r"models: entry 3 \(arm.urdf\): .* fewer than 4 "
                                            r"joints, .* give `frames = \{ second"):
        load_scenario(path)
