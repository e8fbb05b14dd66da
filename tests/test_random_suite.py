"""The seeded random-suite generator: determinism, validity of cases, errors naming file and key."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from suite_helpers import write_suite

from hqp_compare.scenario import ScenarioError, load_scenario
from hqp_compare.scenario.random_suite import case_id

ROOT_RANDOM = Path(__file__).resolve().parents[1] / "scenarios" / "random.toml"


@pytest.fixture
def suite(tmp_path):
    return load_scenario(write_suite(tmp_path / "tiny.toml", count=40))


def _specs(scenario):
    return [c.spec() for c in scenario.cases]


def test_same_seed_same_cases_and_overrides(tmp_path):
    path = write_suite(tmp_path / "tiny.toml", count=12, seed=7)
    a, b = load_scenario(path), load_scenario(path)
    assert a.seed == 7 and [c.id for c in a.cases] == [case_id(i) for i in range(12)]
    assert _specs(a) == _specs(b)
    # case i depends on (seed, i) only: not on the suite size
    small = load_scenario(path, cases=5)
    assert _specs(small) == _specs(a)[:5]
    large = load_scenario(path, cases=20)
    assert _specs(large)[:12] == _specs(a)
    other = load_scenario(path, seed=8)
    assert other.seed == 8 and _specs(other) != _specs(a)
    assert load_scenario(path, seed=7).settings["count"] == 12


def test_case_ids_are_stable():
    assert case_id(3) == "r0003" and case_id(12345) == "r12345"


def test_shipped_random_suite_loads():
    scenario = load_scenario(ROOT_RANDOM)
    assert len(scenario.cases) == scenario.settings["count"] >= 100
    assert {s.label for s in scenario.strategies} >= {"clip", "uniform", "alpha", "hqp"}
    kinds = {c.params["targets"] for c in scenario.cases}
    assert kinds == {"reachable", "conflicting"}


def test_params_record_the_draws(suite):
    case = suite.cases[3]
    p = case.params
    assert p["index"] == 3 and p["seed"] == suite.seed
    assert p["targets"] in ("reachable", "conflicting")
    assert p["limits"] in ("symmetric", "asymmetric")
    assert p["stack"] == [t.name for t in case.tasks]
    assert case.spec()["params"] == p


def test_targets_met_at_the_sampled_configuration(suite):
    """Reachable: every task has zero error at one q*; conflicting: task k at its own q*_k."""
    seen = set()
    for case in suite.cases:
        configs = [np.array(q) for q in case.params["target_configurations"]]
        reachable = case.params["targets"] == "reachable"
        seen.add(case.params["targets"])
        assert len(configs) == (1 if reachable else len(case.tasks))
        for k, task in enumerate(case.tasks):
            q_star = configs[0 if reachable else k]
            config = case.robot.configuration(q_star)
            assert np.linalg.norm(task.error(config, 0.0)) < 1e-12, (case.id, task.name)
        if not reachable and case.tasks[-1].kind == "posture":
            # the posture target is another configuration: the stack cannot be met together
            assert (
                np.linalg.norm(case.tasks[-1].error(case.robot.configuration(configs[0]), 0.0))
                > 1e-3
            )
    assert seen == {"reachable", "conflicting"}


def test_stack_kinds_order_and_posture_at_bottom(suite):
    order = {"ee_position": 0, "ee_orientation": 1, "point_position": 2}
    for case in suite.cases:
        kinds = [t.kind for t in case.tasks]
        assert kinds[-1] == "posture" and "posture" not in kinds[:-1]
        upper = case.tasks[:-1]
        assert 1 <= len(upper) <= 3
        slots = []
        for t in upper:
            if t.kind == "orientation":
                slots.append("ee_orientation")
            elif t.link == case.robot.n:
                slots.append("ee_position")
            else:
                assert 2 <= t.link <= case.robot.n - 1
                slots.append("point_position")
        assert [order[s] for s in slots] == sorted(order[s] for s in slots)  # shuffle = false
        assert all(10.0 <= t.gain <= 100.0 for t in case.tasks)
        assert all(t.tolerance == 1e-3 for t in case.tasks)


def test_limits_bracket_zero_and_both_kinds_occur(suite):
    kinds = set()
    for case in suite.cases:
        assert np.all(case.lower < 0) and np.all(case.upper > 0)
        assert np.all((case.upper >= 1.0) & (case.upper <= 5.0))
        assert np.all((-case.lower >= 1.0) & (-case.lower <= 5.0))
        symmetric = np.array_equal(case.lower, -case.upper)
        assert symmetric == (case.params["limits"] == "symmetric")
        kinds.add(case.params["limits"])
    assert kinds == {"symmetric", "asymmetric"}


def test_configurations_are_not_singular(suite):
    margin = 0.02
    for case in suite.cases:
        arm = case.robot
        links = {arm.n} | {t.link for t in case.tasks if t.kind == "position"}
        configs = [case.q0] + [np.array(q) for q in case.params["target_configurations"]]
        for q in configs:
            for link in links:
                assert not arm.is_singular(q, link, tol=margin), (case.id, link)
            config = arm.configuration(q)
            upper = np.vstack([t.jacobian(config) for t in case.tasks if t.kind != "posture"])
            if upper.shape[0] <= arm.n:
                s_min = np.linalg.svd(upper, compute_uv=False)[-1]
                assert s_min >= margin * arm.link_lengths.sum(), case.id
        assert 5 <= arm.n <= 7
        assert np.all((arm.link_lengths >= 0.3) & (arm.link_lengths <= 1.0))


def test_fixed_values_and_shuffle(tmp_path):
    path = write_suite(tmp_path / "t.toml", count=30)
    text = (
        path.read_text()
        .replace("links = [5, 7]", "links = 6")
        .replace("levels = [1, 3]", "levels = 3\nshuffle = true\nposture = 0.0")
    )
    path.write_text(text)
    scenario = load_scenario(path)
    orders = set()
    for case in scenario.cases:
        assert case.robot.n == 6 and len(case.tasks) == 3
        assert all(t.kind != "posture" for t in case.tasks)
        orders.add(tuple(t.kind for t in case.tasks))
    assert len(orders) > 1  # shuffled priorities


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("seed = 7", "seed = 7\nbogus = 1", "tiny.toml: [random]: unknown key(s) ['bogus']"),
        ("count = 6", "count = 0", "tiny.toml: [random].count: must be >= 1"),
        ("seed = 7", "seed = -1", "tiny.toml: [random].seed: must be >= 0"),
        ("seed = 7", "seed = 1.5", "tiny.toml: [random].seed: must be an integer"),
        ("links = [5, 7]", "links = [7, 5]", "tiny.toml: [random.robot].links: needs min <= max"),
        ("links = [5, 7]", "links = [5.5, 7]", "tiny.toml: [random.robot].links: must be integ"),
        ("links = [5, 7]", "links = [3, 7]", "tiny.toml: [random.robot].links: min must be >= 5"),
        (
            "link_length = [0.3, 1.0]",
            "link_length = [-0.3, 1.0]",
            "tiny.toml: [random.robot].link_length: must be > 0",
        ),
        (
            "link_length = [0.3, 1.0]",
            "link_length = [0.3, 1.0, 2.0]",
            "tiny.toml: [random.robot].link_length: must have 2 values",
        ),
        (
            "singular_margin = 0.02",
            "singular_margin = 0",
            "[random.robot].singular_margin: must be",
        ),
        (
            "singular_margin = 0.02",
            "singular_margin = 0.02\nq_0 = 1",
            "tiny.toml: [random.robot]: unknown key(s) ['q_0']",
        ),
        (
            'pool = ["ee_position", "ee_orientation", "point_position"]',
            'pool = ["elbow"]',
            "tiny.toml: [random.tasks].pool: unknown task kind(s) ['elbow']",
        ),
        ("levels = [1, 3]", "levels = [1, 4]", "tiny.toml: [random.tasks].levels: max 4 exceeds"),
        ("levels = [1, 3]", "levels = [0, 3]", "tiny.toml: [random.tasks].levels: must be > 0"),
        (
            "levels = [1, 3]",
            'levels = [1, 3]\nshuffle = "yes"',
            "tiny.toml: [random.tasks].shuffle: must be true or false",
        ),
        (
            "levels = [1, 3]",
            "levels = [1, 3]\nposture = 2",
            "tiny.toml: [random.tasks].posture: must be a share in [0, 1]",
        ),
        ("gain = [10.0, 100.0]", "gain = [100.0, 10.0]", "[random.tasks].gain: needs min <= max"),
        ("displacement = 0.5", "displacement = 0", "[random.targets].displacement: must be > 0"),
        (
            "conflicting = 0.4",
            "conflicting = 1.5",
            "tiny.toml: [random.targets].conflicting: must be a share in [0, 1]",
        ),
        (
            "magnitude = [1.0, 5.0]",
            "magnitude = [0.0, 5.0]",
            "tiny.toml: [random.limits].magnitude: must be > 0",
        ),
        ("asymmetric = 0.5", "asymmetric = true", "[random.limits].asymmetric: must be a number"),
        # a [robot] beside [random] is a case run with the suite: it must be whole
        ("[random.limits]", "[robot]\nq0 = [0.0]\n[random.limits]",
         "tiny.toml: [robot].link_lengths: is required"),
        (
            "[random.limits]",
            "[random.limit]\n[random.limits]",
            "tiny.toml: [random]: unknown key(s) ['limit']",
        ),
    ],
)
def test_bad_random_sections_name_file_and_key(tmp_path, old, new, message):
    path = write_suite(tmp_path / "tiny.toml")
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert message in str(info.value)


def test_bad_overrides(tmp_path):
    path = write_suite(tmp_path / "tiny.toml")
    with pytest.raises(ScenarioError, match=r"tiny.toml: --cases must be an integer >= 1"):
        load_scenario(path, cases=0)
    with pytest.raises(ScenarioError, match=r"tiny.toml: --seed must be an integer >= 0"):
        load_scenario(path, seed=-3)


def test_impossible_margin_is_reported(tmp_path):
    path = write_suite(tmp_path / "tiny.toml", count=2)
    path.write_text(path.read_text().replace("singular_margin = 0.02", "singular_margin = 0.9"))
    scenario = load_scenario(path)  # cases are generated when read
    with pytest.raises(ScenarioError, match=r"case r0000: .*singular_margin"):
        scenario.cases[0]
