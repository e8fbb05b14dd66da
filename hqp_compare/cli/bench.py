"""``hqp-compare bench``: time every strategy's step on the paper case, larger arms and robots."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from ..errors import RobotError, UsageError

#: The most timed (and warm-up) steps of one measurement: a million steps of the slowest
#: strategy already take hours.
MAX_STEPS = 1_000_000
#: The most rounds of a bench (each a whole measurement of every strategy).
MAX_ROUNDS = 100


def add_parser(sub) -> None:
    p = sub.add_parser(
        "bench",
        help="benchmark step times (strategy alone and whole simulated step)",
        description="Median, p95 and p99 step time of each strategy on the paper case, on "
        "random arms of n joints (4 tasks) and on URDF robots (--robots), warm-up "
        "discarded; on the robots also the robot side of the step (kinematics, every task's "
        "error and Jacobian, position box), and the installed peers (pink; placo with "
        "--peer-python) on the same problems. Prints the tables; with --out also writes "
        "bench.csv, growth.csv, bench.md and manifest.json.",
    )
    p.add_argument("--strategies", help="comma-separated names (default: all registered "
                   "but the slow cvxpy oracle)")  # fmt: skip
    p.add_argument("--sizes", default="6,12,24,48", help="arm sizes (default 6,12,24,48)")
    p.add_argument("--robots", default="panda,talos",
                   help="URDF robot cases: panda, talos (the default), any example-robot-data "
                   "robot (tip pose > posture) or a path to a .urdf file; '' for none")  # fmt: skip
    p.add_argument("--peers", default=None,
                   help="other libraries timed on the robot cases beside ours, on the same "
                   "problems (default: every known peer, skipped with one line when not "
                   "installed: pink, placo); '' for none")  # fmt: skip
    p.add_argument("--peer-python", type=Path, metavar="PATH",
                   help="the Python of an environment holding the peers that pin another "
                   "pinocchio than ours (placo), e.g. /tmp/placo-venv/bin/python")  # fmt: skip
    p.add_argument("--scenario", type=Path, default=Path("scenarios/paper.toml"),
                   help="the paper scenario file (default scenarios/paper.toml)")  # fmt: skip
    p.add_argument("--steps", type=int, default=500, help="timed steps per measurement")
    p.add_argument("--warmup", type=int, default=50, help="discarded first steps")
    p.add_argument("--rounds", type=int, default=1,
                   help="measure everything this many times, the strategies in turn in each "
                   "round, and report each cell's median over the rounds (a burst of load "
                   "on the machine then moves one round, not the cell)")  # fmt: skip
    p.add_argument("--out", type=Path, help="folder for the CSV, Markdown and manifest")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..bench.benchmark import (
        ORACLES,
        growth_table,
        robot_side_table,
        run_benchmark,
        targets_table,
    )
    from ..bench.peers import PEERS, peer_module
    from ..bench.robots import ROBOT_CASES, robot_case
    from ..kernels import backend as compiled
    from ..provenance.versions import package_versions
    from ..reporting import build_manifest, markdown_table, write_manifest
    from ..reporting.manifest import machine
    from ..scenario import load_scenario
    from ..scenario.random_suite import MAX_LINKS
    from ..storage import atomic_write, atomic_write_text, check_output_kind, writable_folder
    from ..strategies import available_strategies, get_strategy
    from . import comma_list

    if args.steps < 10 or args.warmup < 0:
        raise UsageError("--steps must be >= 10 and --warmup >= 0")
    if not 1 <= args.rounds <= MAX_ROUNDS:
        raise UsageError(f"--rounds must be between 1 and {MAX_ROUNDS}, got {args.rounds}")
    if args.steps > MAX_STEPS or args.warmup > MAX_STEPS:
        raise UsageError(f"--steps and --warmup must be at most {MAX_STEPS:,} (a million steps "
                         "of the slowest strategy take hours)")  # fmt: skip
    try:
        sizes = tuple(int(s) for s in args.sizes.split(",") if s)
    except ValueError:
        text = args.sizes if len(args.sizes) <= 40 else args.sizes[:40] + "..."
        raise UsageError(f"--sizes must be comma-separated integers, got {text!r}") from None
    if any(n < 3 for n in sizes):
        raise UsageError("--sizes: every arm needs at least 3 joints (4 tasks)")
    if any(n > MAX_LINKS for n in sizes):
        raise UsageError(f"--sizes: at most {MAX_LINKS:,} joints per arm (its matrices grow as "
                         "the square of its joints: 100,000 joints take 74 GiB each)")  # fmt: skip
    robots = []
    for name in (r for r in args.robots.split(",") if r):  # before the timings, not after
        try:
            robots.append(robot_case(name))
        except RobotError as exc:
            raise UsageError(f"--robots {name!r}: not a named case ({', '.join(ROBOT_CASES)}) "
                             f"nor a .urdf file: {exc}") from None  # fmt: skip
    names = (comma_list(args.strategies, "--strategies")
             or [s for s in available_strategies() if s not in ORACLES])  # fmt: skip
    for name in names:  # unknown names fail now, not after the other timings
        get_strategy(name)
    if args.peer_python is not None:  # read by the peers in environments of their own
        from ..bench.peers.placo import PYTHON_VARIABLE

        os.environ[PYTHON_VARIABLE] = str(args.peer_python)
    peers = list(PEERS) if args.peers is None else [p for p in args.peers.split(",") if p]
    unknown = [p for p in peers if p not in PEERS]
    if unknown:
        raise UsageError(f"--peers {','.join(unknown)!r}: not a known peer ({', '.join(PEERS)})")
    paper = load_scenario(args.scenario).cases[0]
    if args.out:
        writable_folder(args.out)  # before the timings, not after
        check_output_kind(args.out, bench=True)

    def progress(case: str, name: str) -> None:
        print(f"  timing {name} on {case} ...", file=sys.stderr, flush=True)

    # the machine's load when the timing starts (shared machines: read the numbers with it)
    load = "/".join(f"{x:.2f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "?"
    skips: dict[tuple[str, str], list[str]] = {}

    def skipped(peer: str, case: str, reason: str) -> None:
        skips.setdefault((peer, reason), []).append(case)

    table = run_benchmark(names, paper, sizes, args.steps, args.warmup, progress, robots,
                          peers, skipped, rounds=args.rounds)  # fmt: skip
    timed = sorted(set(table.loc[table["peer"], "strategy"]))
    peer_lines = [f"peer {p} {peer_module(p).version()}: timed on "
                  f"{', '.join(table.loc[table['strategy'] == p, 'case'])}"
                  for p in timed]  # fmt: skip
    peer_lines += [f"peer {p} skipped on {', '.join(cases)}: {reason}"
                   for (p, reason), cases in skips.items()]  # fmt: skip
    growth = growth_table(table)
    robot_side = robot_side_table(table)
    targets = targets_table(table)
    m, v = machine(), package_versions()
    backend = compiled.get_backend()
    numba_version = compiled.numba.__version__ if compiled.NUMBA_AVAILABLE else "absent"
    header = (f"machine: {m['cpu']}, {m['cores']} cores, load average {load} (1/5/15 min) at "
              f"the start; python {v['python']}, numpy {v['numpy']}, numba {numba_version}, "
              f"qpsolvers {v['qpsolvers']}, daqp {v['daqp']}; backend {backend}; "
              f"{args.steps} timed steps after {args.warmup} warm-up"
              + (f"; each cell the median of {args.rounds} rounds" if args.rounds > 1 else ""))
    if peer_lines:
        header += "\n\n" + "\n".join(f"- {line}" for line in peer_lines)
    step_times = table.drop(columns=[c for c in table if c.startswith("robot_")])
    if not timed:
        step_times = step_times.drop(columns=["peer", "peer_max_diff"])
    sections = [
        ("Step times [us] (strategy alone, and whole simulated step)", step_times),
        ("Growth of the median strategy step from the smallest to the largest arm", growth),
        ("Robot side [us] (kinematics, every task's error and Jacobian, position box; replayed "
         "on each run's configurations)", robot_side),
        ("Targets", targets),
    ]  # fmt: skip
    sections = [(title, frame) for title, frame in sections if not frame.empty]
    # times [us] to 0.1; a peer's agreement with its twin [rad/s] in scientific notation
    text = "\n\n".join(
        f"## {title}\n\n"
        + markdown_table(frame, [".1e" if c == "peer_max_diff" else ".1f" for c in frame])
        for title, frame in sections
    )
    print(header + "\n\n" + text)
    if args.out:
        atomic_write(args.out / "bench.csv", lambda tmp: table.to_csv(tmp, index=False))
        atomic_write(args.out / "growth.csv", lambda tmp: growth.to_csv(tmp, index=False))
        atomic_write_text(args.out / "bench.md", f"# hqp_compare benchmark\n\n{header}\n\n{text}\n")
        write_manifest(args.out, build_manifest(None, strategies=names, sizes=sizes,
                                                robots=[r.id for r in robots],
                                                peers=timed,
                                                steps=args.steps,
                                                warmup=args.warmup,
                                                rounds=args.rounds,
                                                backend=backend, load_average=load))  # fmt: skip
    return 0
