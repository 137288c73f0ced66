"""``collision-testbed scenarios``: the built-in scenarios, one line each."""

from __future__ import annotations

import argparse

from detector.io.scenario import builtin_scenarios

__all__ = ["add", "command"]


def command(args: argparse.Namespace) -> int:
    scenarios = builtin_scenarios()
    width = max(len(n) for n in scenarios)
    for name, scenario in scenarios.items():
        print(f"{name:<{width}}  {scenario.description}")
    return 0


def add(sub: argparse._SubParsersAction) -> None:
    """The ``scenarios`` subcommand."""
    scen = sub.add_parser(
        "scenarios",
        help="list the built-in scenarios",
        description="List the built-in scenarios (shipped with the package) by name, with one line on each; "
        "`run NAME` runs one, and a .toml file of your own is run with `run FILE.toml`.",
    )
    scen.set_defaults(func=command)
