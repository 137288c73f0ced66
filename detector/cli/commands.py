"""The ``collision-testbed`` command line: its parser (one builder per subcommand, in
:mod:`detector.cli.subcommands`) and :func:`main`; the process plumbing is :mod:`detector.cli.process`."""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Sequence

import numpy as np

from detector.cli.console import Progress
from detector.cli.process import EXIT_BAD_INPUT, EXIT_BROKEN_PHYSICS, run_command
from detector.cli.subcommands import bench_command, calibrate, check, params, robots, run, scenarios, sweep

# Progress is imported from here by experiments/paper_gains.py; the exit codes by scripts that test them.
__all__ = ["main", "Progress", "EXIT_BAD_INPUT", "EXIT_BROKEN_PHYSICS"]


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="collision-testbed",
        description="MuJoCo testbed for model-based collision detection with an adaptive momentum residual.",
        epilog="Exit status: 0 done; 1 a sweep whose every point failed; 2 a refused input (flag, file, key or "
        "value, or a user's Python detector that misbehaved) or an output that cannot be written; 3 the "
        "physics broke during an episode (a MuJoCo warning such as BADQACC, or a non-finite state): no result "
        "is written.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    for command in (run, calibrate, scenarios, sweep, bench_command, check, params, robots):
        command.add(sub)
    return parser


_NEGATIVE = re.compile(r"-\.?\d")
"""A value that begins like a negative number (``-1,0,0``, ``-0.2,0.2``, ``-.5``): never an option here."""


def _value_flags(parser: argparse.ArgumentParser) -> set[str]:
    """Every option string, of the parser and its subcommands, that takes a value."""
    flags: set[str] = set()
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                flags |= _value_flags(sub)
        elif action.option_strings and action.nargs != 0:
            flags.update(action.option_strings)
    return flags


def _join_negative_values(parser: argparse.ArgumentParser, argv: Sequence[str]) -> list[str]:
    """``--flag -1,0,0`` as ``--flag=-1,0,0``: argparse takes a value that begins with ``-`` for an option
    unless it is a single plain number, so comma lists and ranges of negative numbers would be refused."""
    flags = _value_flags(parser)
    out: list[str] = []
    args = list(argv)
    i = 0
    while i < len(args):
        arg = args[i]
        if arg == "--":
            out.extend(args[i:])
            break
        if arg in flags and i + 1 < len(args) and _NEGATIVE.match(args[i + 1]):
            out.append(f"{arg}={args[i + 1]}")
            i += 2
            continue
        out.append(arg)
        i += 1
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``collision-testbed``; returns the exit code (:func:`detector.cli.process.run_command`)."""
    parser = _parser()
    argv = _join_negative_values(parser, sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    args.argv = argv
    np.set_printoptions(precision=4, suppress=True)
    return run_command(args.func, args)
