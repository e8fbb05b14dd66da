"""The manifest beside every results folder: versions, machine, scenario, settings."""

from __future__ import annotations

import datetime as dt
import json
import os
import platform
import subprocess
import sys
from pathlib import Path

from ..provenance.versions import package_versions
from ..storage import FORMAT_VERSION, atomic_write_text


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
