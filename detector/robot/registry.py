"""The built-in robots by name: the paper's 3R and generic DH chains of any size.

``arm3r`` is the paper's elbow arm (Tables 1-2). ``chainN`` (N = 1 to 12) is :func:`random_chain` of N
joints with seed N: a generic chain that is neither the paper's nor degenerate, for trying the detectors
on 6 and 7 joints without a robot description at hand.
"""

from __future__ import annotations

import re

from detector.exceptions import InvalidParameterError
from detector.robot.arm import ArmParams, random_chain
from detector.robot.description import SerialArm

__all__ = ["ROBOTS", "load_robot", "robot_names"]

ROBOTS = {"arm3r": "the paper's 3R elbow arm (Tables 1-2)", "chainN": "a seeded DH chain of N = 1 to 12 joints"}
"""The names :func:`load_robot` knows, with what each is."""

_CHAIN = re.compile(r"chain(\d+)")
MAX_CHAIN = 12


def robot_names() -> list[str]:
    """The names a user can give, with the chains written out as examples."""
    return ["arm3r", "chain6", "chain7"]


def load_robot(name: str) -> ArmParams | SerialArm:
    """The robot called ``name`` (see :data:`ROBOTS`).

    Raises:
        InvalidParameterError: an unknown name, naming the known ones.
    """
    if name == "arm3r":
        return ArmParams()
    match = _CHAIN.fullmatch(name)
    if match and 1 <= int(match.group(1)) <= MAX_CHAIN:
        n = int(match.group(1))
        return random_chain(n, seed=n)
    raise InvalidParameterError(
        f"unknown robot {name!r}: choose arm3r (the paper's arm) or chainN with N from 1 to {MAX_CHAIN}",
        field="robot",
    )
