"""``collision-testbed bench``: the timings of :mod:`detector.cli.bench`, printed."""

from __future__ import annotations

import argparse
import json

from detector.cli.console import compile_notice
from detector.cli.scenario_args import ROBOT_HELP, count

__all__ = ["add", "command"]


def command(args: argparse.Namespace) -> int:
    from detector.cli.bench import run_bench

    compile_notice()
    workers = tuple(int(w) for w in args.workers.split(",")) if args.workers else None
    say = None if args.json else print
    figures = run_bench(repeats=args.repeats, workers=workers, out=say, robot=args.robot)
    if args.json:
        print(json.dumps(figures, indent=2))
    else:
        print(
            f"machine: {figures['machine']['cpu']}, {figures['machine']['cores']} cores, Python "
            f"{figures['machine']['python']}; medians of {args.repeats} repetitions"
        )
    return 0


def add(sub: argparse._SubParsersAction) -> None:
    """The ``bench`` subcommand and its flags."""
    bench = sub.add_parser(
        "bench",
        help="time the step loop against MuJoCo itself, each detector's update, the recording and sweeps",
        description="Prints, measured in this process: (a) 40000 mj_step from Python, (b) the full paper episode "
        "with all detectors, (c) their ratio, (d) the median cost of each detector's update and of the controller, "
        "(e) writing the Rerun recording and the figures, (f) sweep throughput on 1 and on all cores. Medians of "
        "--repeats repetitions; the first (loading or compiling) episode apart.",
    )
    bench.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    bench.add_argument("--repeats", type=count, default=5, help="repetitions of each timing (default 5)")
    bench.add_argument("--workers", metavar="N,M", help="worker counts for the sweep throughput (default 1 and all)")
    bench.add_argument("--robot", metavar="NAME", default="arm3r", help=ROBOT_HELP)
    bench.set_defaults(func=command)
