"""``hqp-compare robots`` and ``hqp-compare robot MODEL``, and how a task names its frame: a
name several frames share needs ``frame_type``, an unknown one lists the candidates."""

from __future__ import annotations

from pathlib import Path

import pytest

pin = pytest.importorskip("pinocchio")

from hqp_compare.cli import main  # noqa: E402
from hqp_compare.errors import RobotError  # noqa: E402
from hqp_compare.robots import load_robot, load_urdf  # noqa: E402
from hqp_compare.scenario import ScenarioError, load_scenario  # noqa: E402
from hqp_compare.tasks import make_task  # noqa: E402

DATA = Path(__file__).parent / "data"

#: A scenario on the three-link test arm whose fixed joint is named as its child link, "tool":
#: pinocchio then has a FIXED_JOINT and a BODY frame of that name.
SHARED = """\
[simulation]
dt = 0.01
horizon = 0.1

[robot]
urdf = "shared.urdf"

[limits]
velocity_scale = 0.5

[[tasks]]
kind = "frame_position"
frame = "tool"
{extra}
offset = [0.05, 0.0, -0.05]
gain = 5.0

[[strategies]]
name = "alpha"
"""


def shared_arm(tmp_path: Path, extra: str = "", frame: str = "tool") -> Path:
    """The scenario of :data:`SHARED` beside its URDF, with ``extra`` lines in the task."""
    urdf = (DATA / "three_link.urdf").read_text().replace('"tool_fixed"', '"tool"')
    (tmp_path / "shared.urdf").write_text(urdf)
    path = tmp_path / "shared.toml"
    path.write_text(SHARED.format(extra=extra).replace('frame = "tool"', f'frame = "{frame}"'))
    return path


def rows(text: str, block: int = 0) -> dict[str, list[str]]:
    """The lines of the ``block``-th paragraph of ``text`` by their first word (`robot`
    prints its summary, its joints and its frames as paragraphs 0, 1 and 2)."""
    lines = text.split("\n\n")[block].splitlines()
    return {line.split()[0]: line.split() for line in lines if line.strip()}


def joints_and_frames(text: str) -> tuple[dict[str, list[str]], dict[str, list[str]]]:
    return rows(text, 1), rows(text, 2)


@pytest.mark.parametrize("name", ["panda", "ur5", "kinova", "talos", "g1"])
def test_robots_lists_each_model_with_the_sizes_pinocchio_gives(capsys, name):
    from example_robot_data.robots_loader import ROBOTS

    assert main(["robots"]) == 0
    row = rows(capsys.readouterr().out)[name]
    free_flyer = bool(ROBOTS[name].free_flyer)
    urdf = str(load_robot(name).describe()["urdf_path"])
    model = (pin.buildModelFromUrdf(urdf, pin.JointModelFreeFlyer()) if free_flyer
             else pin.buildModelFromUrdf(urdf))  # fmt: skip
    assert row[1:4] == [str(model.nq), str(model.nv), "free-flyer" if free_flyer else "fixed"]
    assert row[4] == str(model.nframes)


def test_robots_says_which_models_cannot_be_loaded(capsys):
    assert main(["robots"]) == 0
    out = capsys.readouterr().out
    assert "robot 'cassie' is described by an SDF file only" in out
    assert "\ntalos " in out and "half_sitting" in rows(out)["talos"]


def test_robot_lists_frames_joints_limits_and_postures(capsys):
    assert main(["robot", "panda"]) == 0
    out = capsys.readouterr().out
    joints, frames = joints_and_frames(out)
    assert out.startswith("panda: nq 9, nv 9, fixed base, 9 joints, 26 frames")
    assert "postures (SRDF): default (the default q0)" in out
    assert joints["panda_joint4"] == ["panda_joint4", "revolute", "1", "1", "[-3.0718,",
                                      "-0.0698]", "2.175"]  # fmt: skip
    assert joints["panda_finger_joint1"][1] == "prismatic" and len(joints) == 1 + 9
    for frame in load_robot("panda").model.frames:
        assert frame.name in frames
    assert frames["panda_hand_tcp"][1:3] == ["body", "panda_joint7"]
    assert frames["panda_hand_joint"][1] == "fixed_joint"
    assert frames["panda_joint1"][1] == "joint"


