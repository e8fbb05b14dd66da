"""Time limits of a run, and the check of a heartbeat against them (both executors)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Limits:
    """Time limits of one run [s] (None: unlimited)."""

    run_timeout: float | None = None
    step_timeout: float | None = None

    @property
    def any(self) -> bool:
        return self.run_timeout is not None or self.step_timeout is not None

    def overdue(
        self, now: float, run_start: float, step_start: float, step: int
    ) -> tuple[str, int] | None:
        """``(why, step)`` if a run with this heartbeat (``time.monotonic`` seconds) is over
        a limit at ``now``, else None."""
        if self.run_timeout is not None and now - run_start > self.run_timeout:
            return f"run exceeded --run-timeout {self.run_timeout:g} s at step {step}", step
        if self.step_timeout is not None and now - step_start > self.step_timeout:
            return f"step {step} exceeded --step-timeout {self.step_timeout:g} s", step
        return None


#: No time limit.
NO_LIMITS = Limits()
