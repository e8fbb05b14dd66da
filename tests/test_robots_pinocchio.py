"""URDF robots through pinocchio: configuration space, kinematics, catalog, specs."""

from __future__ import annotations

import json
import multiprocessing
import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from hqp_compare.errors import RobotError  # noqa: E402
from hqp_compare.robots import load_robot, load_urdf, robot_from_spec  # noqa: E402
from hqp_compare.robots.catalog import known_robots, sha256  # noqa: E402

DATA = Path(__file__).resolve().parent / "data"
URDF = DATA / "three_link.urdf"
SRDF = DATA / "three_link.srdf"
NAMES = ("panda", "ur5", "xarm7", "kinova", "talos", "g1")
#: End-effector frames (and feet for the humanoids) of the shipped robots.
FRAMES = {
    "panda": ["panda_hand_tcp"],
    "ur5": ["tool0"],
    "xarm7": ["link_eef"],
    "kinova": ["j2s6s200_end_effector"],
    "talos": ["gripper_left_base_link", "left_sole_link", "right_sole_link"],
    "g1": ["left_rubber_hand", "left_ankle_roll_link", "right_ankle_roll_link"],
    "three_link": ["tool"],
}


@pytest.fixture(scope="module")
def robots():
    out = {name: load_robot(name) for name in NAMES}
    out["three_link"] = load_urdf(URDF, srdf=SRDF, reference="ready")
    return out


def random_q(robot, rng):
    """A random configuration near the default reference (inside the limits, unit base
    quaternion, (cos, sin) of continuous joints)."""
    v = rng.uniform(-0.3, 0.3, robot.nv)
    return robot.integrate(robot.reference(), v, 1.0)


@pytest.mark.parametrize("name", [*NAMES, "three_link"])
def test_integrate_difference_round_trip(robots, rng, name):
    robot = robots[name]
    for _ in range(5):
        q = random_q(robot, rng)
        v = rng.uniform(-1, 1, robot.nv)  # rotations below pi: log inverts exp there
        q1 = robot.integrate(q, v, 1.0)
        np.testing.assert_allclose(robot.difference(q, q1), v, atol=1e-9)
        np.testing.assert_allclose(
            robot.integrate(q, v, 0.5), pin.integrate(robot.model, q, 0.5 * v)
        )
    assert robot.neutral().shape == (robot.nq,)


@pytest.mark.parametrize("name", [*NAMES, "three_link"])
def test_integrate_is_pinocchios_to_the_bit(robots, rng, name):
    """A robot of revolute and prismatic joints only is integrated by ``q + v dt`` without
    pinocchio's call (``additive``), the others by pinocchio: pinocchio's bits either way, over
    speeds and steps of many magnitudes."""
    robot = robots[name]
    kinds = {j.kind for j in robot.joints}
    additive = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelPX", "JointModelPY",
                "JointModelPZ", "JointModelPrismaticUnaligned"}  # fmt: skip
    assert robot.additive == (kinds <= additive)
    for _ in range(200):
        q = random_q(robot, rng)
        v = rng.normal(size=robot.nv) * 10.0 ** rng.uniform(-6, 3)
        dt = 10.0 ** rng.uniform(-4, 0)
        expected = pin.integrate(robot.model, q, v * dt)
        assert robot.integrate(q, v, dt).tobytes() == expected.tobytes()


@pytest.mark.parametrize("name", [*NAMES, "three_link"])
def test_frame_placements_and_jacobians_match_pinocchio(robots, rng, name):
    robot = robots[name]
    model, data = robot.model, robot.model.createData()
    for _ in range(3):
        q = random_q(robot, rng)
        config = robot.configuration(q)
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        for frame in FRAMES[name]:
            fid = robot.frame_id(frame)
            R, p = config.frame_placement(fid)
            np.testing.assert_allclose(R, data.oMf[fid].rotation, atol=1e-12)
            np.testing.assert_allclose(p, data.oMf[fid].translation, atol=1e-12)
            J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
            np.testing.assert_allclose(config.frame_jacobian(fid), J, atol=1e-12)
        np.testing.assert_allclose(config.com(), pin.centerOfMass(model, data, q), atol=1e-12)
        np.testing.assert_allclose(
            config.com_jacobian(), pin.jacobianCenterOfMass(model, data, q), atol=1e-12
        )