def test_robot_shows_a_free_flyer_and_continuous_joints(capsys):
    assert main(["robot", "talos"]) == 0
    joints = rows(capsys.readouterr().out, 1)
    assert joints["root_joint"] == ["root_joint", "free-flyer", "7", "6", "unlimited", "unlimited"]
    assert main(["robot", "kinova"]) == 0
    assert rows(capsys.readouterr().out, 1)["j2s6s200_joint_1"][1:5] == ["continuous", "2", "1",
                                                                     "unlimited"]  # fmt: skip


def test_robot_of_a_urdf_file_with_its_srdf(capsys):
    assert main(["robot", str(DATA / "three_link.urdf"), "--srdf",
                 str(DATA / "three_link.srdf")]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert "postures (SRDF): ready" in out and rows(out, 2)["tool"][1] == "body"
    assert main(["robot", "panda", "--srdf", "x.srdf"]) == 2
    assert "apply to a URDF file" in capsys.readouterr().err


def test_robot_marks_a_name_several_frames_share(capsys):
    assert main(["robot", "z1"]) == 0
    lines = [line for line in capsys.readouterr().out.splitlines() if "gripperStator" in line]
    assert [line.split()[1] for line in lines] == ["fixed_joint", "body"]
    assert all(line.endswith("shared name: give frame_type") for line in lines)


def test_a_shared_frame_name_is_resolved_by_frame_type(tmp_path):
    case = load_scenario(shared_arm(tmp_path, 'frame_type = "body"')).cases[0]
    robot, task = case.robot, case.tasks[0]
    assert robot.frames[task.frame_id].type == "body" and task.spec()["frame_type"] == "body"
    fixed = load_scenario(shared_arm(tmp_path, 'frame_type = "fixed_joint"')).cases[0].tasks[0]
    assert robot.frames[fixed.frame_id].type == "fixed_joint"
    plain = make_task(load_robot("ur5"), "frame_position", name="t", frame="tool0")
    assert "frame_type" not in plain.spec()  # the specs, and run identities, of before


def test_a_shared_frame_name_without_frame_type_names_the_choices(tmp_path, capsys):
    path = shared_arm(tmp_path)
    with pytest.raises(ScenarioError, match=r"shared\.toml: \[\[tasks\]\]\[1\]\.frame: robot "
                       r"'three_link': 2 frames are named 'tool': give frame_type = "
                       r"'fixed_joint' or 'body'$"):  # fmt: skip
        load_scenario(path)
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "wrong type" not in err and "frame_type" in err


@pytest.mark.parametrize(
    "frame_type, message",
    [
        ('"joint"', r"\.frame_type: robot 'three_link' has no 'joint' frame named 'tool': give "
                    r"frame_type = 'fixed_joint' or 'body'"),
        ('"link"', r"\.frame_type: frame_type must be one of body, joint, fixed_joint, op_frame, "
                   r"sensor, got 'link'"),
    ],
)  # fmt: skip
def test_a_wrong_frame_type_is_named(tmp_path, frame_type, message):
    with pytest.raises(ScenarioError, match=message):
        load_scenario(shared_arm(tmp_path, f"frame_type = {frame_type}"))


def test_an_unknown_frame_of_a_small_robot_lists_every_frame(tmp_path):
    with pytest.raises(ScenarioError) as info:
        load_scenario(shared_arm(tmp_path, frame="tol"))
    message = str(info.value)
    assert "no frame 'tol'; close matches: ['tool'" in message
    names = dict.fromkeys(f.name for f in load_urdf(tmp_path / "shared.urdf").frames)
    assert message.endswith(f"its frames: {', '.join(names)}")


def test_an_unknown_frame_of_a_large_robot_points_to_the_listing():
    talos = load_robot("talos")
    with pytest.raises(RobotError) as info:
        talos.frame_id("left_sole_lnk")
    assert str(info.value) == (
        "robot 'talos' has no frame 'left_sole_lnk'; close matches: ['left_sole_link', "
        "'right_sole_link', 'leg_left_6_link', 'leg_left_5_link', 'leg_left_4_link']; "
        "`hqp-compare robot talos` lists its 121 frames"
    )
    with pytest.raises(RobotError, match=r"no frame 'xyzzy'; `hqp-compare robot talos` lists"):
        talos.frame_id("xyzzy")
