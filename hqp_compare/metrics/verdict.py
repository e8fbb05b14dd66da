"""The verdict: which variant keeps its priorities and is fast, at one scenario point.

Over the cases every compared variant ran (:func:`~.aggregate.common_cases`), per variant ``v``
and priority level ``k`` (levels of several tasks merged by :func:`~.aggregate.level_table`),
with ``N_k`` the cases of level ``k``:

- ``u_k(v)``: runs whose level ``k`` was never disturbed (``disturbed_steps = 0``); a failed run
  (status not ``ok``) has no answer and counts as disturbed (conservative); an inequality task of
  level ``k`` above the lowest level violated beyond its envelope (``violation_time > 0``,
  :mod:`~.inequality_metrics`) is a broken priority and counts as disturbed;
- ``s_k(v)``: runs whose level ``k`` converged (a failed or frozen run's unmet level did not);
- ``tbar_k(v, c)``: the convergence time of case ``c`` charged at the horizon
  (:func:`~.aggregate.charged_times`), its median ``m_k(v)``.

``A`` beats ``B`` when, at the first key of ``(b, u_1, s_1, t_1, u_2, s_2, t_2, ...)`` on which
they are not tied, ``A`` is better, where ``b(v)`` counts the finished runs whose commands stayed
in every step's box (``max_bound_violation <= BOX_TOL``; a command the robot cannot execute
serves no priority: this puts ``unconstrained``, the paper's reference run, below every
bounded strategy that keeps the box; skipped when the runs carry no violation column):

- ``u_k``, ``s_k``: exact counts, the higher better (never a statistical tie);
- ``t_k`` with ``N_k >= MIN_PAIRED_CASES``: the paired differences ``d_c = tbar_k(A, c) -
  tbar_k(B, c)``, those with ``|d_c| > T / 2`` counted (``T`` the sample period; the times lie on
  its grid), are tested: Wilcoxon signed-rank when there are at least ``MIN_PAIRED_CASES`` of
  them, else the exact sign test, ``p = 1`` when there is none; the p-values of all pairs of
  variants at level ``k`` are Holm-corrected; ``A`` is better when the corrected ``p < ALPHA``
  and the median of the counted ``d_c`` is negative;
- ``t_k`` with ``N_k < MIN_PAIRED_CASES``: ``A`` is better when
  ``m_k(B) - m_k(A) > max(T, RELATIVE_TOLERANCE max(m_k(A), m_k(B)))``.

A level only one of the two has ranks the other last on its keys (both lacking it: tied).
``rank(A) = 1 + #{B : B beats A}``, so ties need not be transitive. Where the priority check was
not made (``disturbed_steps`` missing for a finished run of the point) ``u_k`` is unknown for
everyone and skipped. A direction error is no key: NaN (no motion of the task, no request) is
neither good nor bad; a frozen run (no command at any step while a task is unmet) is
unconverged already and named in the reasons.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import combinations

import numpy as np
import pandas as pd

from ..errors import ResultsError

#: Level of the paired test of times (after Holm's correction).
ALPHA = 0.05
#: Fewer common cases at a level: times compared by tolerance; fewer differing pairs: sign test.
MIN_PAIRED_CASES = 10
#: The relative part of the time tolerance, ``max(T, RELATIVE_TOLERANCE * larger median)``.
RELATIVE_TOLERANCE = 0.05

#: The rule in one line, for the reports' headings and the command line.
RULE = (
    "1 = best: the runs that kept the joint-velocity box, then per priority level in order, "
    "the runs never disturbed, then the converged runs (exact counts), then the charged "
    "convergence time (tied unless a paired test on "
    f">= {MIN_PAIRED_CASES} cases, or a tolerance of max(T, {RELATIVE_TOLERANCE * 100:g} %) on "
    "fewer, separates them); rank = 1 + the number of variants that beat it"
)
#: The tasks column of the priority check (the steps at which the task's level was disturbed)
#: and the runs column of a run that never moved.
DISTURBED, FROZEN = "disturbed_steps", "frozen"
#: The optional level column: an inequality of the level was violated beyond its envelope
#: (:mod:`~.inequality_metrics`; counted disturbed already above the lowest level).
VIOLATED = "inequality_violated"
#: The runs column of how far a command left its step's box, and the tolerance [rad/s or
#: m/s] within which a run kept the box (a solver's round-off, far below any real excursion).
BOUND, BOX_TOL = "max_bound_violation", 1e-6
#: The runs' smoothness columns a reason line quotes (when present), not keys of the verdict.
SMOOTHNESS = [("max_joint_acceleration", "max joint acceleration [rad/s^2]"),
              ("saturation_switches", "saturation switches")]  # fmt: skip
#: Columns the verdict reads (``frozen`` only when present).
VERDICT_INPUT = ["variant", "case", "priority", DISTURBED, "converged", "t", "failed"]
#: The per-level columns of the verdict's table, ``<key>_p<level>``.
LEVEL_KEYS = ["undisturbed", "success", "cases", "t_median_s"]


@dataclass(frozen=True)
class _Level:
    """One variant at one level: its cases, undisturbed runs (None: not checked), successes,
    charged times per case (sorted by case) and their median."""

    cases: int
    undisturbed: int | None
    successes: int
    times: pd.Series
    median: float
    violated: int = 0


def holm(p_values: Sequence[float]) -> np.ndarray:
    """Holm's step-down correction: with ``p_(1) <= ... <= p_(m)``, ``p_(i)`` becomes
    ``max_{j <= i} min(1, (m - j + 1) p_(j))``."""
    p = np.asarray(p_values, dtype=float)
    order = np.argsort(p, kind="stable")
    scaled = (p.size - np.arange(p.size)) * p[order]
    out = np.empty_like(p)
    out[order] = np.minimum(1.0, np.maximum.accumulate(scaled))
    return out


def paired_test(differences: np.ndarray, dt: float) -> tuple[float, str, float]:
    """The two-sided p-value of paired differences, the test's name and the median of the
    differences it counts (``|d| > dt / 2``; NaN when none)."""
    from scipy.stats import binomtest, wilcoxon  # 0.4 s to import: only where cases differ

    counted = differences[np.abs(differences) > dt / 2]
    if counted.size == 0:
        return 1.0, "no differing case", np.nan
    if counted.size < MIN_PAIRED_CASES:
        p = binomtest(int((counted < 0).sum()), counted.size).pvalue
        return float(p), "sign test", float(np.median(counted))
    return float(wilcoxon(counted).pvalue), "Wilcoxon", float(np.median(counted))


def time_tolerance(a: float, b: float, dt: float) -> float:
    """The tie band of two median times below :data:`MIN_PAIRED_CASES` cases."""
    return max(dt, RELATIVE_TOLERANCE * max(a, b))


def _time_wins(times: dict[str, pd.Series], dt: float) -> dict[tuple[str, str], str]:
    """(winner, loser) -> why, for the pairs of variants whose times at one level differ."""
    names = list(times)
    medians = {v: float(np.median(t)) for v, t in times.items()}
    cases = min((len(t) for t in times.values()), default=0)
    wins: dict[tuple[str, str], str] = {}
    pairs = list(combinations(names, 2))
    if cases >= MIN_PAIRED_CASES:
        tests = [paired_test((times[a] - times[b]).to_numpy(dtype=float), dt) for a, b in pairs]
        corrected = holm([p for p, _, _ in tests])
        for (a, b), (_, name, median), p in zip(pairs, tests, corrected, strict=True):
            if p < ALPHA and median != 0:
                winner, loser = (a, b) if median < 0 else (b, a)
                wins[winner, loser] = (f"slower, median {medians[loser]:.3g} s against "
                                       f"{medians[winner]:.3g} s ({name}, p = {p:.2g} after Holm"
                                       f" over {len(pairs)} pair(s))")  # fmt: skip
        return wins
    for a, b in pairs:
        band = time_tolerance(medians[a], medians[b], dt)
        if abs(medians[a] - medians[b]) > band:
            winner, loser = (a, b) if medians[a] < medians[b] else (b, a)
            wins[winner, loser] = (f"slower, median {medians[loser]:.3g} s against "
                                   f"{medians[winner]:.3g} s, beyond the {band:.3g} s "
                                   f"tolerance")  # fmt: skip
    return wins


def _levels(frame: pd.DataFrame, checked: bool) -> dict[int, dict[str, _Level]]:
    """Level -> variant -> its :class:`_Level` (the variants having that level)."""
    out: dict[int, dict[str, _Level]] = {}
    for (priority, variant), g in frame.groupby(["priority", "variant"], sort=True):
        g = g.sort_values("case")
        kept = (g[DISTURBED] == 0) & ~g["failed"]
        t = pd.Series(g["t"].to_numpy(dtype=float), index=g["case"].to_numpy())
        violated = int(g[VIOLATED].fillna(False).astype(bool).sum()) if VIOLATED in g else 0
        out.setdefault(int(priority), {})[str(variant)] = _Level(
            cases=len(g), undisturbed=int(kept.sum()) if checked else None,
            successes=int(g["converged"].sum()), times=t, median=float(np.median(t)),
            violated=violated,
        )  # fmt: skip
    return out


def _count_keys(level: _Level) -> list[tuple[int | None, str]]:
    """The exact-count keys of a level in order, each a count (higher better; None: unknown)
    and how it reads."""
    u, n = level.undisturbed, level.cases
    return [(u, "" if u is None else f"disturbed in {n - u}/{n} runs"),
            (level.successes, f"converged {level.successes}/{n}")]  # fmt: skip


def _decide(a: str, b: str, levels: dict[int, dict[str, _Level]],
            wins: dict[int, dict[tuple[str, str], str]]
            ) -> tuple[str, str, int, str] | None:  # fmt: skip
    """``(winner, loser, level, why)`` at the first key on which ``a`` and ``b`` are not
    tied, or None when they tie on every key."""
    for k, here in levels.items():
        la, lb = here.get(a), here.get(b)
        if la is None or lb is None:
            if la is not lb:
                winner, loser = (a, b) if lb is None else (b, a)
                return winner, loser, k, f"no result at priority {k}"
            continue
        for (ca, ta), (cb, tb) in zip(_count_keys(la), _count_keys(lb), strict=True):
            if ca is not None and cb is not None and ca != cb:
                return (a, b, k, f"{tb} ({a}: {ta})") if ca > cb else (b, a, k, f"{ta} ({b}: {tb})")
        for winner, loser in ((a, b), (b, a)):
            if (winner, loser) in wins[k]:
                return winner, loser, k, wins[k][winner, loser]
    return None


def _boxed(runs: pd.DataFrame, names: Sequence[str]) -> dict[str, int]:
    """Per variant, its finished runs whose commands stayed in every step's box
    (``max_bound_violation <= BOX_TOL``); empty when the runs carry no violation column."""
    if BOUND not in runs:
        return {}
    kept = (~runs["failed"]) & (runs[BOUND].astype(float) <= BOX_TOL)
    return {v: int(kept[runs["variant"] == v].sum()) for v in names}


def _summary(variant: str, levels: dict[int, dict[str, _Level]], runs: pd.DataFrame,
             checked: bool) -> list[str]:  # fmt: skip
    """The parts of a variant's reason line that describe its own runs."""
    parts = [] if checked else ["priority not checked"]
    for k, here in levels.items():
        level = here.get(variant)
        if level is None:
            parts.append(f"priority {k}: no result")
            continue
        n, u = level.cases, level.undisturbed
        kept = "" if u is None else f"undisturbed in {u}/{n}, "
        violated = (f", an inequality violated beyond its envelope in {level.violated}/{n}"
                    if level.violated else "")  # fmt: skip
        parts.append(f"priority {k}: {kept}converged {level.successes}/{n}, "
                     f"median {level.median:.3g} s{violated}")  # fmt: skip
    mine = runs[runs["variant"] == variant]
    if BOUND in mine and (mine[BOUND].astype(float) > BOX_TOL).any():
        out = mine[BOUND].astype(float)
        parts.insert(0, f"left the box in {int((out > BOX_TOL).sum())}/{len(mine)} runs "
                        f"(by up to {out.max():.3g})")  # fmt: skip
    failed = "failed (counted disturbed, unconverged)" if checked else "failed (unconverged)"
    for column, what in (("failed", failed), ("frozen", "frozen (no motion)")):
        count = int(mine[column].sum()) if column in mine else 0
        if count:
            parts.append(f"{what} in {count}/{len(mine)} runs")
    smooth = [(f"{np.nanmedian(mine[c]):.3g}", what) for c, what in SMOOTHNESS
              if c in mine and mine[c].notna().any()]  # fmt: skip
    if smooth:
        parts.append("smoothness " + ", ".join(f"{what} {v}" for v, what in smooth)
                     + (" (medians over runs)" if len(mine) > 1 else ""))  # fmt: skip
    return parts