def test_a_stale_configuration_recomputes(robots, rng):
    robot = robots["panda"]
    fid = robot.frame_id("panda_hand_tcp")
    qa, qb = random_q(robot, rng), random_q(robot, rng)
    a = robot.configuration(qa)
    pa = a.frame_placement(fid)[1]
    robot.configuration(qb)  # overwrites the shared data
    np.testing.assert_allclose(a.frame_placement(fid)[1], pa, atol=1e-14)
    np.testing.assert_allclose(a.frame_jacobian(fid), robot.configuration(qa).frame_jacobian(fid))


@pytest.mark.parametrize("name", ["panda", "talos", "three_link"])
def test_frame_arrays_are_read_only_views_of_the_placement(robots, rng, name):
    robot = robots[name]
    fid = robot.frame_id(FRAMES[name][0])
    a = robot.configuration(random_q(robot, rng))
    R, Rt, p = a.frame_arrays(fid)
    M = a.placement(fid)
    assert np.array_equal(R, M.rotation) and np.array_equal(p, M.translation)
    assert np.array_equal(Rt, M.rotation.T)
    assert not (R.flags.writeable or Rt.flags.writeable or p.flags.writeable)
    kept = p.copy()
    b = robot.configuration(random_q(robot, rng))
    assert np.array_equal(b.frame_arrays(fid)[2], b.placement(fid).translation)
    assert not np.array_equal(b.frame_arrays(fid)[2], kept)
    # a stale configuration recomputes its kinematics, as placement() does
    assert np.array_equal(a.frame_arrays(fid)[2], kept)


def test_joint_names_and_limit_flags(robots):
    talos, kinova, panda = robots["talos"], robots["kinova"], robots["panda"]
    assert talos.joint_names[:6] == tuple(f"root_joint:{s}" for s in
                                          ("x", "y", "z", "wx", "wy", "wz"))  # fmt: skip
    assert len(talos.joint_names) == talos.nv == 38 and talos.base_nv == 6
    assert not talos.position_limited[:6].any() and talos.position_limited[6:].all()
    assert np.isinf(talos.velocity_limit[:6]).all()
    assert np.isinf(talos.position_lower[:7]).all()
    # kinova: joints 1, 4, 6 are continuous (cos, sin in q): no position limit
    assert (kinova.nq, kinova.nv) == (9, 6)
    assert kinova.position_limited.tolist() == [False, True, True, False, True, False]
    assert np.isinf(kinova.position_upper[[0, 1, 4, 5, 7, 8]]).all()
    assert panda.position_limited.all() and panda.position_upper[3] == pytest.approx(-0.0698)
    # reference postures from the SRDF; panda's neutral is outside its joint-4 limit
    assert robots["talos"].default_reference == "half_sitting"
    assert robots["kinova"].default_reference == "arm_up"
    assert robots["xarm7"].default_reference == "home"
    assert robots["g1"].default_reference is None  # no SRDF
    q = panda.reference()
    assert np.all((q >= panda.position_lower) & (q <= panda.position_upper))
    assert not panda.position_lower[3] <= panda.neutral()[3] <= panda.position_upper[3]


def test_user_urdf_with_a_continuous_joint(robots):
    robot = robots["three_link"]
    assert (robot.nq, robot.nv) == (4, 3) and robot.joint_names == ("shoulder", "elbow", "wrist")
    assert robot.position_limited.tolist() == [True, False, True]
    np.testing.assert_allclose(robot.reference(), [0.5, np.cos(1.0), np.sin(1.0), 0.05])
    spec = robot.spec()
    assert spec["sha256"] == sha256(URDF.read_text()) and spec["urdf"].startswith("<?xml")
    assert robot.describe()["urdf_sha256"] == spec["sha256"]
    from_text = load_urdf(URDF.read_text())
    assert from_text.name == "three_link" and from_text.nq == 4


