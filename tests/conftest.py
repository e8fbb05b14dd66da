"""Shared fixtures: a seeded generator and the project's paths.

Random step problems come from :mod:`hqp_compare.problem_generators`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper.toml"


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
