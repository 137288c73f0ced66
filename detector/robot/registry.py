"""The built-in robots by name, and any serial arm by file.

- ``arm3r``: the paper's elbow arm (Tables 1-2).
- ``chainN`` (N = 1 to 12): :func:`random_chain` of N joints with seed N, a generic chain that is neither the
  paper's nor degenerate, for trying the detectors on 6 and 7 joints without a robot description at hand.
- ``ur5``, ``panda``, ``xarm7``: the URDFs of example-robot-data (an optional extra,
  ``pip install 'collision-testbed[robots]'``), read by :func:`detector.robot.urdf.load_urdf`, with the
  friction of :data:`FRICTION` (a URDF's ``<dynamics>`` is simulator tuning, not an identified model).
- a path to a ``.urdf`` or ``.xml`` (MJCF) file of a serial arm of revolute joints.
"""

from __future__ import annotations

import functools
import math
import re
from dataclasses import dataclass, replace
from pathlib import Path

from detector.exceptions import InvalidParameterError
from detector.robot.arm import ArmParams, random_chain
from detector.robot.description import SerialArm

__all__ = [
    "ROBOTS",
    "FRICTION",
    "Friction",
    "RobotChoice",
    "DescribedRobot",
    "DESCRIBED_ROBOTS",
    "INSTALL_HINT",
    "load_robot",
    "canonical_name",
    "robot_label",
    "robot_names",
    "robots_directory",
    "assumed_friction",
    "coulomb_friction_of",
]

ROBOTS = {
    "arm3r": "the paper's 3R elbow arm (Tables 1-2)",
    "chainN": "a seeded DH chain of N = 1 to 12 joints",
    "ur5": "Universal Robots UR5 (example-robot-data)",
    "panda": "Franka Emika Panda, fingers locked into the hand (example-robot-data)",
    "xarm7": "UFACTORY xArm7 (example-robot-data)",
}
"""The names :func:`load_robot` knows, with what each is."""

_CHAIN = re.compile(r"chain(\d+)")
MAX_CHAIN = 12

INSTALL_HINT = "pip install 'collision-testbed[robots]'"
"""What to install for the robots of example-robot-data."""

ASSUMED_VISCOUS_PER_EFFORT = 0.01
"""[s/rad] f_v = this x the joint's effort limit, for robots with no identified friction at hand."""


@dataclass(frozen=True)
class Friction:
    """A robot's joint friction and where its numbers come from.

    Attributes (per joint: over :attr:`joints`, the robot's own chain, base out):
        viscous: f_v per joint [N m s/rad] (eq. 2.2), what the simulated arm gets.
        coulomb: a Coulomb level per joint [N m], for scenarios that ask for Coulomb friction (None: none
            known).
        source: where the numbers come from, or that they are an assumption and why.
        armature: the reflected rotor inertia I_a per joint [kg m^2] (a URDF has no field for it; 0 where
            none is known).
        armature_source: where it comes from, or that none is known.
        joints: the names of the joints the per-joint values are of.
    """

    viscous: tuple[float, ...]
    coulomb: tuple[float, ...] | None
    source: str
    armature: tuple[float, ...] | float = 0.0
    armature_source: str = "none known: 0 (the URDF's link inertias alone)"
    joints: tuple[str, ...] = ()

    def of(self, values: tuple[float, ...], joints: tuple[str, ...]) -> tuple[float, ...]:
        """The entries of a per-joint table (over :attr:`joints`, the robot's own chain) for ``joints``, the
        chain left when some of them are locked."""
        by_name = dict(zip(self.joints, values, strict=True))
        return tuple(by_name[j] for j in joints)


def assumed_friction(effort_limits: tuple[float, ...]) -> tuple[float, ...]:
    """f_v [N m s/rad] = :data:`ASSUMED_VISCOUS_PER_EFFORT` x each effort limit [N m] (0 where unlimited).

    An assumption, not a measurement: the friction torque at 1 rad/s is then 1 % of the joint's rated
    torque, the order of the Panda's identified friction (:data:`FRICTION` ``panda``: a slope at rest of 0.7
    to 2 N m s/rad against 87 N m and 12 N m joints) and of harmonic-drive joints generally.
    """
    return tuple(ASSUMED_VISCOUS_PER_EFFORT * e if math.isfinite(e) else 0.0 for e in effort_limits)


# Gaz, Cognetti, Oliva, Robuffo Giordano, De Luca, "Dynamic identification of the Franka Emika Panda robot
# with retrieval of feasible parameters using penalty-based optimization", IEEE RA-L 4(4), 2019, table of
# friction parameters (also in their FrankaEmikaPandaDynModel code): per joint
# tau_f = phi1 / (1 + exp(-phi2 (qd + phi3))) - phi1 / (1 + exp(-phi2 phi3)).
_GAZ_PHI1 = (0.54615, 0.87224, 0.64068, 1.2794, 0.83904, 0.30301, 0.56489)
_GAZ_PHI2 = (5.1181, 9.0657, 10.136, 5.5903, 8.3469, 17.133, 10.336)

