"""Digests of Python values (hqp_compare.fingerprint): equal for equal content in every
process, different when anything that can change a run differs."""

from __future__ import annotations

import functools
import os
import subprocess
import sys

import numpy as np
from conftest import ROOT

from hqp_compare import get_strategy
from hqp_compare.fingerprint import digest


class Holder:
    def __init__(self, **state: object) -> None:
        self.__dict__.update(state)


class Slotted:
    __slots__ = ("k",)

    def __init__(self, k: float) -> None:
        self.k = k


def test_what_can_change_a_run_changes_the_digest():
    pairs = [
        (Holder(g=lambda x: 2 * x), Holder(g=lambda x: 3 * x)),  # the code of a function
        (Holder(f=np.minimum), Holder(f=np.maximum)),
        (Slotted(0.5), Slotted(0.25)),  # slots
        (Holder(a=np.arange(10_000)), Holder(a=np.arange(10_000) + (np.arange(10_000) == 5))),
        (Holder(a=np.zeros(3)), Holder(a=np.zeros(3, dtype=np.float32))),
        ({1: "x"}, {1: "y"}),  # non-string keys
        (functools.partial(max, 1), functools.partial(max, 2)),
        (Holder(m=Holder(k=2).__init__), Holder(m=Holder(k=3).__init__)),  # a bound method
        (1.0, 1), ([1, 2], (1, 2)),
        (np.float64, np.float32),  # numpy's scalar types (with a dtype, no bound tobytes)
    ]
    for a, b in pairs:
        assert digest(a) != digest(b), (a, b)
    first, second = Holder(k=2), Holder(k=2)
    first.inner, second.inner = Holder(parent=first, k=2), Holder(parent=second, k=3)
    assert digest(first) != digest(second)  # through a cycle


def test_equal_content_gives_one_digest_in_every_process():
    here = [digest(v) for v in VALUES()]
    assert here == [digest(v) for v in VALUES()]
    code = ("import sys; sys.path.insert(0, 'tests'); import test_fingerprint as t; "
            "print(' '.join(t.digest(v) for v in t.VALUES()))")  # fmt: skip
    for seed in ("1", "2"):
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             cwd=ROOT, env={**os.environ, "PYTHONHASHSEED": seed}, check=True)
        assert out.stdout.split() == here


def VALUES() -> list[object]:  # noqa: N802  (read by the subprocess above)
    return [Holder(k=2, a=np.arange(4.0), s={"b", "a", "c"}, f=np.minimum), Slotted(0.5),
            get_strategy("clip"), {"solver": "osqp", "options": {"eps_abs": 1e-9}}]  # fmt: skip


def test_manifests_record_the_packages_own_version():
    """An editable install's metadata keeps the version it was installed at: the manifest
    takes hqp_compare's version from the package itself, as the run tags do."""
    from hqp_compare.provenance.version import __version__
    from hqp_compare.provenance.versions import core_versions, package_versions

    assert package_versions()["hqp_compare"] == __version__ == core_versions()["hqp_compare"]
