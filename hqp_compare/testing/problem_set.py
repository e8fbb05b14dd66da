"""The problems the contract solves: seeded random ones, then every degenerate case."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..problem import StepProblem
from .problem_generators import degenerate_problems, mixed_problem

#: Random problems per check unless told otherwise.
DEFAULT_BUDGET = 20
#: Seed of the random problems.
DEFAULT_SEED = 20090512

#: Prefix of the ids of the random problems (``random-0``, ``random-1``, ...).
RANDOM_PREFIX = "random-"


@dataclass(frozen=True)
class ContractProblem:
    """A named step problem of the contract suite.

    Attributes
    ----------
    id
        Stable name, e.g. ``"random-7"`` or ``"zero-columns"``, used in failure messages.
    problem
        The problem (validated, with ``q``, ``dt``, ``errors``, ``gains`` and ``names`` set).
    note
        What is special about it.
    """

    id: str
    problem: StepProblem
    note: str = ""

    @property
    def random(self) -> bool:
        """True for the seeded random problems, False for the degenerate cases."""
        return self.id.startswith(RANDOM_PREFIX)

    @property
    def still(self) -> bool:
        """True when every task asks for zero velocity."""
        return all(not np.any(v) for v in self.problem.velocities)

    def describe(self) -> str:
        """``problem '<id>' (n=.., task rows [..], <note>)``, for failure messages."""
        dims = [J.shape[0] for J in self.problem.jacobians]
        note = f", {self.note}" if self.note else ""
        return f"problem {self.id!r} (n={self.problem.n}, task rows {dims}{note})"


def contract_problems(
    budget: int = DEFAULT_BUDGET, seed: int = DEFAULT_SEED
) -> list[ContractProblem]:
    """All the problems the suite solves: ``budget`` random ones, then the degenerate cases.

    Random problem ``random-i`` is :func:`~.problem_generators.mixed_problem` drawn
    from ``default_rng([seed, i])``: it depends only on ``(seed, i)``, so a smaller budget gives
    a prefix of the same list. The degenerate cases are
    :func:`~hqp_compare.testing.problem_generators.degenerate_problems` of ``seed``.
    """
    out = []
    for i in range(budget):
        problem, note = mixed_problem(np.random.default_rng([seed, i]))
        out.append(ContractProblem(f"{RANDOM_PREFIX}{i}", problem, note))
    out.extend(ContractProblem(c.name, c.problem, c.note) for c in degenerate_problems(seed))
    return out
