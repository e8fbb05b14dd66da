"""The simulator's compiled step on pinocchio robots: the same bits as the tasks' own methods
(errors, Jacobians, velocities, boxes, whole traces), pinocchio's frame Jacobians, and the
cases it leaves to the tasks' methods."""

from __future__ import annotations

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from hqp_compare.bench.robots import model_case, panda_case, talos_case  # noqa: E402
from hqp_compare.errors import SimulationError  # noqa: E402
from hqp_compare.kernels.backend import use_backend  # noqa: E402
from hqp_compare.problem import StepResult  # noqa: E402
from hqp_compare.robots import PinocchioRobot, load_robot, load_urdf  # noqa: E402
from hqp_compare.robots.limits import PositionLimitBox  # noqa: E402
from hqp_compare.simulation import Case, clik, simulate  # noqa: E402
from hqp_compare.simulation.clik import _Layout  # noqa: E402
from hqp_compare.simulation.robot_step import robot_step  # noqa: E402
from hqp_compare.strategies import get_strategy  # noqa: E402
from hqp_compare.strategies.base import Strategy  # noqa: E402
from hqp_compare.tasks import make_task  # noqa: E402

#: The trace fields compared bit for bit.
FIELDS = ("q", "qdot", "error_norm", "error_rate", "task_velocity_norm", "direction_error",
          "task_acceleration", "lower", "upper", "scales", "limit_margin")  # fmt: skip


@pytest.fixture(scope="module")
def panda():
    return panda_case()


@pytest.fixture(scope="module")
def talos():
    return talos_case()


def short(case: Case, steps: int = 60) -> Case:
    return Case(**{**vars(case), "horizon": steps * case.dt})


def without_compiled_step(monkeypatch) -> None:
    monkeypatch.setattr(clik, "robot_step", lambda *args, **kwargs: None)


def starts_of(case: Case) -> np.ndarray:
    return np.cumsum([0] + [task.dim for task in case.tasks]).astype(np.int64)


def mixed_case() -> Case:
    """A fixed-base arm with every kind the compiled step takes: a frame's position, its
    orientation, another frame's pose, the centre of mass on two axes that are not
    contiguous, a posture; limits tight enough for the box to bind. Three frames of the
    UR5's 22: pinocchio updates all placements at once (on the Panda and TALOS, frame by
    frame)."""
    robot = load_robot("ur5")
    q0 = robot.reference() + 0.3
    tasks = [make_task(robot, "frame_position", name="tool", frame="tool0", gain=5.0,
                       target=[0.3, 0.2, 0.4]),
             make_task(robot, "frame_orientation", name="tool axes", frame="tool0", gain=3.0,
                       rpy=[0.1, 0.2, 0.3]),
             make_task(robot, "frame_pose", name="wrist", frame="wrist_2_link", gain=2.0,
                       position=[0.2, 0.1, 0.5], rpy=[0.0, 0.4, 0.0]),
             make_task(robot, "frame_position", name="elbow", frame="forearm_link", gain=1.0,
                       target=[0.1, 0.1, 0.3]),
             make_task(robot, "com", name="com xz", axes="xz", gain=1.5, target=[0.05, 0.2]),
             make_task(robot, "posture", name="posture", gain=1.0,
                       target=robot.reference())]  # fmt: skip
    model = model_case(robot)
    return Case(id="mixed", robot=robot, q0=q0, tasks=tasks, lower=0.2 * model.lower,
                upper=0.2 * model.upper, dt=1e-3, horizon=0.08, priorities=[1, 1, 2, 3, 3, 4],
                step_box=model.step_box)  # fmt: skip


