"""``collision-testbed params``: the base parameters of an arm as a Markdown table."""

from __future__ import annotations

import argparse

from detector.cli.scenario_args import ROBOT_HELP
from detector.model.dynamics import AnalyticModel

__all__ = ["add", "command"]


def command(args: argparse.Namespace) -> int:
    from detector.robot.registry import load_robot

    name = getattr(args, "robot", "arm3r")
    model = AnalyticModel(load_robot(name))
    base = model.base
    x = model.parameters()
    whose = "the paper's arm" if name == "arm3r" else f"{name} ({model.n} joints)"
    print(f"{base.size} base parameters of {whose} (X of eq. 2.3):\n")
    print("| k | name | definition | value |")
    print("|---|---|---|---|")
    for k, (definition, value) in enumerate(zip(base.definitions(), x, strict=True)):
        name, expr = definition.split(" = ", 1)
        print(f"| {k + 1} | `{name}` | `{expr}` | {value:.6g} |")
    return 0


def add(sub: argparse._SubParsersAction) -> None:
    """The ``params`` subcommand and its flags."""
    params = sub.add_parser(
        "params",
        help="print the base parameters of the paper's arm as a Markdown table",
        description="Print the base parameters X of eq. 2.3 (found by QR of the regressor) for the paper's "
        "arm: name, definition in terms of the links' inertial parameters and friction, and value.",
    )
    params.add_argument("--robot", default="arm3r", metavar="NAME", help=ROBOT_HELP)
    params.set_defaults(func=command)
