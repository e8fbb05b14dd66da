"""Deferred machine code (hqp_compare/kernels/deferred_codegen.py): a helper kernel's library
gets none, its callers give numba's own results to the bit, and its cache serves new callers.

Each step runs in a fresh process on a cache directory of the test's own, as a first run, a
warm run and a later run calling the same helper meet it."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from hqp_compare.kernels.deferred_codegen import VERIFIED, numba_version

pytestmark = pytest.mark.skipif(
    numba_version() not in VERIFIED,
    reason=f"numba {numba_version()} is not among the versions deferred_codegen patches")

#: Kernels of a small call tree: two helpers (Python-free) under two callers.
TREE = '''
import numpy as np
from hqp_compare.kernels.backend import jit


@jit(internal=True)
def rotate(A, i, k, c, s):
    for j in range(A.shape[1]):
        x, y = A[i, j], A[k, j]
        A[i, j] = c * x - s * y
        A[k, j] = s * x + c * y


@jit(internal=True)
def row_dot(A, i, k):
    total = 0.0
    for j in range(A.shape[1]):
        total += A[i, j] * A[k, j]
    return total


@jit
def jacobi_sweeps(A, sweeps):
    """One-sided Jacobi sweeps on the rows of a copy of A."""
    A = A.copy()
    for _ in range(sweeps):
        for i in range(A.shape[0] - 1):
            for k in range(i + 1, A.shape[0]):
                a, b, g = row_dot(A, i, i), row_dot(A, k, k), row_dot(A, i, k)
                if g == 0.0:
                    continue
                zeta = (b - a) / (2.0 * g)
                t = np.sign(zeta) / (abs(zeta) + np.sqrt(1.0 + zeta * zeta)) if zeta != 0.0 else 1.0
                c = 1.0 / np.sqrt(1.0 + t * t)
                rotate(A, i, k, c, c * t)
    return A


@jit(internal=True)
def is_even(n):
    if n == 0:
        return True
    return is_odd(n - 1)


@jit(internal=True)
def is_odd(n):
    if n == 0:
        return False
    return is_even(n - 1)


@jit
def parities(A):
    """A mutual recursion: numba's unresolved symbols, resolved on machine code only."""
    out = np.empty(A.shape[0])
    for i in range(A.shape[0]):
        out[i] = 1.0 if is_even(i + 3) else 0.0
    return out


@jit
def gram_diagonal(A):
    out = np.empty(A.shape[0])
    for i in range(A.shape[0]):
        out[i] = row_dot(A, i, i)
    return out
'''

#: One process: call the kernels named by ``argv[2]`` (``argv[1]`` ``numba``: with numba's own
#: code generation); print the results' bytes, what compiled and which libraries lack machine code.
DRIVE = '''
import json, sys
import numpy as np
from numba.core import event
import hqp_compare.kernels.deferred_codegen as deferred

if sys.argv[1] == "numba":  # numba's own code generation, for the reference
    deferred.install = lambda: False
compiled = []
class Count(event.Listener):
    def on_start(self, ev):
        fn = ev.data["dispatcher"].py_func
        if fn.__module__ == "tree":  # not numba's own overloads (np.sign, ...)
            compiled.append(fn.__name__)
    def on_end(self, ev):
        pass
event.register("numba:compile", Count())
import tree
A = np.random.default_rng(7).standard_normal((6, 9))
report = {"results": {}, "compiled": compiled}
for name in sys.argv[2].split(","):
    out = tree.jacobi_sweeps(A, 4) if name == "jacobi_sweeps" else getattr(tree, name)(A)
    report["results"][name] = out.tobytes().hex()
report["pending"] = {
    name: [bool(cres.library.__dict__.get("_hqp_emit_pending"))
           for cres in getattr(tree, name).compiled.overloads.values()]
    for name in ("rotate", "row_dot", "jacobi_sweeps", "gram_diagonal", "parities")}
print(json.dumps(report))
'''


def _drive(tmp_path: Path, cache: str, mode: str, kernels: str) -> dict:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / cache),
           "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    argv = [sys.executable, "-X", "faulthandler", str(tmp_path / "drive.py"), mode, kernels]
    out = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=300, check=False)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.splitlines()[-1])


def test_helpers_get_no_machine_code_and_callers_numbas_results(tmp_path):
    (tmp_path / "tree.py").write_text(textwrap.dedent(TREE))
    (tmp_path / "drive.py").write_text(DRIVE)
    reference = _drive(tmp_path, "numba-cache", "numba", "jacobi_sweeps,gram_diagonal,parities")
    parities = np.array([0.0, 1.0, 0.0, 1.0, 0.0, 1.0])  # is_even(i + 3), i = 0..5
    assert reference["results"]["parities"] == parities.tobytes().hex()
    first = _drive(tmp_path, "cache", "deferred", "jacobi_sweeps,parities")
    assert first["results"] == {k: reference["results"][k] for k in ("jacobi_sweeps", "parities")}
    assert set(first["compiled"]) == {"jacobi_sweeps", "rotate", "row_dot", "parities", "is_even",
                                      "is_odd"}  # fmt: skip
    # the helpers' libraries never got machine code; the kernel called from Python did
    assert first["pending"] == {"rotate": [True], "row_dot": [True], "jacobi_sweeps": [False],
                                "gram_diagonal": [], "parities": [False]}  # fmt: skip
    assert reference["pending"]["rotate"] == [False]  # numba's own: every library has code

    # (not parities: numba 0.68 itself crashes loading a cached mutual recursion)
    warm = _drive(tmp_path, "cache", "deferred", "jacobi_sweeps")
    assert warm["compiled"] == []  # loaded from the cache
    assert warm["results"]["jacobi_sweeps"] == first["results"]["jacobi_sweeps"]

    # a new caller of a cached helper: the helper's IR comes from the cache (not recompiled)
    later = _drive(tmp_path, "cache", "deferred", "gram_diagonal")
    assert later["compiled"] == ["gram_diagonal"]
    assert later["results"]["gram_diagonal"] == reference["results"]["gram_diagonal"]


def test_under_an_unverified_numba_nothing_is_patched(monkeypatch):
    """Another numba version compiles as numba does: install() patches nothing."""
    from numba.core import codegen

    from hqp_compare.kernels import deferred_codegen

    before = codegen.JITCodeLibrary.get_pointer_to_function
    monkeypatch.setattr(deferred_codegen, "numba_version", lambda: (0, 1))
    deferred_codegen.install.cache_clear()
    try:
        assert deferred_codegen.install() is False
        assert codegen.JITCodeLibrary.get_pointer_to_function is before
    finally:
        deferred_codegen.install.cache_clear()
        deferred_codegen.install()  # this process's patch, as it was (installed once)
