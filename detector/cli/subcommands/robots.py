"""``collision-testbed robots``: the robots ``--robot NAME`` knows."""

from __future__ import annotations

import argparse

from detector.model.dynamics import as_serial_arm

__all__ = ["add", "command"]


def command(args: argparse.Namespace) -> int:
    """The built-in robots: name, joint count and source (the described ones when their data is installed)."""
    from detector.robot.registry import DESCRIBED_ROBOTS, INSTALL_HINT, MAX_CHAIN, ROBOTS, load_robot, robots_directory

    rows = [("arm3r", "3", ROBOTS["arm3r"])]
    rows.append(("chainN", f"1-{MAX_CHAIN}", "random_chain(N, seed=N): a seeded DH chain of N joints"))
    installed = robots_directory() is not None
    for name, entry in DESCRIBED_ROBOTS.items():
        if installed:
            arm = as_serial_arm(load_robot(name))
            rows.append((name, str(arm.n), arm.source))
        else:
            rows.append((name, "-", f"example-robot-data {entry.file} (not installed: {INSTALL_HINT})"))
    width = max(len(r[0]) for r in rows)
    print(f"{'name':<{width}}  joints  source")
    for name, n, source in rows:
        print(f"{name:<{width}}  {n:>6}  {source}")
    print("or the path of an MJCF or URDF file of a serial arm, simulated as the file describes it (docs/robots.md)")
    return 0


def add(sub: argparse._SubParsersAction) -> None:
    """The ``robots`` subcommand."""
    robots = sub.add_parser(
        "robots",
        help="list the built-in robots with their joint count and source",
        description="List the robots --robot NAME knows: the paper's arm, the seeded DH chains, and ur5, panda "
        "and xarm7 when example-robot-data is installed (pip install 'collision-testbed[robots]').",
    )
    robots.set_defaults(func=command)
