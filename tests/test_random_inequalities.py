"""[random.inequalities] (scenario/random_inequalities.py): the drawn cases are those without
the section plus their inequality levels, the sphere lies on the hand's way, clear of both
ends, and a humanoid's support polygon sits just below its feet."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROOT

from hqp_compare.scenario import ScenarioError, load_scenario
from hqp_compare.scenario.random_inequalities import InequalitySettings, obstacle_on_path

pytest.importorskip("pinocchio")

SECTION = """
[random.inequalities]
obstacle = 1.0
radius = [0.03, 0.08]
support = true
"""


def _suite(tmp_path, extra: str = SECTION, cases: int = 12):
    text = (ROOT / "scenarios" / "random-robots.toml").read_text()
    path = tmp_path / "suite.toml"
    path.write_text(text + extra)
    return load_scenario(path, cases=cases).cases


def test_the_cases_are_the_plain_ones_plus_their_inequality_levels(tmp_path):
    plain, mixed = _suite(tmp_path, extra=""), _suite(tmp_path)
    humanoids = obstacles = 0
    for a, b in zip(plain, mixed, strict=True):
        np.testing.assert_array_equal(a.q0, b.q0)
        kept = [(t, p) for t, p in zip(b.tasks, b.priorities, strict=True) if not t.inequality]
        assert [t.name for t in a.tasks] == [t.name for t, _ in kept]
        for t, (u, _) in zip(a.tasks, kept, strict=True):
            np.testing.assert_array_equal(t.target, u.target)
            assert t.gain == u.gain
        levels = dict(zip((t.name for t in b.tasks), b.priorities, strict=True))
        assert sorted(set(b.priorities)) == list(range(1, max(b.priorities) + 1))  # no gaps
        if a.params["stack"][0] == "feet_pose":  # a humanoid: feet at 1, the polygon at 2
            humanoids += 1
            assert levels["com_support"] == 2 and b.tasks[2].kind == "com_support"
        else:
            assert "com_support" not in levels
        if "obstacle" in levels:
            obstacles += 1
            hand = a.params["hand"]
            hand_level = next(p for t, p in zip(b.tasks, b.priorities, strict=True)
                              if getattr(t, "frame", None) == hand and not t.inequality)
            assert levels["obstacle"] == hand_level - 1  # just above the hand
        assert b.params["inequalities"]["obstacle"] is None or "obstacle" in levels
    assert obstacles > 0 and humanoids > 0


def test_the_sphere_lies_on_the_way_and_clear_of_its_ends():
    s = InequalitySettings(obstacle=1.0)
    p0, p1 = np.array([0.1, 0.2, 0.3]), np.array([0.5, -0.1, 0.6])
    for k in range(200):
        drawn = obstacle_on_path(p0, p1, s, np.random.default_rng(k))
        assert drawn is not None
        c, r = drawn
        u = (c - p0) @ (p1 - p0) / ((p1 - p0) @ (p1 - p0))
        off = np.linalg.norm(c - (p0 + u * (p1 - p0)))
        assert 0.35 <= u <= 0.65 and off <= s.radius[1] / 2 + 1e-12
        clear = r + s.link_radius + s.margin
        assert np.linalg.norm(c - p0) > clear and np.linalg.norm(c - p1) > clear
        assert s.radius[0] / 2 <= r <= s.radius[1]
    short = obstacle_on_path(p0, p0 + 0.02, s, np.random.default_rng(0))
    assert short is None  # no room for one


def test_bad_settings_are_one_line(tmp_path):
    with pytest.raises(ScenarioError, match=r"inequalities.*sole"):
        _suite(tmp_path, extra="\n[random.inequalities]\nsole = [0.2, -0.1]\n", cases=1)
    with pytest.raises(ScenarioError, match="unknown key"):
        _suite(tmp_path, extra="\n[random.inequalities]\nspheres = 2\n", cases=1)