def test_locked_joints_reduce_the_model(robots):
    arm = load_robot("panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"])
    assert (arm.nq, arm.nv) == (7, 7) and arm.joint_names[-1] == "panda_joint7"
    np.testing.assert_allclose(arm.reference(), robots["panda"].reference()[:7])
    # the hand frame is where it was with the fingers at their reference
    q = robots["panda"].reference()
    fid_full = robots["panda"].frame_id("panda_hand_tcp")
    p_full = robots["panda"].configuration(q).frame_placement(fid_full)[1]
    p_arm = arm.configuration(q[:7]).frame_placement(arm.frame_id("panda_hand_tcp"))[1]
    np.testing.assert_allclose(p_arm, p_full, atol=1e-12)
    talos = load_robot("talos", locked_joints=["head_1_joint", "head_2_joint"])
    assert talos.nv == robots["talos"].nv - 2 and talos.reference().shape == (talos.nq,)


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: load_robot("pandas"), "unknown robot 'pandas' (did you mean ['panda']?)"),
        (lambda: load_robot("cassie"), "SDF file only"),
        (lambda: load_robot("talos_legs"), "edits the model in Python"),
        (lambda: load_robot("panda", locked_joints=["finger"]), "cannot lock unknown joint"),
        (lambda: load_robot("talos", locked_joints=["root_joint"]), "free_flyer=False"),
        (lambda: load_robot("ur5", reference="up"), "none (no SRDF)"),
        (lambda: load_urdf(DATA / "missing.urdf"), "does not exist"),
        (lambda: load_urdf("<robot name='x'><link"), "cannot parse"),
        (lambda: robot_from_spec({"urdf": str(URDF), "sha256": "0" * 64}), "file changed"),
        (lambda: robot_from_spec({"urdf": str(URDF), "package_dirs": ["."]}), "package_dirs"),
        (lambda: robot_from_spec({"model": "ur5", "fixed": 1}), "unknown keys ['fixed']"),
        (lambda: robot_from_spec({"name": "ur5"}), "needs a 'model'"),
    ],
)
def test_catalog_errors_are_one_line(call, message):
    with pytest.raises(RobotError) as info:
        call()
    assert message in str(info.value) and "\n" not in str(info.value)


def test_unknown_frame_lists_close_matches(robots):
    with pytest.raises(RobotError, match=r"close matches: \['panda_hand_tcp'"):
        robots["panda"].frame_id("panda_hand_tc")


def test_every_table_robot_loads_or_says_why():
    loaded = 0
    for name in known_robots():
        try:
            load_robot(name)
            loaded += 1
        except RobotError as exc:
            assert "\n" not in str(exc)
    assert loaded >= 65


def test_free_flyer_override():
    fixed = load_robot("talos", free_flyer=False)
    assert (fixed.nq, fixed.nv, fixed.base_nv) == (32, 32, 0)
    floating = load_urdf(URDF, free_flyer=True)
    assert (floating.nq, floating.nv) == (11, 9) and floating.joint_names[0] == "root_joint:x"


def test_spec_is_cached_and_describe_is_json(robots):
    spec = robots["talos"].spec()
    assert robot_from_spec(spec) is robot_from_spec(dict(spec))
    record = json.loads(json.dumps(robots["talos"].describe()))
    assert record["pinocchio"] == pin.__version__ and record["example_robot_data"] == "5.0.0"
    assert len(record["joint_names"]) == 38 and record["velocity_limit"][0] is None


def _kinematics(spec, frames, qs):
    """Worker: rebuild the robot from its spec and return frame positions and Jacobians."""
    robot = robot_from_spec(spec)
    out = []
    for q in qs:
        config = robot.configuration(np.asarray(q))
        for frame in frames:
            fid = robot.frame_id(frame)
            out.append((config.frame_placement(fid)[1], config.frame_jacobian(fid).copy()))
    return out