def test_each_step_equals_the_tasks_methods_bit_for_bit(talos):
    """Errors, Jacobians, desired velocities and box of every kind, on a fixed-base arm and on
    a floating-base humanoid, at random configurations, against the tasks' own methods."""
    rng = np.random.default_rng(3)
    for case in (mixed_case(), talos):
        robot, tasks = case.robot, case.tasks
        starts = starts_of(case)
        M, n, N = int(starts[-1]), robot.nv, 5
        lay = _Layout(robot.nq, n, starts)
        boxes = np.empty((2, N, n))
        step, boxed = robot_step(case, starts, N, boxes)
        assert boxed
        H = np.zeros((N + 1, lay.width))
        lower, upper = np.asarray(case.lower, float), np.asarray(case.upper, float)
        for i in range(N + 1):
            # step i starts from q_{i-1} (and q_0 from itself), here a random configuration
            H[max(i - 1, 0), lay.q] = pin.integrate(robot.model, case.q0,
                                                   rng.uniform(-0.4, 0.4, n))  # fmt: skip
            u = rng.uniform(-0.5, 0.5, n)
            J = np.full((M, n), np.nan)
            Jprev = rng.normal(size=(M, n))
            assert step(i, H, Jprev, J, u)
            if i:
                assert np.array_equal(H[i - 1, lay.qdot], u)
                assert np.array_equal(H[i - 1, lay.ju], Jprev.dot(u))
                assert np.array_equal(H[i, lay.q], robot.integrate(H[i - 1, lay.q], u, case.dt))
            q = H[i, lay.q].copy()
            config = robot.configuration(q)
            t = i * case.dt
            for task, a, b in zip(tasks, starts[:-1], starts[1:], strict=True):
                e = task.error(config, t)
                assert np.array_equal(H[i, lay.e][a:b], e), task.name
                assert np.array_equal(J[a:b], task.jacobian(config)), task.name
                if i < N:
                    assert np.array_equal(H[i, lay.v][a:b],
                                          task.gain * e + task.desired_velocity(t))
            if i < N:
                lo, hi = case.step_box.box(q, None, lower, upper, case.dt)
                assert np.array_equal(boxes[0, i], lo) and np.array_equal(boxes[1, i], hi)


def test_the_placement_table_is_every_frames_placement(panda):
    """One array over pinocchio's frame placements: row ``f`` is ``R`` by columns then ``p``
    of ``data.oMf[f]``, and it follows the kinematics as they are recomputed."""
    robot = panda.robot
    model, data = robot.model, robot.data
    table = robot.placement_table()
    assert table.shape == (len(robot.frames), 12) and not table.flags.writeable
    for _ in range(3):
        pin.framesForwardKinematics(model, data, pin.randomConfiguration(model))
        for f in range(len(robot.frames)):
            M = data.oMf[f]
            assert np.array_equal(table[f, 9:], M.translation)
            assert np.array_equal(table[f, :9].reshape(3, 3, order="F"), M.rotation)
    robot.invalidate()


@pytest.mark.parametrize("name", ["weighted", "sns", "hqp"])
def test_whole_runs_equal_the_tasks_path_bit_for_bit(name, panda, talos, monkeypatch):
    for case in (short(panda), short(talos, 30), short(mixed_case(), 40)):
        compiled = simulate(case, get_strategy(name), name)
        with monkeypatch.context() as patch:
            without_compiled_step(patch)
            reference = simulate(case, get_strategy(name), name)
        for field in FIELDS:
            assert np.array_equal(getattr(compiled, field), getattr(reference, field),
                                  equal_nan=True), (case.id, field)  # fmt: skip
        assert np.array_equal(compiled.disturbed, reference.disturbed)


def test_a_configuration_built_before_a_run_still_reads_its_own_kinematics(panda):
    robot = panda.robot
    q = np.array(panda.q0) + 0.2
    config = robot.configuration(q)
    fid = robot.frame_id("panda_hand_tcp")
    simulate(short(panda, 5), get_strategy("weighted"), "weighted")
    R, p = config.frame_placement(fid)
    fresh = robot.model.createData()
    pin.framesForwardKinematics(robot.model, fresh, q)
    assert np.array_equal(p, fresh.oMf[fid].translation)
    assert np.array_equal(R, fresh.oMf[fid].rotation)


class _NaN(Strategy):
    name = "nan"

    def solve(self, problem):
        return StepResult(qdot=np.full(problem.n, np.nan))


def test_a_non_finite_command_is_one_error(panda):
    with pytest.raises(SimulationError, match="expected 7 finite values"):
        simulate(short(panda, 5), _NaN(), "nan", check_priority=False)


