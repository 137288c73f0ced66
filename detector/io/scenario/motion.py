"""``[controller]`` and ``[path]``: how the arm is driven and along what."""

from __future__ import annotations

from detector.control.controller import ControllerGains
from detector.control.excitation import FourierExcitation
from detector.control.trajectory import EllipsePath, HoldPath
from detector.io.scenario.model_error import read_model_error, with_model_error
from detector.io.scenario.reader import Reader, dataclass_from, guard
from detector.robot.arm import ArmParams
from detector.robot.description import SerialArm

__all__ = ["PATHS", "read_controller", "read_path"]

PATHS = {"ellipse": EllipsePath, "hold": HoldPath, "excitation": FourierExcitation}
"""The desired motions a scenario's ``[path]`` names: task-space paths, or a joint-space excitation."""


def read_controller(top: Reader, arm: ArmParams | SerialArm) -> tuple[ControllerGains, ArmParams | SerialArm]:
    """``[controller]``: its gains and its model of the arm (``model_error``); the defaults and the true arm
    without one."""
    reader = top.table_("controller")
    if not reader:
        return ControllerGains(), arm
    gains = dataclass_from(reader, ControllerGains)
    error = read_model_error(reader)
    controller_arm = guard(reader, "model_error", lambda: with_model_error(arm, error))
    reader.finish()
    return gains, controller_arm


def read_path(top: Reader, robot_name: str, paper_arm: bool) -> EllipsePath | HoldPath | FourierExcitation:
    """``[path]``: the desired motion. The paper's ellipse is drawn for the paper's arm (``paper_arm``);
    another arm gets a joint-space excitation, and a ``[path]`` of its own must say its type."""
    path: EllipsePath | HoldPath | FourierExcitation = EllipsePath() if paper_arm else FourierExcitation()
    reader = top.table_("path")
    if not reader:
        return path
    if not paper_arm and not reader.has("type"):
        raise reader.error(
            "type",
            f"is needed on {robot_name}: a [path] without a type is the paper's ellipse, drawn for the paper's "
            'arm; give type = "excitation" (the default of other robots) or a path that starts at its '
            "end-effector",
        )
    kind = reader.string("type", "ellipse" if paper_arm else "excitation")
    if kind not in PATHS:
        raise reader.error("type", f"must be one of {', '.join(PATHS)}, got {kind!r}")
    path = dataclass_from(reader, PATHS[kind], skip=("type",))
    reader.finish()
    return path
