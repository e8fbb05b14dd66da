"""The warm-up of the QP strategies' kernels (:mod:`hqp_compare.qp.warm_up`)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest
from conftest import PAPER, ROOT

from hqp_compare.kernels.backend import NUMBA_AVAILABLE

pytestmark = pytest.mark.skipif(not NUMBA_AVAILABLE, reason="numba is not installed")


def test_warm_up_qp_compiles_what_hqp_and_weighted_call():
    """After warm_up_qp, a real run of hqp and weighted compiles nothing more: the synthetic
    inputs have the argument types of the real calls, warm and solver paths (checked in a fresh
    process, where nothing else compiled them)."""
    code = textwrap.dedent(f"""
        from hqp_compare.kernels.box import task_maxima
        from hqp_compare.qp.active_set import active_signs, warm_weighted
        from hqp_compare.qp.cascade import level_setup, level_update, warm_cascade
        from hqp_compare.qp.certify import certify_loop
        from hqp_compare.qp.one_variable import interval_minimiser
        from hqp_compare.qp.warm_up import warm_up_qp
        from hqp_compare.scenario import load_scenario
        from hqp_compare.simulation import Case, simulate
        from hqp_compare.strategies import get_strategy

        warm_up_qp()
        kernels = (task_maxima, warm_cascade, level_setup, level_update, interval_minimiser,
                   active_signs, certify_loop, warm_weighted)
        before = [k.compiled.signatures for k in kernels]
        assert all(len(s) == 1 for s in before), before
        case = Case(**{{**vars(load_scenario({str(PAPER)!r}).cases[0]), "horizon": 0.01}})
        for name, options in (("hqp", {{}}), ("hqp", {{"warm_start": False}}),
                              ("weighted", {{}})):
            simulate(case, get_strategy(name, **options), name)
        after = [k.compiled.signatures for k in kernels]
        assert after == before, (before, after)
    """)
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT, timeout=600)
