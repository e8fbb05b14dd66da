"""Shared fixtures: seeded random step problems and the project's paths."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hqp_compare import StepProblem

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper.toml"


def random_problem(
    rng: np.random.Generator, n: int | None = None, dims=None, speed: float = 30.0,
    limit: float = 10.0, asymmetric: bool = False,
) -> StepProblem:  # fmt: skip
    """A random stack of tasks whose unconstrained solution usually violates the box."""
    n = n or int(rng.integers(4, 10))
    dims = dims or [int(d) for d in rng.integers(1, 3, size=int(rng.integers(2, 4)))]
    jacobians = [rng.normal(size=(m, n)) for m in dims]
    velocities = [speed * rng.normal(size=m) for m in dims]
    if asymmetric:
        lower = -limit * rng.uniform(0.2, 1.0, size=n)
        upper = limit * rng.uniform(0.2, 1.0, size=n)
    else:
        lower, upper = -limit * np.ones(n), limit * np.ones(n)
    return StepProblem(jacobians, velocities, lower, upper)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20090512)


def short_paper(tmp_path: Path, horizon: float = 0.05) -> Path:
    """A copy of the paper scenario with a shorter horizon, for fast CLI tests."""
    text = PAPER.read_text().replace("horizon = 1.5", f"horizon = {horizon}")
    assert f"horizon = {horizon}" in text
    path = tmp_path / "paper_short.toml"
    path.write_text(text)
    return path