_MENAGERIE_ARMATURE = (
    "assumed: 0.1 kg m^2 on every joint, as MuJoCo Menagerie's {file} of the same robot sets it (an estimate of "
    "that model, not an identification; the maker publishes no rotor inertias)"
)

FRICTION: dict[str, Friction] = {
    "panda": Friction(
        # The identified law is a smoothed Coulomb friction with no viscous term; the paper's model is viscous
        # (eq. 2.2), so f_v is the sigmoid's slope at rest, phi1 phi2 / 4: right below about 1/phi2 (0.06 to
        # 0.2 rad/s), larger than the identified friction above. phi1 is its Coulomb level.
        viscous=tuple(round(a * b / 4.0, 6) for a, b in zip(_GAZ_PHI1, _GAZ_PHI2, strict=True)),
        coulomb=_GAZ_PHI1,
        source="Gaz et al. 2019 (RA-L): f_v = phi1 phi2 / 4, the slope at rest of their sigmoid; Coulomb phi1",
        armature=0.1,
        armature_source=_MENAGERIE_ARMATURE.format(file="franka_emika_panda/panda.xml"),
        joints=tuple(f"panda_joint{i}" for i in range(1, 8)),
    ),
    "ur5": Friction(
        viscous=assumed_friction((150.0, 150.0, 150.0, 28.0, 28.0, 28.0)),
        coulomb=None,
        source="assumed: f_v = 0.01 s/rad x the URDF's effort limit (no identified UR5 friction at hand)",
        joints=(
            "shoulder_pan_joint",
            "shoulder_lift_joint",
            "elbow_joint",
            "wrist_1_joint",
            "wrist_2_joint",
            "wrist_3_joint",
        ),
    ),
    "xarm7": Friction(
        viscous=assumed_friction((50.0, 50.0, 30.0, 30.0, 30.0, 20.0, 20.0)),
        coulomb=None,
        source="assumed: f_v = 0.01 s/rad x the URDF's effort limit (the URDF's damping 10/5/2 is Gazebo tuning)",
        armature=0.1,
        armature_source=_MENAGERIE_ARMATURE.format(file="ufactory_xarm7/xarm7.xml"),
        joints=tuple(f"joint{i}" for i in range(1, 8)),
    ),
}
"""Each described robot's joint friction, with its source."""


@dataclass(frozen=True)
class DescribedRobot:
    """A robot of example-robot-data, as this project loads it.

    Attributes:
        name: its name here (``panda``).
        file: its URDF, relative to example-robot-data's ``robots/`` directory.
        tool_frame: the URDF link whose origin is the ``ee`` contact point.
        locked: joints held fixed [m or rad] (the Panda's finger slides, closed).
        q_home: the initial configuration [rad] and where it comes from.
        home_source: why that pose.
    """

    name: str
    file: str
    tool_frame: str | None
    locked: tuple[tuple[str, float], ...]
    q_home: tuple[float, ...]
    home_source: str


_PI = math.pi
DESCRIBED_ROBOTS: dict[str, DescribedRobot] = {
    "ur5": DescribedRobot(
        "ur5",
        "ur_description/urdf/ur5_robot.urdf",
        # tool0: the flange, UR's controller's all-zero TCP (the URDF says so).
        "tool0",
        (),
        (0.0, -_PI / 2, _PI / 2, -_PI / 2, -_PI / 2, 0.0),
        "elbow up: upper arm vertical, forearm horizontal, wrist pointing down (off every singularity)",
    ),
    "panda": DescribedRobot(
        "panda",
        "panda_description/urdf/panda.urdf",
        # panda_hand_tcp: between the fingertips of the closed hand, a point on the robot.
        "panda_hand_tcp",
        (("panda_finger_joint1", 0.0), ("panda_finger_joint2", 0.0)),
        (0.0, -_PI / 4, 0.0, -3 * _PI / 4, 0.0, _PI / 2, _PI / 4),
        "Franka's 'ready' pose (franka_ros, panda_moveit_config)",
    ),
    "xarm7": DescribedRobot(
        "xarm7",
        "xarm_description/urdf/xarm7.urdf",
        None,  # the URDF has no tool frame (its link_eef is commented out): the flange, link7's origin
        (),
        (0.0, 0.0, 0.0, _PI / 2, 0.0, _PI / 2, 0.0),
        "elbow and wrist bent a right angle, off the straight-up singularity (chosen here)",
    ),
}
"""The robots of example-robot-data known by name."""


