"""``hqp-compare verify``: per-level task residuals of strategies against the hqp-cvxpy oracle."""

from __future__ import annotations

import argparse
import math
import sys
from functools import partial
from pathlib import Path

from ..errors import UsageError


def add_parser(sub) -> None:
    from ..testing.problem_generators import INEQUALITY_KINDS, KINDS
    from ..testing.verification import GAP_TOL, ORACLE

    p = sub.add_parser(
        "verify",
        help="compare per-level task residuals with the hqp-cvxpy oracle on random problems",
        description="Solve N seeded random step problems (degenerate kinds included) with each "
        "strategy and with the oracle, and print per strategy and level the lexicographic gap "
        "||J_k qdot - v_k|| - ||J_k qdot_oracle - v_k|| (max and median), how often the level "
        "is the first to be worse or better than the oracle's, failed steps and bound "
        "violations.",
    )
    p.add_argument("--problems", type=int, default=100, metavar="N",
                   help="number of random problems (default 100)")  # fmt: skip
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed (default 0)")
    p.add_argument("--strategies", metavar="A,B",
                   help="comma-separated strategy names or specs (default: all registered "
                   "but the oracle)")  # fmt: skip
    p.add_argument("--oracle", default=ORACLE, help=f"reference strategy (default {ORACLE})")
    p.add_argument("--kinds", metavar="K,L",
                   help=f"problem kinds to use (default all: {', '.join(KINDS)}; with "
                   f"inequality rows: {', '.join(INEQUALITY_KINDS)})")  # fmt: skip
    p.add_argument("--tolerance", type=float, default=GAP_TOL,
                   help=f"relative gap counted as a difference (default {GAP_TOL:g})")  # fmt: skip
    p.add_argument("--csv", type=Path, help="also write the table to this CSV file")
    p.set_defaults(func=run)


#: The most random problems one ``verify`` solves (they are all generated first).
MAX_PROBLEMS = 100_000


def run(args: argparse.Namespace) -> int:
    from ..reporting import markdown_table
    from ..storage import atomic_write, writable_file
    from ..testing.problem_generators import ALL_KINDS, KINDS
    from ..testing.verification import verify
    from . import comma_list

    if not 1 <= args.problems <= MAX_PROBLEMS:
        raise UsageError(f"--problems must be between 1 and {MAX_PROBLEMS}, got {args.problems}")
    if not 0 < args.tolerance < math.inf:
        raise UsageError(f"--tolerance must be a finite number > 0, got {args.tolerance}")
    if args.seed < 0:
        raise UsageError(f"--seed must be an integer >= 0, got {args.seed}")
    if args.csv:
        writable_file(args.csv, "--csv")  # before the solves, not after
    names = comma_list(args.strategies, "--strategies")
    kinds = comma_list(args.kinds, "--kinds") or list(KINDS)
    unknown = [k for k in kinds if k not in ALL_KINDS]
    if unknown:
        raise UsageError(f"--kinds: unknown kinds {unknown}; choose from {', '.join(ALL_KINDS)}")

    def progress(name: str) -> None:
        print(f"  verifying {name} ...", file=sys.stderr, flush=True)

    table = verify(names, args.problems, args.seed, args.oracle, kinds, args.tolerance,
                   progress)  # fmt: skip
    print(f"lexicographic gaps to {args.oracle} on {args.problems} random problems "
          f"(seed {args.seed}); gap = residual - oracle residual, per level\n")  # fmt: skip
    print(markdown_table(table, ".3g"))
    if args.csv:
        atomic_write(args.csv, partial(table.to_csv, index=False))
    return 0
