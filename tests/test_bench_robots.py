"""The benchmark's URDF robot cases and the robot-side timing of ``hqp-compare bench``."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("pinocchio")

from conftest import PAPER, ROOT  # noqa: E402

from hqp_compare.bench.robots import (  # noqa: E402
    PANDA_GOAL,
    PANDA_Q0,
    TALOS_ARM,
    panda_case,
    robot_case,
    robot_side_times,
    talos_case,
    tip_frame,
)
from hqp_compare.cli import main  # noqa: E402
from hqp_compare.simulation import Case, simulate  # noqa: E402
from hqp_compare.strategies.registry import get_strategy  # noqa: E402


def section(text: str, title: str) -> list[str]:
    """The table lines of the Markdown section starting with ``## title``."""
    lines = text.split(f"## {title}", 1)[1].split("\n## ", 1)[0].strip().splitlines()
    return [line for line in lines[1:] if line.startswith("|")]


def test_bench_prints_the_robot_side_table(tmp_path, capsys):
    out = tmp_path / "bench"
    argv = ["bench", "--steps", "20", "--strategies", "alpha", "--robots", "panda",
            "--scenario", str(PAPER), "--sizes", "6", "--out", str(out),
            "--peers", ""]  # fmt: skip
    assert main(argv) == 0
    text = capsys.readouterr().out
    header, _, *rows = section(text, "Robot side")
    columns = [c.strip() for c in header.strip("|").split("|")]
    assert {"robot_median_us", "robot_p95_us", "robot_p99_us"} <= set(columns)
    assert len(rows) == 1
    row = dict(zip(columns, (c.strip() for c in rows[0].strip("|").split("|")), strict=True))
    assert row["case"] == "panda" and row["strategy"] == "alpha"
    assert 0 < float(row["robot_median_us"]) <= float(row["robot_p99_us"])
    targets = "\n".join(section(text, "Targets"))
    assert "robot side median step, panda" in targets and "<= 20 us" in targets
    table = pd.read_csv(out / "bench.csv")
    robot = table[table["robot"] == "panda"]
    assert len(robot) == 1 and np.isfinite(robot["robot_median_us"]).all()
    assert table.loc[table["robot"] == "planar", "robot_median_us"].isna().all()
    assert "## Robot side" in (out / "bench.md").read_text()


def test_an_unknown_robot_case_is_named(capsys):
    assert main(["bench", "--robots", "panda,iiwa", "--scenario", str(PAPER)]) == 2
    err = capsys.readouterr().err
    assert "--robots" in err and "'iiwa'" in err and "talos" in err


URDF = ROOT / "tests" / "data" / "three_link.urdf"


@pytest.mark.parametrize("name, frame", [("ur5", "tool0"), (str(URDF), "tool")])
def test_any_model_or_urdf_is_a_case_moving_its_tip(name, frame):
    """A robot the package loads, or a user URDF: tip pose > posture, both met at the goal."""
    case = robot_case(name)
    assert tip_frame(case.robot) == frame and case.priorities == [1, 2]
    assert [t.kind for t in case.tasks] == ["frame_pose", "posture"]
    start = case.robot.configuration(case.q0)
    assert min(np.linalg.norm(t.error(start, 0.0)) for t in case.tasks) > 0.05
    trace = simulate(case, get_strategy("weighted"), "weighted")
    assert np.linalg.norm(case.tasks[0].error(case.robot.configuration(trace.q[-1]), 0.0)) < 1e-3
    assert case.step_box is not None


def test_bench_times_a_user_urdf(capsys):
    argv = ["bench", "--steps", "20", "--warmup", "0", "--strategies", "clip", "--robots",
            str(URDF), "--scenario", str(PAPER), "--sizes", "", "--peers", ""]  # fmt: skip
    assert main(argv) == 0
    rows = section(capsys.readouterr().out, "Robot side")[2:]
    assert len(rows) == 1 and "three_link" in rows[0]


def test_robot_side_times_one_value_per_step():
    case = panda_case()
    short = Case(**{**vars(case), "horizon": 20 * case.dt})
    trace = simulate(short, get_strategy("alpha"), "alpha")
    times = robot_side_times(short, trace)
    assert times.shape == (20,) and np.all(times > 0) and np.all(np.isfinite(times))


def test_panda_case_targets_are_met_at_the_goal():
    case = panda_case()
    robot = case.robot
    goal = robot.configuration(np.array(PANDA_Q0) + np.array(PANDA_GOAL))
    assert [t.kind for t in case.tasks] == ["frame_pose", "frame_position", "posture"]
    for task in case.tasks:
        assert np.linalg.norm(task.error(goal, 0.0)) < 1e-9
    assert case.step_box is not None and case.priorities == [1, 2, 3]
    np.testing.assert_allclose(case.upper, 0.3 * robot.velocity_limit)


def test_talos_case_holds_the_feet_and_the_com_and_moves_the_hand():
    case = talos_case()
    robot = case.robot
    assert [t.name for t in case.tasks] == ["left foot", "right foot", "com xy",
                                            "left hand pose", "posture"]  # fmt: skip
    assert case.priorities == [1, 1, 2, 3, 4] and case.levels()[0] == [0, 1]
    start = robot.configuration(case.q0)
    errors = [np.linalg.norm(t.error(start, 0.0)) for t in case.tasks]
    assert max(errors[:3] + errors[4:]) < 1e-9 and errors[3] > 0.05
    goal = case.q0.copy()
    for name, offset in TALOS_ARM.items():
        goal[robot.joint(name).idx_q] += offset
    hand = case.tasks[3]
    assert np.linalg.norm(hand.error(robot.configuration(goal), 0.0)) < 1e-9
    assert np.isinf(case.upper[:6]).all() and case.step_box is not None


def test_each_cell_is_the_median_of_its_rounds(monkeypatch, tmp_path, capsys):
    """``--rounds 3``: every strategy measured three times in turn, one row each with every
    time column the median of its rounds, the worst failed-step count, the rounds named."""
    from hqp_compare.bench import benchmark

    calls: list[str] = []
    real = benchmark.bench_strategy

    def measured(case, name, steps, warmup):
        calls.append(name)
        row = real(case, name, steps, warmup)
        k = calls.count(name)  # 1, 2, 3: the rounds of this strategy, in turn
        row.update(strategy_median_us=10.0 * k, step_median_us=[5.0, 100.0, 7.0][k - 1],
                   failed_steps=k - 1)  # fmt: skip
        return row

    monkeypatch.setattr(benchmark, "bench_strategy", measured)
    out = tmp_path / "bench"
    argv = ["bench", "--steps", "10", "--warmup", "0", "--strategies", "alpha,clip",
            "--robots", "", "--sizes", "", "--scenario", str(PAPER), "--peers", "",
            "--rounds", "3", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    assert calls == ["alpha", "clip"] * 3  # in turn, not one strategy's rounds in a row
    table = pd.read_csv(out / "bench.csv")
    assert list(table["strategy"]) == ["alpha", "clip"]
    assert (table["strategy_median_us"] == 20.0).all() and (table["step_median_us"] == 7.0).all()
    assert (table["failed_steps"] == 2).all()
    assert "each cell the median of 3 rounds" in capsys.readouterr().out
    assert main([*argv[:-4], "--rounds", "0"]) == 2
    assert "--rounds must be between 1 and 100, got 0" in capsys.readouterr().err
