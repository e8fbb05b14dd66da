"""The shapes of the inequality tasks (tasks/regions.py) and how the robot figures draw them
(reporting/robot_figures.py): records from the tasks, the shrunk support polygon against plane
geometry, and the labelled artists of the 3-D and planar figures."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.patches import Circle
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

from hqp_compare.reporting.robot_figures import planar_figure, stick_figure
from hqp_compare.robots import PlanarArm, load_robot
from hqp_compare.tasks import make_task
from hqp_compare.tasks.regions import regions, shrunk


def test_shrunk_polygon_edges_lie_margin_inside_the_hull():
    square = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    np.testing.assert_allclose(shrunk(square, 0.5), [[0.5, 0.5], [1.5, 0.5], [1.5, 1.5],
                                                     [0.5, 1.5]])  # fmt: skip
    a = 1.0  # an equilateral triangle shrinks to one of inradius a / (2 sqrt 3) - m
    tri = np.array([[0.0, 0.0], [a, 0.0], [a / 2, a * np.sqrt(3) / 2]])
    inner = shrunk(tri, 0.1)
    centroid = tri.mean(axis=0)
    r = a / (2 * np.sqrt(3))
    for i in range(3):  # each inner vertex is 2 (r - m) from the centroid (twice the inradius)
        assert np.linalg.norm(inner[i] - centroid) == pytest.approx(2 * (r - 0.1))
    for i in range(3):  # every inner edge is 0.1 from its outer one
        p, q = tri[i], tri[(i + 1) % 3]
        n = np.array([-(q - p)[1], (q - p)[0]]) / a
        assert (inner[i] - p) @ n == pytest.approx(0.1)
        assert (inner[(i + 1) % 3] - p) @ n == pytest.approx(0.1)


def test_records_of_the_planar_disc_and_a_joint_range():
    arm = PlanarArm([1.0, 1.0])
    disc = make_task(arm, "keep_out", name="disc", link=2, centre=[1.0, 0.5], radius=0.2,
                     link_radius=0.05, margin=0.01, gain=1.0)  # fmt: skip
    ee = make_task(arm, "position", name="ee", gain=1.0, target=[1.0, 1.0])
    assert regions([disc, ee]) == [{"shape": "disc", "name": "disc", "centre": [1.0, 0.5],
                                    "radius": 0.2, "clearance": pytest.approx(0.06)}]  # fmt: skip


def test_records_of_the_urdf_kinds():
    pytest.importorskip("pinocchio")
    robot = load_robot("talos")
    config = robot.configuration(robot.reference())
    plane = make_task(robot, "frame_plane", name="table", frame="gripper_left_base_link",
                      point=[0, 0, 0.2], normal=[0, 0, 2.0], margin=0.01, gain=1.0)
    bounds = make_task(robot, "frame_bounds", name="box", frame="gripper_left_base_link",
                       axes="xz", lower=[-np.inf, 0.3], upper=[1.5, np.inf], gain=1.0)
    capsule = make_task(robot, "obstacle", name="bar", frames=["arm_left_4_link"],
                        obstacle={"start": [0, 0, 1], "end": [0, 1, 1], "radius": 0.1},
                        link_radius=0.02, gain=1.0)  # fmt: skip
    joints = make_task(robot, "joint_range", name="elbow", joints=["arm_left_4_joint"],
                       lower=-1.5, upper=-0.5, gain=1.0)  # fmt: skip
    sole = [[0.1, 0.05, 0], [0.1, -0.05, 0], [-0.1, 0.05, 0], [-0.1, -0.05, 0]]
    support = make_task(robot, "com_support", name="support", margin=0.02, gain=1.0,
                        feet=[{"frame": "left_sole_link", "points": sole},
                              {"frame": "right_sole_link", "points": sole}])  # fmt: skip
    support.set_target_from(config)
    out = {r["name"]: r for r in regions([plane, bounds, capsule, joints, support])}
    assert set(out) == {"table", "box (x)", "box (z)", "bar", "support"}  # no joint range
    np.testing.assert_allclose(out["table"]["point"], [0, 0, 0.21])  # the margin included
    np.testing.assert_allclose(out["table"]["normal"], [0, 0, 1])
    assert out["box (x)"] == {"shape": "plane", "name": "box (x)", "point": [1.5, 0.0, 0.0],
                              "normal": [-1.0, -0.0, -0.0]}  # fmt: skip
    np.testing.assert_allclose(out["box (z)"]["point"], [0, 0, 0.3])
    assert out["bar"]["shape"] == "capsule" and out["bar"]["clearance"] == pytest.approx(0.02)
    inner = np.asarray(out["support"]["inner"])
    rows = support.lower.size  # the shrunk polygon's vertices lie on the rows' bounds
    assert rows == len(inner)
    s = inner @ support._A.T  # row values at each inner vertex: each on two edges' bounds
    on_bound = np.isclose(s, support.upper[None, :], atol=1e-12)
    assert (on_bound.sum(axis=1) == 2).all() and (s <= support.upper + 1e-12).all()


def _labels(fig) -> list[str]:
    return [t.get_text() for t in fig.legends[0].texts]


def test_the_3d_figure_draws_every_shape_and_the_centre_of_mass():
    start = np.array([[0.0, 0, 0], [0, 0, 0.5], [0.3, 0, 0.8]])
    end = np.array([[0.0, 0, 0], [0, 0, 0.5], [0.0, 0.3, 0.8]])
    shapes = [
        {"shape": "sphere", "name": "ball", "centre": [0.3, 0.3, 0.6], "radius": 0.1,
         "clearance": 0.02},
        {"shape": "capsule", "name": "bar", "start": [0, 0.4, 0.2], "end": [0.4, 0.4, 0.2],
         "radius": 0.05, "clearance": 0.01},
        {"shape": "plane", "name": "table", "point": [0, 0, 0.1], "normal": [0, 0, 1.0]},
        {"shape": "polygon", "name": "support", "vertices": [[-0.1, -0.1], [0.1, -0.1],
                                                             [0.1, 0.1], [-0.1, 0.1]],
         "inner": [[-0.05, -0.05], [0.05, -0.05], [0.05, 0.05], [-0.05, 0.05]]},
    ]  # fmt: skip
    com = {"start": np.array([0.0, 0.0, 0.7]), "hqp": np.array([0.04, 0.0, 0.7])}
    fig = stick_figure(start, {"hqp": end}, [-1, 0, 1], np.zeros((0, 3)), "robot", shapes, com)
    assert _labels(fig) == ["ball", "bar", "table", "support", "support margin", "CoM start "
                            "(ground)", "CoM end (ground)"]  # fmt: skip
    ax = fig.axes[0]
    meshes = [c for c in ax.collections if isinstance(c, Line3DCollection)]
    labels = [c.get_label() for c in meshes]  # a capsule: two end caps, one labelled
    assert labels[:2] == ["ball", "bar"] and len(labels) == 3 and labels[2].startswith("_")
    planes = [c for c in ax.collections if isinstance(c, Poly3DCollection)]
    assert [c.get_label() for c in planes] == ["table"]
    ring = next(line for line in ax.lines if line.get_label() == "support margin")
    x, y, z = ring.get_data_3d()
    np.testing.assert_allclose(np.column_stack((x, y))[:4], shapes[3]["inner"])
    assert np.all(z == 0.0)  # on the ground: the skeleton's lowest point
    lo, hi = ax.get_xlim()  # the panel holds the obstacles with their clearance
    assert lo <= 0 - 0.06 and hi >= 0.4 + 0.06


def test_the_planar_figure_draws_the_disc_its_clearance_and_each_path():
    arm = PlanarArm([1.0, 1.0])
    q = np.linspace([0.0, 0.5], [0.8, 0.9], 11)
    disc = {"shape": "disc", "name": "disc", "centre": [1.0, 1.2], "radius": 0.2,
            "clearance": 0.05}  # fmt: skip
    fig = planar_figure(arm, {"hqp": q, "sns": q[::-1]}, [disc])
    ax = fig.axes[0]
    circles = [p for p in ax.patches if isinstance(p, Circle)]
    assert [(c.get_label(), c.radius) for c in circles] == [
        ("disc", 0.2), ("disc + link radius + margin", pytest.approx(0.25))]
    path = next(line for line in ax.lines if line.get_label() == "hqp")
    expected = np.array([arm.configuration(x).point(2) for x in q])
    np.testing.assert_allclose(np.column_stack(path.get_data()), expected)
    assert [t.get_text() for t in fig.legends[0].texts] == [
        "start", "hqp", "sns", "disc", "disc + link radius + margin"]
