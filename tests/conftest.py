"""Shared fixtures: a seeded generator and the project's paths.

Random step problems come from :mod:`hqp_compare.testing.problem_generators`.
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


def pytest_sessionstart(session: pytest.Session) -> None:
    """Compile the kernels once before the tests, as a first run does (its compile stage: each
    kernel family in one of two processes), into the cache every test process reads: in a
    fresh checkout the test processes, their pools and the CLI's subprocesses would otherwise
    compile the same kernels side by side. With ``-n`` this runs in the controller, before
    its workers start; with a warm cache it only loads them (about 3 s)."""
    if hasattr(session.config, "workerinput"):  # an xdist worker: the controller did it
        return
    import tempfile

    from hqp_compare.runner import run_scenario
    from hqp_compare.scenario import load_scenario

    with tempfile.TemporaryDirectory() as tmp:
        run_scenario(load_scenario(short_paper(Path(tmp))), Path(tmp) / "out", jobs=2,
                     progress=False)  # fmt: skip


def short_paper(tmp_path: Path, horizon: float = 0.05) -> Path:
    """A copy of the paper scenario with a shorter horizon, for fast CLI tests."""
    text = PAPER.read_text().replace("horizon = 1.5", f"horizon = {horizon}")
    assert f"horizon = {horizon}" in text
    path = tmp_path / "paper_short.toml"
    path.write_text(text)
    return path


#: Python source for a test's subprocess: from where it stands, the qualified name of every
#: function numba compiles is appended to ``compiled`` (numba's compile event fires on a cache
#: miss only: a kernel loaded from the cache adds nothing).
COUNT_COMPILES = """
from numba.core import event as _event
compiled = []


class _Count(_event.Listener):
    def on_start(self, ev):
        compiled.append(ev.data["dispatcher"].py_func.__qualname__)

    def on_end(self, ev):
        pass


_event.register("numba:compile", _Count())
"""


# -- hypothesis profiles (tests/test_fuzz.py) -------------------------------------------------
# "ci" (the default): a fast slice, derandomized so that every run draws the same examples;
# "long": many more examples, for the tests marked slow (deselected by default; run them with
# `pytest -m slow tests/test_fuzz.py`). No deadline: kernels compile on first use. No example
# database: nothing is written into the work tree.
try:
    from hypothesis import HealthCheck, settings
except ImportError:  # hypothesis is in the `test` extra; without it test_fuzz.py is skipped
    pass
else:
    _common = dict(
        deadline=None,
        derandomize=True,
        database=None,
        print_blob=True,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )
    settings.register_profile("ci", max_examples=60, **_common)
    settings.register_profile("long", max_examples=2000, **_common)
    settings.load_profile("ci")
