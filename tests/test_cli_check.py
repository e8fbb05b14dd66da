"""``hqp-compare check SCENARIO``: every sweep point validated, what would run printed, errors
on one line with exit 2, and no heavy import on a planar scenario's path."""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import PAPER, ROOT

from hqp_compare.cli import main

SCENARIOS = ROOT / "scenarios"


def check(path: Path, capsys, *options: str) -> tuple[int, str, str]:
    code = main(["check", str(path), *options])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def edited(tmp_path: Path, source: Path, old: str, new: str) -> Path:
    """A copy of ``source`` with ``old`` replaced by ``new``."""
    text = source.read_text()
    assert old in text, old
    path = tmp_path / source.name
    path.write_text(text.replace(old, new))
    return path


def test_the_paper_scenario_checks_with_its_counts(capsys):
    code, out, err = check(PAPER, capsys)
    assert code == 0 and err == ""
    lines = out.splitlines()
    assert lines[0].startswith(f"{PAPER}: ok, checked in ") and "robot model" not in lines[0]
    assert lines[1:] == [
        "  cases       1: paper (planar arm, 6 links; 3 tasks in 3 levels)",
        "  strategies  9: unconstrained, clip, uniform, alpha, hqp, sns, sns-optimal, hqp-daqp, "
        "weighted",
        "  points      1 (no sweep)",
        "  runs        9",
    ]


def test_a_sweep_counts_its_points_and_runs(capsys):
    code, out, _ = check(SCENARIOS / "study-limits.toml", capsys)
    assert code == 0
    assert ("  cases       31: paper (planar arm, 6 links; 3 tasks in 3 levels) and a random "
            "suite of 30 planar arms (seed 20240601), drawn when run") in out  # fmt: skip
    assert ("  points      8: simulation.dt (2) x zip of limits.velocity_scale, "
            "random.limits.velocity_scale (4)") in out  # fmt: skip
    assert "  runs        1984\n" in out  # 8 points x 31 cases x 8 strategies, as the file says


def test_a_strategy_axis_multiplies_its_strategy_only(tmp_path, capsys):
    path = edited(tmp_path, PAPER, '[[strategies]]\nname = "unconstrained"',
                  '[sweep.grid]\nstrategies.hqp.solver = ["daqp", "osqp", "quadprog"]\n\n'
                  '[[strategies]]\nname = "unconstrained"')  # fmt: skip
    code, out, _ = check(path, capsys)
    assert code == 0 and "strategies.hqp.solver (3, hqp only)" in out
    assert "  runs        11\n" in out  # 8 strategies once, hqp three times


def test_a_random_suite_follows_cases_and_seed(capsys):
    code, out, _ = check(SCENARIOS / "random.toml", capsys, "--cases", "7", "--seed", "3")
    assert code == 0 and "a random suite of 7 planar arms (seed 3)" in out
    assert "  runs        63\n" in out


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("horizon = 1.5", "horizn = 1.5",
         r"paper\.toml: \[simulation\]: unknown key\(s\) \['horizn'\]; allowed keys: "
         r"\['dt', 'horizon', "),
        ('name = "sns-optimal"', 'name = "sns-optimall"',
         r"paper\.toml: \[\[strategies\]\]\[7\]\.name: unknown strategy 'sns-optimall' "
         r"\(did you mean 'sns-optimal'\?\)"),
        ("gain = 50.0", 'gain = "fast"', r"\[\[tasks\]\]\[1\]\.gain: must be a number"),
    ],
)  # fmt: skip
def test_a_mistake_is_one_line_and_exit_2(tmp_path, capsys, old, new, message):
    code, out, err = check(edited(tmp_path, PAPER, old, new), capsys)
    assert code == 2 and out == "" and err.count("\n") == 1
    assert err.startswith("hqp-compare check: error: ") and re.search(message, err), err


def test_a_bad_sweep_point_is_named(tmp_path, capsys):
    path = edited(tmp_path, SCENARIOS / "study-limits.toml",
                  "random.limits.velocity_scale = [0.25, 0.5, 1.0, 2.0]",
                  "random.limits.velocity_scale = [0.25, 0.5, -1.0, 2.0]")  # fmt: skip
    code, _, err = check(path, capsys)
    assert code == 2 and err.count("\n") == 1
    assert ("[random.limits].velocity_scale: must be > 0, got -1.0 (at sweep point "
            "simulation.dt=0.001, limits.velocity_scale=1.0, random.limits.velocity_scale=-1.0)"
            ) in err  # fmt: skip


def test_a_missing_file_is_one_line(tmp_path, capsys):
    code, _, err = check(tmp_path / "nope.toml", capsys)
    assert code == 2 and "no such scenario file" in err and err.count("\n") == 1


def test_a_planar_check_imports_no_heavy_package():
    """The check of a planar case, a sweep and a random planar suite, in a fresh process,
    leaves pandas, matplotlib and pinocchio unimported."""
    code = (
        "import sys\n"
        "from hqp_compare.cli import main\n"
        "for name in ('paper', 'study-limits', 'random'):\n"
        f"    assert main(['check', {str(SCENARIOS)!r} + f'/{{name}}.toml']) == 0\n"
        "heavy = sorted(m for m in ('pandas', 'matplotlib', 'pinocchio') if m in sys.modules)\n"
        "assert heavy == [], heavy\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.count(": ok, checked in") == 3


needs_pinocchio = pytest.mark.skipif(importlib.util.find_spec("pinocchio") is None,
                                     reason="needs pinocchio")  # fmt: skip


@needs_pinocchio
def test_a_robot_scenario_builds_its_model_and_says_so(capsys):
    code, out, _ = check(SCENARIOS / "talos.toml", capsys)
    assert code == 0
    assert "(built the robot model talos: its frames, q0 and limits checked)" in out
    assert "talos (talos, nq 39, nv 38, free-flyer base; 5 tasks in 4 levels)" in out


@needs_pinocchio
@pytest.mark.parametrize(
    "old, new, message",
    [
        ('frame = "panda_hand_tcp"', 'frame = "panda_hand_tc"',
         r"\.frame: robot 'panda' has no frame 'panda_hand_tc'; close matches: "),
        ("velocity_scale = 0.3", 'velocity = { panda_joint9 = 1.0 }',
         r"\[limits\]\.velocity: .*'panda_joint9'"),
    ],
)  # fmt: skip
def test_a_robot_scenario_checks_frames_and_limits(tmp_path, capsys, old, new, message):
    code, _, err = check(edited(tmp_path, SCENARIOS / "panda.toml", old, new), capsys)
    assert code == 2 and err.count("\n") == 1 and re.search(message, err), err
