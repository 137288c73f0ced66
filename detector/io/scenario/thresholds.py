"""Thresholds in a scenario: the robot's defaults, a value of one number, one per joint or a file as
``calibrate`` writes, and that file's reader."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from detector._validate import per_joint
from detector.evaluation.thresholds import PAPER_THRESHOLDS
from detector.exceptions import ConfigError
from detector.io.scenario.reader import Reader, guard
from detector.io.scenario.toml_file import read_toml
from detector.robot.arm import ArmParams, as_serial_arm
from detector.robot.description import SerialArm

__all__ = [
    "THRESHOLD_EFFORT_FRACTION",
    "robot_thresholds",
    "read_thresholds_file",
    "thresholds_value",
    "read_thresholds",
]

THRESHOLD_EFFORT_FRACTION = 0.2
"""Default thresholds of an arm with effort limits: ``T_j = min(2 N m, 0.2 E_j)`` (the paper's 2 N m,
section 5, on every arm that can exert 10 N m; a fifth of the effort limit on the small ones, the SO-101's
2.9 N m servos, whose torques never reach 2 N m)."""


def robot_thresholds(arm: ArmParams | SerialArm) -> tuple[float, ...]:
    """The default thresholds [N m] of an arm: the paper's 2 N m, or a fifth of a joint's effort limit where
    that is smaller (:data:`THRESHOLD_EFFORT_FRACTION`)."""
    joints = arm.description().joints if isinstance(arm, ArmParams) else arm.joints
    return tuple(min(PAPER_THRESHOLDS[0], THRESHOLD_EFFORT_FRACTION * j.effort_limit) for j in joints)


def thresholds_value(
    reader: Reader, key: str, arm: ArmParams | SerialArm | None = None
) -> float | tuple[float, ...] | dict[str, tuple[float, ...]] | None:
    """One number, one per joint, or the path of a thresholds file (as ``calibrate`` writes; relative to
    the scenario file's directory): its thresholds by detector name, refused if calibrated for another
    arm than ``arm``. The count is checked against the arm's joints where the detectors are made."""
    value = reader.table.get(key)
    if not isinstance(value, str):
        return reader.per_joint(key)
    reader.raw(key)
    path = Path(value).expanduser()
    if not path.is_absolute() and reader.base_dir is not None:
        path = reader.base_dir / path
    try:
        return read_thresholds_file(path, arm)
    except ConfigError as exc:
        raise reader.error(key, str(exc)) from exc


def read_thresholds(top: Reader, arm: ArmParams | SerialArm) -> tuple[dict[str, Any], tuple[float, ...]]:
    """The top-level ``thresholds``: the thresholds by detector name of a file (the others keep the robot's
    default), and the default of every detector [N m] (n)."""
    given = thresholds_value(top, "thresholds", arm)
    if isinstance(given, dict):
        return given, robot_thresholds(arm)
    if given is None:
        return {}, robot_thresholds(arm)
    values = guard(top, "thresholds", lambda: per_joint("scenario", "thresholds", given, arm.n, minimum=0.0))
    return {}, (values,) * arm.n if isinstance(values, float) else values


def read_thresholds_file(path: str | Path, arm: ArmParams | SerialArm | None = None) -> dict[str, tuple[float, ...]]:
    """The ``[thresholds]`` table of a file that ``calibrate`` writes: per detector name, one number per
    joint [N m] (the detectors check the count against their arm). Its ``[robot]`` table (``name``,
    ``joints``) says which arm it was calibrated on; given ``arm``, a file of another arm (other joint
    names) is refused."""
    data = read_toml(path, "thresholds")
    table = data.get("thresholds")
    if not isinstance(table, dict) or set(data) - {"thresholds", "robot"}:
        raise ConfigError(f"{path}: expected a [thresholds] table and a [robot] table (as `calibrate` writes)")
    robot = data.get("robot", {})
    joints = robot.get("joints") if isinstance(robot, dict) else None
    if arm is not None and joints is not None:
        own = [j.name for j in as_serial_arm(arm).joints]
        if list(joints) != own:
            raise ConfigError(
                f"{path} was calibrated on the robot {robot.get('name')!r} (joints {', '.join(map(str, joints))}), "
                f"not on this one ({as_serial_arm(arm).name}: {', '.join(own)}): calibrate it again"
            )
    out = {}
    for name, value in table.items():
        if (
            not isinstance(value, list)
            or not value
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
        ):
            raise ConfigError(
                f"{path}: key 'thresholds.{name}': must be a list of numbers, one per joint, got {value!r}"
            )
        out[name] = tuple(float(v) for v in value)
    return out  # type: ignore[return-value]
