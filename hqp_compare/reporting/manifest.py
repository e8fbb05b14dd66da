"""The manifest beside every results folder: versions, machine, scenario, settings."""

from __future__ import annotations

import datetime as dt
import json
import os
import platform
import subprocess
import sys
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from ..storage import FORMAT_VERSION, atomic_write_text

#: Distributions whose versions change a run's numbers: a folder is resumed only with the
#: same versions of these (and of Python).
NUMERIC_PACKAGES = (
    "hqp_compare", "numpy", "scipy", "numba", "llvmlite", "qpsolvers", "daqp", "proxsuite",
    "osqp", "quadprog", "clarabel", "piqp", "highspy", "scs", "cvxpy", "pin",
    "example-robot-data",
)  # fmt: skip
#: Distributions whose versions are recorded.
PACKAGES = (*NUMERIC_PACKAGES, "pandas", "matplotlib", "pyarrow", "dask", "distributed",
            "cloudpickle")  # fmt: skip


def numeric_versions(versions: dict[str, str | None]) -> dict[str, str | None]:
    """The entries of ``versions`` (:func:`package_versions`) that change a run's numbers:
    Python's and :data:`NUMERIC_PACKAGES`'."""
    keys = ("python", *NUMERIC_PACKAGES)
    return {key: versions[key] for key in keys if key in versions}


def package_versions() -> dict[str, str | None]:
    """Installed version of each of :data:`PACKAGES` (None where absent)."""
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    return out


def machine() -> dict[str, object]:
    """CPU model, core count, OS."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "platform": platform.platform()}


def git_commit(where: Path) -> str | None:
    """Commit of the checkout containing the folder ``where``, suffixed ``-dirty`` if files
    under ``where`` are modified (the package's sources: results regenerated into the same
    checkout do not make the code that wrote them dirty), or None outside a checkout."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=where, capture_output=True, text=True, timeout=5
        )
        if head.returncode != 0:
            return None
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", "."],
            cwd=where, capture_output=True, text=True, timeout=5,
        ).stdout.strip()  # fmt: skip
        return head.stdout.strip() + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return None


def build_manifest(scenario_summary: dict | None = None, **settings: object) -> dict[str, object]:
    """The manifest of a results folder (a run's sets ``complete`` when all its runs are
    saved: False while it runs, and after an interruption)."""
    return {
        "format_version": FORMAT_VERSION,
        "created": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "command": " ".join(["hqp-compare", *sys.argv[1:]]),
        "versions": package_versions(),
        "machine": machine(),
        "git_commit": git_commit(Path(__file__).resolve().parents[1]),
        "scenario": scenario_summary,
        "settings": settings,
    }


def write_manifest(out: Path, manifest: dict[str, object]) -> None:
    """Write ``out/manifest.json`` atomically."""
    atomic_write_text(out / "manifest.json", json.dumps(manifest, indent=2, default=str) + "\n")
