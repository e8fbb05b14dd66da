"""Markdown reports with one-line table titles, so two reports diff cleanly."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import pandas as pd

from ..metrics.applicability import not_applicable_lines
from ..storage import atomic_write_text


def markdown_table(frame: pd.DataFrame, floatfmt: str | Sequence[str] = ".4g") -> str:
    """A DataFrame as a GitHub Markdown table (no index); ``floatfmt`` one format for every
    column, or one per column."""
    return frame.to_markdown(index=False, floatfmt=floatfmt)


def _versions_line(manifest: dict) -> str:
    v = manifest.get("versions", {})
    keys = ("hqp_compare", "numpy", "qpsolvers", "daqp", "proxsuite", "osqp", "cvxpy")
    return ", ".join(f"{k} {v[k]}" for k in keys if v.get(k))


#: What a report (and ``hqp-compare report``) says of a folder whose last run did not finish.
INCOMPLETE = ("the last run into this folder stopped before its end: these tables hold the runs "
              "it saved; rerun its command to finish it")  # fmt: skip


def missing_text(count: int) -> str:
    """What a report says of a folder whose finished run's records are partly gone."""
    return (f"{count} run record(s) saved by the last run are gone (deleted or moved): these "
            "tables lack them; rerun its command to recompute them")


#: The report's header line when its figures were not drawn (``--no-figures``).
FIGURES_NOT_DRAWN = ("not drawn (`--no-figures`): `hqp-compare report` draws them; any in "
                     "`figures/` may be older than these tables")


def header_lines(
    manifest: dict, out: Path, kind: str, settings_lines: list[str], with_seed: bool = False
) -> list[str]:
    """The opening lines of a report: title, scenario, ``settings_lines``, the folder's state,
    ``warnings`` and ``figures_not_drawn`` (set by
    :func:`~hqp_compare.reporting.folder_report.write_results`), date, versions."""
    scenario = manifest.get("scenario") or {}
    machine = manifest.get("machine", {})
    seed = f"seed {scenario.get('seed')}, " if with_seed else ""
    return [
        f"# hqp_compare {kind}: {scenario.get('name', out.name)}",
        "",
        f"- scenario: `{scenario.get('file')}` (sha256 {str(scenario.get('sha256'))[:12]}), "
        f"{seed}{scenario.get('cases')} case(s), strategies: "
        + ", ".join(s["label"] for s in scenario.get("strategies", [])),
        *settings_lines,
        *([f"- **incomplete**: {INCOMPLETE}"] if manifest.get("complete") is False
          and not manifest.get("missing") else []),
        *([f"- **incomplete**: {missing_text(manifest['missing'])}"]
          if manifest.get("missing") else []),
        *([f"- **left out**: {manifest['left_out']} run record(s) that do not parse or are "
           "another run's (named by `hqp-compare report`; `run` recomputes them)"]
          if manifest.get("left_out") else []),
        *([f"- figures: {FIGURES_NOT_DRAWN}"] if manifest.get("figures_not_drawn") else []),
        *(f"- **warning**: {escape_cell(w)}" for w in manifest.get("warnings") or []),
        f"- date: {manifest.get('created')}; machine: {machine.get('cpu')}, "
        f"{machine.get('cores')} cores",
        f"- versions: {_versions_line(manifest)}",
    ]


#: How the limits table shows a coordinate without a limit: a model limit (``limit``), or
#: either side of an explicit ``lower``/``upper`` box.
UNLIMITED_TEXT = {"limit": "inf", "lower": "-inf", "upper": "inf"}


