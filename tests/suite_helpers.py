"""Helpers of the suite tests: a small random-suite file and a probe strategy.

The probe is used through the registry's ad hoc spec :data:`PROBE` (``file.py:Class``), so spawned
workers load it too. It acts like ``clip``, appends the fingerprint ``round(sum(q0), 9)`` of each
run it starts to a log file (a counter of computed runs, shared by processes), and misbehaves on
the case whose fingerprint is ``fail_q0_sum``: ``mode="raise"`` raises RuntimeError,
``"interrupt"`` raises KeyboardInterrupt itself (a plugin's fault, not the user's),
``"sigint"`` sends SIGINT to the process ``pid`` (the user's Ctrl-C) and waits for it to stop the
run, ``"badresult"`` returns a dict and ``"sysexit"`` raises SystemExit in its fourth step,
``"exit"`` kills its process (``os._exit``), ``"exit_once"`` deletes the trigger file, then
kills its process (so a retry succeeds), ``"hang"`` sleeps 60 s in its fourth step (a stalled
plugin). With ``trigger`` it misbehaves only while that file exists.
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

from hqp_compare import StepProblem, StepResult, Strategy, get_strategy

PROBE = f"{Path(__file__).resolve()}:Probe"

#: A fast suite: short horizon, small arms, every task kind, both target and limit kinds.
RANDOM_TOML = """\
[scenario]
name = "tiny"

[simulation]
dt = 0.001
horizon = {horizon}
tolerance = 1e-3
priority_check = {priority_check}

[random]
count = {count}
seed = {seed}

[random.robot]
links = [5, 7]
link_length = [0.3, 1.0]
singular_margin = 0.02

[random.tasks]
pool = ["ee_position", "ee_orientation", "point_position"]
levels = [1, 3]
gain = [10.0, 100.0]

[random.targets]
displacement = 0.5
conflicting = 0.4

[random.limits]
magnitude = [1.0, 5.0]
asymmetric = 0.5
{strategies}"""


def strategies_toml(*entries: tuple[str, str, dict]) -> str:
    """``[[strategies]]`` entries from (name, label, params)."""
    out = []
    for name, label, params in entries:
        out.append(f'\n[[strategies]]\nname = "{name}"\nlabel = "{label}"\n')
        if params:
            items = ", ".join(f"{k} = {_toml_value(v)}" for k, v in params.items())
            out.append(f"params = {{ {items} }}\n")
    return "".join(out)


def _toml_value(v) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return repr(v)


def write_suite(
    path: Path,
    strategies: str | None = None,
    count: int = 6,
    seed: int = 7,
    horizon: float = 0.05,
    priority_check: bool = False,
) -> Path:
    """Write the tiny suite (default strategies: clip and alpha) to ``path``; the priority
    check is off by default (the probe counts its runs by their solves, and twins solve too)."""
    if strategies is None:
        strategies = strategies_toml(("clip", "clip", {}), ("alpha", "alpha", {}))
    path.write_text(RANDOM_TOML.format(horizon=horizon, count=count, seed=seed,
                                       strategies=strategies,
                                       priority_check=str(priority_check).lower()))  # fmt: skip
    return path


def write_sweep(path: Path, sweep: str, **suite) -> Path:
    """The tiny suite of :func:`write_suite` with a ``[sweep]`` (TOML text) appended."""
    write_suite(path, **suite)
    path.write_text(path.read_text() + "\n" + sweep)
    return path


def fingerprint(q0) -> float:
    """The probe's key of a case: ``round(sum(q0), 9)``."""
    return round(float(sum(q0)), 9)


def log_lines(path: Path) -> list[str]:
    return path.read_text().split() if path.exists() else []


#: The probe's ways to misbehave.
MODES = ("raise", "interrupt", "sigint", "badresult", "sysexit", "exit", "exit_once", "hang")


class Probe(Strategy):
    """``clip`` that logs every run and misbehaves on one case (see the module docstring)."""

    name = "probe"
    description = "test probe: clip, logging runs, failing on one case"

    def __init__(
        self,
        log: str = "",
        fail_q0_sum: float | None = None,
        mode: str = "raise",
        trigger: str = "",
        pid: int = 0,
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        self.log, self.fail, self.mode, self.trigger = log, fail_q0_sum, mode, trigger
        self.pid = pid
        self.inner = get_strategy("clip")
        self.first = True
        self.steps = 0
        self.armed = False

    def reset(self) -> None:
        self.first = True
        self.steps = 0
        self.armed = False

    def solve(self, problem: StepProblem) -> StepResult:
        if self.first:
            self.first = False
            key = fingerprint(problem.q)
            if self.log:
                with open(self.log, "a") as fh:
                    fh.write(f"{key!r}\n")
            armed = not self.trigger or Path(self.trigger).exists()
            self.armed = armed and self.fail is not None and abs(key - self.fail) < 1e-9
            if self.armed and self.mode == "raise":
                raise RuntimeError("probe failure on purpose")
            if self.armed and self.mode == "interrupt":
                raise KeyboardInterrupt
            if self.armed and self.mode == "sigint":
                os.kill(self.pid, signal.SIGINT)
                time.sleep(5)  # the suite stops this run meanwhile
            if self.armed and self.mode == "exit":
                os._exit(3)
            if self.armed and self.mode == "exit_once":
                Path(self.trigger).unlink()
                os._exit(3)
        if self.armed and self.mode == "hang" and self.steps == 3:
            time.sleep(60)
        if self.armed and self.mode == "badresult" and self.steps == 3:
            return {"qdot": problem.q}  # type: ignore[return-value]
        if self.armed and self.mode == "sysexit" and self.steps == 3:
            raise SystemExit(4)
        self.steps += 1
        return self.inner.solve(problem)
