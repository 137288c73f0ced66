"""``robot`` (a name, a file or a ``[robot]`` table) and ``[arm]``: the simulated arm of a scenario."""

from __future__ import annotations

import math
from dataclasses import fields
from pathlib import Path
from typing import Any

from detector.exceptions import ConfigError, InvalidParameterError, TestbedError
from detector.io.scenario.reader import BROADCAST, Reader, attribute, dataclass_from, guard
from detector.robot.arm import ArmParams
from detector.robot.description import SerialArm
from detector.robot.mjcf_file import INTEGRATORS
from detector.robot.registry import RobotChoice, load_robot

__all__ = ["DEFAULT_ROBOT", "read_robot", "read_arm"]

DEFAULT_ROBOT = "arm3r"
"""The robot of a scenario that names none: the paper's arm."""


def read_robot(top: Reader, robot: str | None = None) -> tuple[RobotChoice, ArmParams | SerialArm]:
    """The robot of the scenario and its arm as the robot describes it; ``robot`` (the command line's
    ``--robot``) replaces the file's ``robot`` key whole, and its errors name the flag."""
    if robot is None:
        choice = robot_choice(top)
        return choice, guard(top, "robot", lambda: load_robot(choice))
    if top.has("robot"):
        top.raw("robot")  # replaced whole: locked joints or a tool frame of another robot mean nothing here
    choice = RobotChoice(robot)
    try:
        return choice, load_robot(choice)
    except TestbedError as exc:
        raise ConfigError(f"--robot: {exc}") from exc


def read_arm(top: Reader, base: ArmParams | SerialArm) -> ArmParams | SerialArm:
    """``[arm]`` over the robot's arm (:func:`arm_from`); the robot's arm without one."""
    reader = top.table_("arm")
    if not reader:
        return base
    arm = arm_from(reader, base)
    reader.finish()
    return arm


def arm_from(reader: Reader, base: ArmParams | SerialArm) -> ArmParams | SerialArm:
    """``[arm]``: fields of :class:`ArmParams` over the robot's. Giving ``dh_a`` of another length makes an
    arm of that many joints, and then every per-joint key must be given (the scale factors, radii and
    friction may be one number). A robot read from a description (a :class:`SerialArm`: a URDF's) has no DH
    table: only its ``viscous_friction`` may be given."""
    if isinstance(base, SerialArm):
        for key in reader.table:
            if key != "viscous_friction":
                raise reader.error(key, f"is a field of DH arms; the robot {base.name!r} is read from a description")
        if base.simulates_file and reader.has("viscous_friction"):
            # The simulated arm is the file's own; a model with other damping would not be the arm simulated.
            raise reader.error("viscous_friction", "is the MJCF file's joint damping: set it in the file")
        fv = reader.numbers("viscous_friction", base.n, allow_scalar=True)
        return guard(reader, "viscous_friction", lambda: base.with_friction(fv)) if fv is not None else base
    if not (reader.has("dh_a") and isinstance(reader.raw("dh_a"), list) and len(reader.raw("dh_a")) != base.n):
        return dataclass_from(reader, ArmParams, base=base, joints=base.n)
    n = len(reader.raw("dh_a"))
    kwargs: dict[str, Any] = {}
    for f in fields(ArmParams):
        if not reader.has(f.name):
            default = getattr(base, f.name)
            if isinstance(default, tuple) and f.name not in BROADCAST:
                raise reader.error(f.name, f"is required: dh_a gives {n} joints, the robot has {base.n}")
            if isinstance(default, tuple):
                kwargs[f.name] = (default[0],) * n if len(set(default)) == 1 else None
                if kwargs[f.name] is None:
                    raise reader.error(f.name, f"is required: dh_a gives {n} joints, the robot has {base.n}")
            continue
        default = getattr(base, f.name)
        if isinstance(default, tuple):
            kwargs[f.name] = reader.numbers(f.name, n, allow_scalar=f.name in BROADCAST)
        elif isinstance(default, str):
            kwargs[f.name] = reader.string(f.name)
        else:
            kwargs[f.name] = reader.number(f.name)
    try:
        return ArmParams(**kwargs)
    except InvalidParameterError as exc:
        raise attribute(reader, exc) from exc


def robot_choice(top: Reader) -> RobotChoice:
    """``robot = "NAME"`` or a ``[robot]`` table (``name``, ``locked``, ``tool_frame``, ``q_home``); a file's
    path is relative to the scenario file's directory."""
    if not top.has("robot"):
        return RobotChoice(DEFAULT_ROBOT)
    if not isinstance(top.table["robot"], dict):
        return RobotChoice(_robot_path(top, top.string("robot") or ""))
    r = top.table_("robot")
    assert r is not None
    name = r.string("name")
    if name is None:
        raise r.error("name", 'is required: a robot name (arm3r, ur5, panda ...) or a ".urdf" or ".xml" file')
    locked = None
    if r.has("locked"):
        table = r.raw("locked")
        if not isinstance(table, dict) or not all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in table.values()
        ):
            raise r.error("locked", f"must be a table of joint names and positions [rad or m], got {table!r}")
        locked = tuple((str(k), float(v)) for k, v in table.items())
    tool_frame = r.string("tool_frame")
    q_home = r.numbers("q_home", None)
    timestep = r.number("timestep_s")
    integrator = r.string("integrator")
    if timestep is not None and not (math.isfinite(timestep) and timestep > 0.0):
        raise r.error("timestep_s", f"must be a time > 0 [s], got {timestep!r}")
    if integrator is not None and integrator not in INTEGRATORS:
        raise r.error("integrator", f"must be one of {', '.join(INTEGRATORS)}, got {integrator!r}")
    r.finish()
    return RobotChoice(_robot_path(r, name), locked, tool_frame, q_home, timestep, integrator)


def _robot_path(reader: Reader, name: str) -> str:
    """A robot file's path relative to the scenario file's directory; a name as it is."""
    if not name.endswith((".urdf", ".xml")) or reader.base_dir is None:
        return name
    path = Path(name).expanduser()
    return str(path if path.is_absolute() else reader.base_dir / path)