def verdict(frame: pd.DataFrame, order: Sequence[str], dt: float) -> pd.DataFrame:
    """The ranking of the variants of one scenario point (the rule in the module docstring).

    Parameters
    ----------
    frame
        One row per (variant, case, priority level) of the compared cases, with the columns
        :data:`VERDICT_INPUT` (``disturbed_steps`` NA where not checked, ``t`` the charged time
        [s], ``failed`` the run's status not ``ok``) and, when known, the run's ``frozen``.
    order
        The variants in the scenario's order: the order of the rows among equal ranks.
    dt
        The sample period ``T`` [s] (0 when unknown).

    Returns
    -------
    DataFrame
        One row per variant: ``variant``, ``rank``, per level ``undisturbed_p{k}``,
        ``success_p{k}``, ``cases_p{k}`` (counts; ``undisturbed`` NA when not checked),
        ``t_median_s_p{k}``, then ``why``; sorted by rank, then ``order``.
    """
    missing = [c for c in VERDICT_INPUT if c not in frame]
    if missing:
        raise ResultsError(f"the verdict needs the columns {missing}")
    finished = frame[~frame["failed"]]
    checked = bool(len(frame)) and bool(finished[DISTURBED].notna().all())
    levels = _levels(frame, checked)
    names = [v for v in order if v in set(frame["variant"])]
    wins = {k: _time_wins({v: lv.times for v, lv in here.items()}, dt)
            for k, here in levels.items()}  # fmt: skip
    runs = frame.drop_duplicates(["variant", "case"])
    boxed = _boxed(runs, names)
    beaten: dict[str, list[tuple[str, int, str]]] = {v: [] for v in names}
    for a, b in combinations(names, 2):
        if boxed and boxed[a] != boxed[b]:  # the box before any level (see the docstring)
            winner, loser = (a, b) if boxed[a] > boxed[b] else (b, a)
            n = int((runs["variant"] == loser).sum())
            beaten[loser].append((winner, 0, f"left the joint-velocity box in "
                                             f"{n - boxed[loser]}/{n} runs"))  # fmt: skip
            continue
        decided = _decide(a, b, levels, wins)
        if decided is not None:
            winner, loser, k, why = decided
            beaten[loser].append((winner, k, why))
    rank = {v: 1 + len(beaten[v]) for v in names}
    rows = []
    for v in names:
        row: dict[str, object] = {"variant": v, "rank": rank[v]}
        for k, here in levels.items():
            level = here.get(v)
            row[f"undisturbed_p{k}"] = None if level is None else level.undisturbed
            row[f"success_p{k}"] = None if level is None else level.successes
            row[f"cases_p{k}"] = None if level is None else level.cases
            row[f"t_median_s_p{k}"] = np.nan if level is None else level.median
        parts = _summary(v, levels, runs, checked)
        if beaten[v]:
            winner, k, why = min(beaten[v], key=lambda e: (rank[e[0]], names.index(e[0])))
            parts.append(f"behind {winner}: {why}" if k == 0
                         else f"behind {winner} at priority {k}: {why}")  # fmt: skip
        row["why"] = "; ".join(parts)
        rows.append(row)
    if not rows:  # no finished task row at this point
        return pd.DataFrame(columns=["variant", "rank", "why"])
    out = pd.DataFrame(rows)
    counts = [f"{key}_p{k}" for k in levels for key in LEVEL_KEYS[:3]]
    out = out.astype(dict.fromkeys(counts, "Int64"))
    return out.sort_values("rank", kind="stable", ignore_index=True)