def robots_directory() -> Path | None:
    """example-robot-data's ``robots/`` directory, or None when it is not installed."""
    from detector.robot.urdf import package_directories

    for share in package_directories():
        candidate = share / "example-robot-data" / "robots"
        if candidate.is_dir():
            return candidate
    return None


def _customised(entry: DescribedRobot, choice: RobotChoice) -> DescribedRobot:
    """A described robot with a ``[robot]`` table's choices: its locks added to the robot's own (a value
    given for one of those replaces it), and its home pose, or the robot's over the joints left unlocked."""
    if not choice.customised:
        return entry
    locked = dict(entry.locked) | dict(choice.locked or ())
    q_home = entry.q_home
    if choice.q_home is not None:
        q_home = choice.q_home
    elif set(locked) - set(dict(entry.locked)):  # the home pose is over the robot's own chain
        q_home = tuple(q for j, q in zip(FRICTION[entry.name].joints, entry.q_home, strict=True) if j not in locked)
    return replace(
        entry,
        locked=tuple(locked.items()),
        tool_frame=entry.tool_frame if choice.tool_frame is None else choice.tool_frame,
        q_home=q_home,
    )


def _described(entry: DescribedRobot) -> SerialArm:
    directory = robots_directory()
    if directory is None:
        raise InvalidParameterError(
            f"the robot {entry.name!r} comes from example-robot-data, which is not installed: {INSTALL_HINT}",
            field="robot",
        )
    return _parse_described(directory, entry)


@functools.cache
def _parse_described(directory: Path, entry: DescribedRobot) -> SerialArm:
    """The described robot's URDF, read once a process (a frozen SerialArm, shared): the built-in scenarios
    of a robot each name it, and reading the Panda's URDF with its meshes takes about 20 ms."""
    from detector.robot.urdf import load_urdf

    friction = FRICTION[entry.name]
    joints = tuple(j for j in friction.joints if j not in dict(entry.locked))
    return load_urdf(
        directory / entry.file,
        name=entry.name,
        locked=dict(entry.locked),
        tool_frame=entry.tool_frame,
        viscous_friction=friction.of(friction.viscous, joints),
        armature=friction.armature,
        q_home=entry.q_home,
        source=f"example-robot-data {entry.file}; friction: {friction.source}; armature: {friction.armature_source}",
    )


def file_kind(path: Path) -> str:
    """``"mjcf"`` or ``"urdf"``, from the file's root element (``<mujoco>`` or ``<robot>``), whatever its name
    ends with (``arm.urdf.xml`` is a URDF).

    Raises:
        ModelFileError: a file that cannot be read, is not XML, or has another root element.
    """
    import xml.etree.ElementTree as ET

    from detector.exceptions import ModelFileError

    try:
        for _, element in ET.iterparse(path, events=("start",)):
            root = element.tag
            break
        else:  # pragma: no cover - an XML document has a root
            root = ""
    except (OSError, ET.ParseError) as exc:
        raise ModelFileError(f"cannot read the robot file {path!s}: {exc}") from exc
    if root == "mujoco":
        return "mjcf"
    if root == "robot":
        return "urdf"
    raise ModelFileError(f"{path} is neither an MJCF (<mujoco>) nor a URDF (<robot>) file: its root is <{root}>")


def _from_file(path: Path, choice: RobotChoice) -> SerialArm:
    from detector.robot.mjcf_file import load_mjcf
    from detector.robot.urdf import load_urdf

    if not path.is_file():
        raise InvalidParameterError(f"robot file {str(path)!r} does not exist", field="robot")
    if file_kind(path) == "mjcf":
        return load_mjcf(
            path,
            locked=dict(choice.locked or ()),
            tool_site=choice.tool_frame,
            q_home=choice.q_home,
            timestep_s=choice.timestep_s,
            integrator=choice.integrator,
        )
    if choice.timestep_s is not None or choice.integrator is not None:
        raise InvalidParameterError(
            f"robot file {str(path)!r}: timestep_s and integrator are an MJCF file's; a URDF arm runs on the "
            "testbed's generated MJCF (1 ms, Euler)",
            field="robot",
        )
    locked = None if choice.locked is None else dict(choice.locked)
    arm = load_urdf(path, locked=locked, tool_frame=choice.tool_frame, q_home=choice.q_home)
    # A URDF's <dynamics> is no identified friction: the assumption of assumed_friction, stated in source.
    fv = assumed_friction(tuple(j.effort_limit for j in arm.joints))
    return _with_source(arm.with_friction(fv), f"{path}; friction assumed: f_v = 0.01 s/rad x effort limit")