def _case_lines(case: dict) -> list[str]:
    """The robot and the limits used for each of its coordinates (URDF robots, single cases)."""
    robot = case.get("robot") or {}
    if "nq" not in robot:
        return []
    lines = [
        "## Robot",
        "",
        f"- {robot.get('name')}: nq = {robot.get('nq')}, nv = {robot.get('nv')}, "
        f"free flyer: {robot.get('free_flyer')}; URDF sha256 {robot.get('urdf_sha256')}; "
        f"pinocchio {robot.get('pinocchio')}, example-robot-data "
        f"{robot.get('example_robot_data')}",
        "",
    ]
    limits = case.get("limits") or {}
    rows = limits.get("velocity") or []
    if rows:
        table = pd.DataFrame(rows).rename(columns={"name": "coordinate"})
        unlimited = {k: v for k, v in UNLIMITED_TEXT.items() if k in table}  # None: no limit
        table = table.astype(dict.fromkeys(unlimited, object)).fillna({"note": "", **unlimited})
        scale = limits.get("velocity_scale", 1)
        gain = limits.get("position_gain")
        position = (
            "off" if not limits.get("position")
            else "folded in with braking (docs/limits.md)" if limits.get("position_braking")
            else f"folded into each step's box (gain {gain:g})"
        )  # fmt: skip
        lines += [
            f"## Velocity limits used (scale x{scale:g}; position limits {position})",
            "",
            markdown_table(table),
            "",
        ]
    for kind in ("acceleration", "jerk"):  # limits of the viable box (robots/viable_box.py)
        if limits.get(kind):
            table = pd.DataFrame(limits[kind]).rename(columns={"name": "coordinate"})
            table = table.astype({"limit": object, "model": object}).fillna(
                {"note": "", "limit": "none", "model": "none"})  # fmt: skip
            lines += [f"## {kind.capitalize()} limits used (scale "
                      f"x{limits.get(kind + '_scale', 1):g})", "", markdown_table(table), ""]
    return lines


def not_applicable_section(runs: pd.DataFrame, keys: Sequence[str] = ("strategy",)) -> list[str]:
    """The report's section naming the runs recorded not applicable (none: no section)."""
    lines = not_applicable_lines(runs, keys)
    if not lines:
        return []
    return ["## Not applicable (left out of the ranking and the aggregates, not failed)", "",
            *(f"- {escape_cell(line)}" for line in lines), ""]  # fmt: skip


def write_run_report(
    out: Path, tasks: pd.DataFrame, runs: pd.DataFrame, manifest: dict, figures: list[str]
) -> Path:
    """Write ``out/report.md``: header (what, versions, date), the two tables, the runs
    recorded not applicable (:func:`not_applicable_section`), the figures."""
    scenario = manifest.get("scenario") or {}
    lines = [
        *header_lines(manifest, out, "report", [f"- settings: {scenario.get('settings')}"]),
        "",
        "## Per-task metrics (times in s, errors in task units, angles in rad)",
        "",
        markdown_table(in_order(tasks, strategy_labels(manifest))),
        "",
        "## Per-run metrics (step times of the strategy alone, in microseconds)",
        "",
        markdown_table(in_order(runs, strategy_labels(manifest))),
        "",
        *not_applicable_section(runs),
    ]
    lines += _case_lines(scenario.get("case") or {})
    return write_report(out, lines, [out / f for f in figures])


def strategy_labels(manifest: Mapping[str, object]) -> list[str]:
    """The strategy labels of ``manifest``'s scenario, in the scenario's order."""
    scenario = manifest.get("scenario") or {}
    assert isinstance(scenario, Mapping)
    return [s["label"] for s in scenario.get("strategies") or []]


def in_order(table: pd.DataFrame, labels: Sequence[str], first: Sequence[str] = ()
             ) -> pd.DataFrame:  # fmt: skip
    """``table`` sorted by the columns ``first``, then its ``strategy`` in the order of
    ``labels`` (the scenario's; others after them), otherwise in its own order (stable)."""
    rank = {label: i for i, label in enumerate(labels)}
    keyed = table.assign(_rank=table["strategy"].map(rank).fillna(len(rank)))
    return keyed.sort_values([*first, "_rank"], kind="stable").drop(columns="_rank")


def escape_cell(text: object) -> str:
    """``text`` made safe for one cell of a Markdown table (pipes escaped, one line)."""
    return str(text).replace("|", "\\|").replace("\n", " ")


def write_report(out: Path, lines: list[str], figures: list[Path]) -> Path:
    """Write ``out/report.md``: ``lines``, then a Figures section linking ``figures`` (files
    under ``out``) when there are any."""
    if figures:
        links = [f"![{p.stem}]({p.relative_to(out).as_posix()})" for p in figures]
        lines = [*lines, "## Figures", "", *links, ""]
    path = out / "report.md"
    atomic_write_text(path, "\n".join(lines))
    return path