def test_specs_rebuild_identically_in_a_spawned_process(robots, rng):
    jobs = []
    for name in (*NAMES, "three_link"):
        robot = robots[name]
        qs = [random_q(robot, rng) for _ in range(2)]
        jobs.append((robot, qs, _kinematics(robot.spec(), FRAMES[name], qs)))
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=1, mp_context=context) as pool:
        remote = list(
            pool.map(
                _kinematics,
                [r.spec() for r, _, _ in jobs],
                [FRAMES[r.name] for r, _, _ in jobs],
                [qs for _, qs, _ in jobs],
            )
        )
    for (_, _, here), there in zip(jobs, remote, strict=True):
        for (p, J), (p2, J2) in zip(here, there, strict=True):
            np.testing.assert_array_equal(p, p2)
            np.testing.assert_array_equal(J, J2)


def test_importing_the_package_does_not_import_pinocchio():
    code = ("import sys, hqp_compare, hqp_compare.robots, hqp_compare.tasks, "
            "hqp_compare.scenario; print('pinocchio' in sys.modules)")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)  # fmt: skip
    assert out.stdout.strip() == "False"


def _chain_urdf(n: int, parent_of=lambda i: i - 1) -> str:
    """A URDF of ``n`` revolute joints, joint ``i`` from link ``parent_of(i)`` to link ``i``."""
    joints = "".join(
        f'<link name="l{i}"/><joint name="j{i}" type="revolute"><parent link="l{parent_of(i)}"/>'
        f'<child link="l{i}"/><origin xyz="0 0 0.01"/><axis xyz="0 0 1"/>'
        '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
        for i in range(1, n + 1)
    )
    return f'<robot name="chain"><link name="l0"/>{joints}</robot>'


def test_the_depth_of_a_urdf_is_its_longest_chain():
    from hqp_compare.robots.urdf_depth import chain_depth

    assert chain_depth(_chain_urdf(700)) == 700
    # a binary tree: link i is floor(log2(i + 1)) joints deep
    assert chain_depth(_chain_urdf(1023, lambda i: (i - 1) // 2)) == 10
    assert chain_depth('<robot name="r"><link name="a"/></robot>') == 0
    assert chain_depth("not xml <") is None  # pinocchio names that problem


def test_a_urdf_too_deep_for_pinocchio_is_one_line_not_a_segfault(tmp_path, monkeypatch):
    """A chain of 5,000 joints crashed pinocchio's parser (rc -11, in the CLI too); pinocchio
    parses a chain of the limit; and (with the limit lowered, since pinocchio's ``createData``
    takes seconds on hundreds of joints) a tree of more joints than the limit, but shallow,
    loads."""
    import pinocchio as pin

    from hqp_compare.robots import urdf_depth

    deep = tmp_path / "deep.urdf"
    deep.write_text(_chain_urdf(5000))
    proc = subprocess.run([sys.executable, "-m", "hqp_compare", "robot", str(deep)],
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert f"a chain of 5000 joints, more than the {urdf_depth.MAX_DEPTH}" in proc.stderr
    assert pin.buildModelFromXML(_chain_urdf(urdf_depth.MAX_DEPTH)).nv == urdf_depth.MAX_DEPTH
    monkeypatch.setattr(urdf_depth, "MAX_DEPTH", 40)
    with pytest.raises(RobotError, match="chain of 41 joints, more than the 40"):
        load_urdf(_write(tmp_path / "edge.urdf", _chain_urdf(41)))
    assert load_urdf(_write(tmp_path / "ok.urdf", _chain_urdf(40))).nv == 40
    tree = load_urdf(_write(tmp_path / "tree.urdf", _chain_urdf(120, lambda i: (i - 1) // 2)))
    assert tree.nv == 120  # three times as many joints, in a tree 6 deep


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path