def _with_source(arm: SerialArm, source: str) -> SerialArm:
    return replace(arm, source=source)


def coulomb_friction_of(name: str, joints: tuple[str, ...] | None = None) -> tuple[float, ...] | None:
    """The Coulomb levels [N m] of :data:`FRICTION` for the robot called ``name`` (of the chain ``joints``,
    default its own); None where none is known."""
    friction = FRICTION.get(name)
    if friction is None or friction.coulomb is None:
        return None
    return friction.coulomb if joints is None else friction.of(friction.coulomb, joints)


def is_file_name(name: str) -> bool:
    """Whether a robot name is a file's path (it ends with ``.urdf`` or ``.xml``, or holds a directory)."""
    return name.lower().endswith((".urdf", ".xml")) or "/" in name or "\\" in name


def canonical_name(name: str) -> str:
    """A built-in robot's name as the registry spells it: lower case, ``chainN`` without leading zeros
    (``CHAIN7`` and ``chain07`` are ``chain7``); a file's path as it is."""
    if is_file_name(name):
        return name
    lowered = name.strip().lower()
    chain = _CHAIN.fullmatch(lowered)
    return f"chain{int(chain.group(1))}" if chain else lowered


def robot_label(name: str) -> str:
    """The short name a robot's outputs carry (``runs/<scenario>-<label>/``): a built-in robot's canonical
    name, a file's name (``panda.xml``, ``ur5_robot.urdf``), so that a file and a built-in robot of one
    name do not share outputs."""
    return Path(name).name if is_file_name(name) else canonical_name(name)


def robot_names() -> list[str]:
    """The names a user can give, with the chains written out as examples."""
    return ["arm3r", "chain6", "chain7", *DESCRIBED_ROBOTS]


@dataclass(frozen=True)
class RobotChoice:
    """What a scenario's ``[robot]`` table says: a robot and, for one read from a URDF, how to read it.

    Attributes:
        name: a name of :data:`ROBOTS` or a ``.urdf`` / ``.xml`` path.
        locked: joints held fixed, name -> position [rad or m], added to those the robot or its file locks
            already (a built-in robot's fingers; a file's gripper and finger slides).
        tool_frame: the URDF link (MJCF site) whose origin is the ``ee`` point (None: the robot's own).
        q_home: the initial configuration [rad] (None: the robot's own).
        timestep_s: the physics step [s] of an MJCF file's simulation (None: the file's).
        integrator: its integrator, ``Euler``, ``implicitfast``, ``implicit`` or ``RK4`` (None: the file's).
    """

    name: str
    locked: tuple[tuple[str, float], ...] | None = None
    tool_frame: str | None = None
    q_home: tuple[float, ...] | None = None
    timestep_s: float | None = None
    integrator: str | None = None

    @property
    def customised(self) -> bool:
        return self.locked is not None or self.tool_frame is not None or self.q_home is not None


def load_robot(name: str | RobotChoice) -> ArmParams | SerialArm:
    """The robot called ``name`` (see :data:`ROBOTS`), or the arm of a ``.urdf`` / ``.xml`` file; a
    :class:`RobotChoice` also says which joints to lock, the tool frame and the home pose.

    Raises:
        InvalidParameterError: an unknown name, naming the known ones; a robot of example-robot-data when
            it is not installed, saying what to install; a file that does not exist; locked joints or a tool
            frame for a robot not read from a URDF, or a home pose of the wrong length.
        ModelFileError: a file that is not a serial arm of revolute joints.
    """
    choice = name if isinstance(name, RobotChoice) else RobotChoice(name)
    name = canonical_name(choice.name)
    chain = _CHAIN.fullmatch(name)
    joints = int(chain.group(1)) if chain else 0
    if name == "arm3r" or 1 <= joints <= MAX_CHAIN:
        if choice.locked is not None or choice.tool_frame is not None:
            raise InvalidParameterError(
                f"the robot {name!r} is a DH arm with no URDF: it has no joints to lock and no tool frame to name",
                field="robot",
            )
        arm = ArmParams() if name == "arm3r" else random_chain(joints, seed=joints)
        return arm if choice.q_home is None else replace(arm, q_home=choice.q_home)
    if name in DESCRIBED_ROBOTS:
        return _described(_customised(DESCRIBED_ROBOTS[name], choice))
    if is_file_name(name):
        return _from_file(Path(name).expanduser(), choice)
    raise InvalidParameterError(
        f"unknown robot {name!r}: choose arm3r (the paper's arm), chainN with N from 1 to {MAX_CHAIN}, "
        f"{', '.join(DESCRIBED_ROBOTS)} (with example-robot-data), or a .urdf or .xml file",
        field="robot",
    )
