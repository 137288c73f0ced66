"""``[changes]``: what happens to the simulated arm during the episode, unknown to every model."""

from __future__ import annotations

from dataclasses import replace

from detector.io.scenario.reader import Reader, dataclass_from
from detector.robot.arm import ArmParams, as_serial_arm
from detector.robot.description import SerialArm
from detector.robot.registry import coulomb_friction_of
from detector.sim.changes import ArmChanges

__all__ = ["read_changes"]


def read_changes(top: Reader, arm: ArmParams | SerialArm, robot_name: str) -> ArmChanges:
    """``[changes]`` (:class:`ArmChanges` fields; ``coulomb_friction = "robot"``: the levels of the robot's
    friction table); no changes without the table."""
    reader = top.table_("changes")
    if not reader:
        return ArmChanges()
    table_coulomb = None
    given = reader.table.get("coulomb_friction")
    if isinstance(given, str) and given != "robot":
        raise reader.error(
            "coulomb_friction",
            f'must be one number, one per joint, or "robot" (the friction table\'s), got {given!r}',
        )
    if given == "robot":
        reader.raw("coulomb_friction")
        table_coulomb = coulomb_friction_of(robot_name, tuple(j.name for j in as_serial_arm(arm).joints))
        if table_coulomb is None or len(table_coulomb) != arm.n:
            raise reader.error(
                "coulomb_friction",
                f'"robot" takes the robot\'s Coulomb levels from its friction table, and {robot_name!r} has '
                "none there (only the Panda's are identified): give the levels in N m",
            )
    changes = dataclass_from(reader, ArmChanges, skip=("coulomb_friction",) if table_coulomb else (), joints=arm.n)
    if table_coulomb is not None:
        changes = replace(changes, coulomb_friction=table_coulomb)
    if changes.payload_announced and not changes.has_payload:
        raise reader.error(
            "payload_announced", "announces a payload, but there is none: give payload_mass_kg (> 0) too"
        )
    reader.finish()
    return changes