def test_cases_it_does_not_take_go_through_the_tasks(panda, talos):
    robot = panda.robot
    moving = make_task(robot, "frame_position", name="moving", frame="panda_hand_tcp",
                       target=[0.3, 0.0, 0.5], target_velocity=[0.0, 0.1, 0.0])  # fmt: skip
    line = make_task(robot, "frame_position", name="line", frame="panda_hand_tcp",
                     target=[0.3, 0.0, 0.5],
                     trajectory={"type": "line", "velocity": [0.0, 0.1, 0.0]})  # fmt: skip
    joints = make_task(robot, "joints", name="joints", joints=["panda_joint1"], target=[0.1])
    for task in (moving, line, joints):
        case = Case(**{**vars(panda), "tasks": [task], "priorities": [1]})
        assert robot_step(case, starts_of(case), 5, None) is None, task.name
    with_base = make_task(talos.robot, "posture", name="all", include_base=True,
                          reference="half_sitting")  # fmt: skip
    case = Case(**{**vars(talos), "tasks": [with_base], "priorities": [1]})
    assert robot_step(case, starts_of(case), 5, None) is None
    assert robot_step(panda, starts_of(panda), 5, None) is not None  # the box left to the loop
    with use_backend("numpy"):  # the numpy backend runs the tasks' methods
        trace = simulate(short(panda, 5), get_strategy("weighted"), "weighted")
    assert np.isfinite(trace.q).all()


def test_a_box_without_position_limits_is_the_velocity_box(tmp_path):
    """A position-limit box on a robot whose joints have no position limits (continuous): the
    compiled step still writes the step's box, the velocity bounds themselves."""
    links = "".join(f'<link name="l{i}"><inertial><mass value="1"/><inertia ixx="0.01" '
                    'iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>'
                    for i in range(4))  # fmt: skip
    joints = "".join(f'<joint name="j{i}" type="continuous"><parent link="l{i}"/><child '
                     f'link="l{i + 1}"/><origin xyz="{min(i, 1)} 0 0"/><axis xyz="0 0 1"/>'
                     '</joint>' for i in range(3))  # fmt: skip
    path = tmp_path / "wheels.urdf"
    path.write_text(f'<robot name="wheels">{links}{joints}</robot>')
    robot = load_urdf(path)
    assert not robot.position_limited.any() and not robot.additive
    task = make_task(robot, "frame_position", name="tip", frame="l3", target=[1.0, 1.0, 0.0],
                     gain=5.0)  # fmt: skip
    case = Case(id="wheels", robot=robot, q0=robot.neutral(), tasks=[task], lower=-np.ones(3),
                upper=np.ones(3), dt=1e-3, horizon=0.02, priorities=[1],
                step_box=PositionLimitBox(robot))  # fmt: skip
    assert robot_step(case, starts_of(case), 20, np.empty((2, 20, 3)))[1]
    compiled = simulate(case, get_strategy("weighted"), "weighted")
    assert np.array_equal(compiled.lower, np.full((20, 3), -1.0))
    assert np.array_equal(compiled.upper, np.full((20, 3), 1.0))


def test_a_subclass_of_the_robot_goes_through_its_own_methods(panda):
    """A subclass may integrate or compute kinematics its own way: the tasks' path, which calls
    its methods, runs it."""

    class Clamped(PinocchioRobot):
        def integrate(self, q, v, dt):
            return np.clip(super().integrate(q, v, dt), -0.4, 0.4)

    robot = Clamped(panda.robot.model, "clamped")
    tasks = [make_task(robot, "posture", name="posture", target=np.ones(robot.nq), gain=50.0)]
    case = Case(**{**vars(short(panda, 30)), "robot": robot, "tasks": tasks, "priorities": [1],
                   "q0": np.zeros(robot.nq), "step_box": None})  # fmt: skip
    assert robot_step(case, starts_of(case), 30, None) is None
    trace = simulate(case, get_strategy("unconstrained"), "unconstrained")
    assert trace.q.max() <= 0.4


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_a_robot_case_without_tasks_stands_still(panda, backend):
    """With no task (nothing asked, the box holding 0) the tasks' path runs the steps, as on the
    planar arm, instead of failing to stack no errors: a zero command, the robot at ``q0``."""
    case = Case(**{**vars(short(panda, 5)), "tasks": [], "priorities": []})
    with use_backend(backend):
        trace = simulate(case, get_strategy("hqp"), "hqp")
    assert trace.qdot.shape == (5, panda.robot.nv) and not trace.qdot.any()
    np.testing.assert_array_equal(trace.q, np.tile(panda.q0, (6, 1)))
