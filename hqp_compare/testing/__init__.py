"""Contract tests any strategy can run against itself (built-ins and plugins alike).

A strategy is a promise about what it returns for every :class:`~hqp_compare.StepProblem`; the
contract checks that promise on seeded random problems and on a fixed set of degenerate ones::

    from hqp_compare.testing import check_strategy

    check_strategy(MyStrategy)                  # a class (called with the parameters below)
    check_strategy("alpha", damping=0.05)       # a registry name or 'file.py:Class' spec
    check_strategy(lambda: MyStrategy(gain=2))  # any factory returning a fresh instance

:func:`check_strategy` runs every check and raises :class:`ContractError` (an AssertionError,
so pytest shows it as a plain failure) listing each broken promise with the problem that
broke it; without failures it returns a :class:`ContractReport`. For one pytest test per check::

    import pytest
    from hqp_compare.testing import contract_cases

    @pytest.mark.parametrize("case", contract_cases(), ids=str)
    def test_contract(case):
        case.run(MyStrategy)

The checks (see :func:`contract_cases` for what each one means) are

==================  ===========================================================================
``interface``       class attributes have the right types, ``params()`` is a dict, repr works
``outputs``         a StepResult with ``qdot`` of shape ``(n,)``, finite, ``scales`` None or
                    ``(p,)`` in ``[0, 1]``, and the problem's arrays left unmodified
``bounds``          ``lower <= qdot <= upper`` (only for ``respects_bounds = True``)
``deterministic``   the same problem solved twice, or by a fresh instance, gives the same qdot
``reset``           after ``reset()`` a sequence of steps gives the same commands again
``priority``        adding lower tasks never worsens a higher task's residual
                    (only for ``strict_priority = True``)
``standing-still``  with every ``v_k = 0``, every task stays still: ``J_k qdot = 0``
``degenerate``      rank-deficient Jacobians, zero columns, tiny and huge velocities, more rows
                    than joints: no exception, and the ``outputs`` and ``bounds`` checks hold
``params``          ``type(s)(**s.params())`` rebuilds an equivalent strategy (manifests rely
                    on it to describe a run)
==================  ===========================================================================

Problems are generated from a seed, so a failure names a problem that
``contract_problems(budget, seed)`` rebuilds exactly. ``budget`` is the number of random
problems (degenerate ones are always all used): lower it for slow strategies.

For tests of your own, :func:`random_problems` and :func:`degenerate_problems` are the
package's problem generators (:mod:`hqp_compare.testing.problem_generators`), and
:func:`isolated_registry` undoes the strategies registered (or plugins loaded) in a block.

The modules: :mod:`.problem_set` (the problems), :mod:`.subject` (the strategy under test),
:mod:`.checks` (the nine checks), :mod:`.cases` (their names and meanings), :mod:`.report`
(the outcome and its message), :mod:`.contract` (running them all).
"""

from ..errors import ContractError
from ..strategies.registry import isolated_registry
from .cases import ContractCase, contract_cases
from .contract import check_strategy, run_contract
from .problem_generators import degenerate_problems, random_problems
from .problem_set import DEFAULT_BUDGET, DEFAULT_SEED, ContractProblem, contract_problems
from .report import ContractReport

__all__ = [
    "DEFAULT_BUDGET",
    "DEFAULT_SEED",
    "ContractCase",
    "ContractError",
    "ContractProblem",
    "ContractReport",
    "check_strategy",
    "contract_cases",
    "contract_problems",
    "degenerate_problems",
    "isolated_registry",
    "random_problems",
    "run_contract",
]
