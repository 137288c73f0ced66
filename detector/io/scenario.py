"""Scenarios: an episode and its detectors, from TOML files (read with the standard ``tomllib``).

Every key is optional; what a file leaves out is the paper's (an empty file is ``paper-collision``). The
built-in scenarios are the ``*.toml`` files of ``experiments/scenarios/``. The schema::

    name = "my-run"                 # defaults to the file name
    robot = "arm3r"                 # the paper's arm, chainN (a seeded DH chain of N joints), ur5, panda,
                                    # xarm7 (example-robot-data), or a .urdf / .xml file (relative to this
                                    # file); or a table:
    # [robot]
    # name = "panda"                # as above
    # locked = { panda_finger_joint1 = 0.02, panda_finger_joint2 = 0.02 }  # URDF joints held [rad or m]
    # tool_frame = "panda_hand_tcp" # the URDF link (MJCF site) at the ee point
    # q_home = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]               # the initial pose [rad]
    # timestep_s = 0.001            # an MJCF file's physics step [s] (default: the file's)
    # integrator = "implicitfast"   # an MJCF file's integrator (default: the file's)
    description = "one line"
    duration_s = 40.0               # simulated time [s]
    seed = 0                        # sensor noise seed
    settle_s = 1.0                  # after each push, still its window in the metrics [s]
    event_merge_s = 0.1             # alarms less than this apart are one event [s]
    arm_window_s = 0.5              # a detector's alarms count once its residual stayed this long [s]
    arm_fraction = 0.5              # inside this fraction of its thresholds (0 s: count from the start),
    arm_smoothing_s = 0.02          # averaged over this long [s] (0: the raw samples)
    detector_decimation = 1         # detectors run every N physics steps
    model_error = 0.0               # default error of every detector's model (0.3: masses, centres of
                                    # mass and inertias of each link x 1.3); or a table: per-link
                                    # {mass = [..], com = [..], inertia = [..]} or {random = 0.3, seed = 1}
    log_every = 1                   # keep every N-th physics step in the logs (long runs)
    thresholds = 2.0                # default thresholds of every detector [N m], one number or one per
                                    # joint, or "FILE.toml" as `calibrate` writes (relative to this file)

    [arm]                           # the simulated arm: any ArmParams field (see detector/robot/arm.py)
                                    # over the robot's; dh_a of another length: an arm of that many joints
    viscous_friction = [2.0, 2.0, 2.0]

    [controller]
    kp = 80.0                       # [1/s^2]
    kd = 15.0                       # [1/s]
    viscous_from = "sensed"         # the velocity the friction compensation is taken at: "sensed"
    coulomb_from = "desired"        # (eq. 4.1) or "desired" (a feedforward)
    model_error = 0.0               # error of the controller's model, as above

    [tracking]                      # what the arm must keep for the run to be a result (TrackingBounds)
    max_error_rad = 0.5             # largest contact-free |q - q_d| of any joint [rad]
    max_saturation_s = 0.5          # longest a joint's command may sit on its effort limit [s]
    allow = false                   # true: run on past a failure and report it

    [path]
    type = "ellipse"                # or "hold" (point_m = [x, y, z]), both for the paper's arm, or
    period_s = 20.0                 # "excitation" (a Fourier series per joint: base_frequency_hz,
    ramp_s = 1.0                    # harmonics, amplitude_rad, limit_fraction, seed), the default of
                                    # other robots; ramp_s = 0: the paper's code, no smooth start

    [[pushes]]                      # any number; none given: the paper's two; pushes = [] for none
    onset_s = 4.0
    duration_s = 1.0
    force_N = [-25.0, 5.0, 0.0]
    point = "ee"                    # where it acts: ee (the end-effector) or link1 ... linkN

    [changes]                       # what happens to the simulated arm, unknown to every model:
    payload_mass_kg = 2.0           # a payload attached at the end-effector [kg] ...
    payload_at_s = 15.0             # ... at this time [s]
    payload_announced = false       # true: the detectors are told of it then (not its mass): the adaptive
    announce_window_s = 3.0         # residual adapts freely this long [s], and alarms in it are expected
    viscous_friction_rate = 0.05    # f_v rising by this much per second [N m s/rad per s]
    coulomb_friction = 0.3          # Coulomb friction [N m] (MuJoCo frictionloss), one number or one
                                    # per joint, or "robot": the levels of the robot's friction table

    [sensors]                       # SensorConfig fields: position_noise_std [rad], velocity_noise_std
    velocity_noise_std = 0.0        # [rad/s], torque_noise_std [N m], encoder_counts_per_rev, latency_steps

    [detectors.adaptive]            # one table per detector, named as in every output; none: all three
    kind = "adaptive"               # momentum, paper or adaptive (defaults to the table's name)
    k = 50.0                        # and the fields of its config class (MomentumConfig, PaperConfig,
    thresholds = [2.0, 2.0, 2.0]    # AdaptiveConfig), model_error, thresholds and
    on_divergence = "stop"          # "stop" the episode, or "record" it and stop only this detector

    [detectors.adaptive.state_thresholds]   # optional: thresholds that follow the state (StateThresholds)
    noise_sigmas = 6.0              # at least this many sigma of the predicted noise K sigma_v ||M_j(q)||
    velocity_gain = 0.0             # + c |qd_j| [N m s/rad]; velocity_noise_std [rad/s]: the sensors' if absent

An unknown key, a wrong type or a value out of range raises :class:`ConfigError` naming the key and the
file.
"""

from __future__ import annotations

import codecs
import dataclasses
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from detector.control.controller import ControllerGains
from detector.control.excitation import FourierExcitation
from detector.control.tracking import TrackingBounds
from detector.control.trajectory import EllipsePath, HoldPath
from detector.detectors import DETECTOR_KINDS
from detector.episode.run import DetectorSpec, EpisodeConfig, check_schedule
from detector.evaluation.arming import ArmingConfig
from detector.evaluation.thresholds import PAPER_THRESHOLDS, StateThresholds, validate_thresholds
from detector.exceptions import ConfigError, InvalidParameterError, TestbedError
from detector.resources import scenario_dir
from detector.robot.arm import ArmParams, as_serial_arm
from detector.robot.description import SerialArm
from detector.robot.mjcf import TIMESTEP_S
from detector.robot.mjcf_file import INTEGRATORS
from detector.robot.registry import RobotChoice, canonical_name, coulomb_friction_of, load_robot, robot_label
from detector.sim.changes import ArmChanges
from detector.sim.pushes import PAPER_PUSHES, Push
from detector.sim.sensors import SensorConfig

__all__ = [
    "Scenario",
    "SCENARIO_DIR",
    "DEFAULT_SCENARIO",
    "DEFAULT_ROBOT",
    "default_pushes",
    "robot_thresholds",
    "builtin_scenarios",
    "load_scenario",
    "parse_scenario",
    "with_model_error",
    "default_detectors",
    "read_toml",
    "read_thresholds_file",
]

SCENARIO_DIR = scenario_dir()
"""Where the built-in scenario files are (``experiments/scenarios/``, shipped in the wheel)."""

DEFAULT_SCENARIO = "paper-collision"


def with_model_error(arm: ArmParams | SerialArm, error: float | Mapping[str, Any]) -> ArmParams | SerialArm:
    """A nominal model that is wrong: ``arm`` with its links' masses, centres of mass and inertias scaled.

    The factors multiply the arm's own ``mass_scale``, ``com_scale`` and ``inertia_scale`` (an error of 0
    leaves ``arm`` as it is); a :class:`SerialArm` (a robot read from a URDF) has its links scaled by them
    (:meth:`SerialArm.scaled`).

    Args:
        arm: the true arm.
        error: a fraction (0.3: every link's mass, centre-of-mass offset and inertia x 1.3), or a table
            ``{"mass": [e1, ..., en], "com": [...], "inertia": [...]}`` of per-link fractions (missing ones
            0), or ``{"random": P, "seed": S}``: each of the 3 n factors drawn uniformly in [1 - P, 1 + P].

    Raises:
        InvalidParameterError: a fraction that is not a number > -1, an unknown key, a bad seed.
    """

    def fraction(value: Any, where: str) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value <= -1.0:
            problem = f"must be a fraction > -1, got {value!r}"
            raise InvalidParameterError(f"{where} {problem}", field=where, problem=problem)
        return float(value)

    n = arm.n
    if isinstance(error, Mapping):
        keys = set(error)
        if "random" in keys:
            if keys - {"random", "seed"}:
                raise InvalidParameterError(f"model_error: 'random' goes with 'seed' only, got keys {sorted(keys)}")
            spread = fraction(error["random"], "model_error.random")
            if not 0.0 <= spread < 1.0:
                raise InvalidParameterError(f"model_error.random must be in [0, 1), got {spread!r}")
            seed = error.get("seed", 0)
            if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
                raise InvalidParameterError(f"model_error.seed must be a whole number >= 0, got {seed!r}")
            factors = 1.0 + np.random.default_rng(seed).uniform(-spread, spread, (3, n))
        else:
            unknown = keys - {"mass", "com", "inertia"}
            if unknown:
                name = sorted(unknown)[0]
                hint = "needs 'random'" if name == "seed" else "is unknown (mass, com, inertia, or random and seed)"
                raise InvalidParameterError(f"model_error.{name} {hint}")
            factors = np.ones((3, n))
            for row, key in enumerate(("mass", "com", "inertia")):
                values = error.get(key, (0.0,) * n)
                if not isinstance(values, list | tuple) or len(values) != n:
                    raise InvalidParameterError(f"model_error.{key} must be {n} fractions, got {values!r}")
                factors[row] = [1.0 + fraction(v, f"model_error.{key}[{i}]") for i, v in enumerate(values)]
    else:
        factors = np.full((3, n), 1.0 + fraction(error, "model_error"))
    if isinstance(arm, SerialArm):  # a described arm (a URDF's) has no scale fields: its links are scaled
        return arm.scaled(
            mass=tuple(float(f) for f in factors[0]),
            com=tuple(float(f) for f in factors[1]),
            inertia=tuple(float(f) for f in factors[2]),
        )
    return replace(
        arm,
        mass_scale=tuple(float(a * f) for a, f in zip(arm.mass_scale, factors[0], strict=True)),
        com_scale=tuple(float(a * f) for a, f in zip(arm.com_scale, factors[1], strict=True)),
        inertia_scale=tuple(float(a * f) for a, f in zip(arm.inertia_scale, factors[2], strict=True)),
    )


_PATHS = {"ellipse": EllipsePath, "hold": HoldPath, "excitation": FourierExcitation}
"""The desired motions a scenario's ``[path]`` names: task-space paths, or a joint-space excitation."""

DEFAULT_ROBOT = "arm3r"
"""The robot of a scenario that names none: the paper's arm."""


PUSH_TORQUE_FACTOR = 2.5
"""The least torque a default push gives its own link's joint, in thresholds of that joint (5 N m at the
default 2 N m): so that isolation by thresholds can name the pushed link (a push its link's joint does not
feel above the threshold is isolated to an earlier link, whatever the detector)."""

PUSH_FORCE_CAP_N = 100.0
"""The largest force [N] a default push is raised to: what gives 5 N m at the shortest lever a link's
contact point has (:data:`~detector.robot.tree.LINK_RADIUS_M`, 5 cm off its joint's axis). A firm push of a
hand, four times the paper's 25.5 N; a lever shorter than 5 cm (a point of a DH arm near its axis) gets no
more than this."""

PUSH_EFFORT_FRACTION = 0.5
"""A default push gives no joint more than this fraction of its effort limit (``|J_c^T F|_j <= 0.5 E_j`` at
its onset's desired pose): the controller has the other half to hold the arm against gravity and motion,
and resists the push without sitting on a limit."""

THRESHOLD_EFFORT_FRACTION = 0.2
"""Default thresholds of an arm with effort limits: ``T_j = min(2 N m, 0.2 E_j)`` (the paper's 2 N m,
section 5, on every arm that can exert 10 N m; a fifth of the effort limit on the small ones, the SO-101's
2.9 N m servos, whose torques never reach 2 N m)."""


def robot_thresholds(arm: ArmParams | SerialArm) -> tuple[float, ...]:
    """The default thresholds [N m] of an arm: the paper's 2 N m, or a fifth of a joint's effort limit where
    that is smaller (:data:`THRESHOLD_EFFORT_FRACTION`)."""
    joints = arm.description().joints if isinstance(arm, ArmParams) else arm.joints
    return tuple(min(PAPER_THRESHOLDS[0], THRESHOLD_EFFORT_FRACTION * j.effort_limit) for j in joints)


def default_pushes(arm: ArmParams | SerialArm, motion: object | None = None) -> tuple[Push, ...]:
    """The paper's two pushes for another arm: the first at its end-effector, the second on its middle link.

    Onsets and durations are the paper's (section 4.3: at 4 s for 1 s, at 33 s for 0.35 s), so that results
    compare across arms. The paper's directions were chosen for its arm; here each push points where, at
    the desired pose of its onset (of ``motion``, the episode's path or excitation; the home pose without
    one), it turns the joint of its own link the most (along that joint's column of the contact Jacobian,
    ``z_L x (p - o_L)``), with the paper's magnitude (25.5 N, 15.8 N) or more, up to
    :data:`PUSH_FORCE_CAP_N`, where the lever arm ``|z_L x (p - o_L)|`` is too short for that force to give
    the joint :data:`PUSH_TORQUE_FACTOR` times its default threshold (:func:`robot_thresholds`); and never
    more than gives a joint :data:`PUSH_EFFORT_FRACTION` of its effort limit. Where the end-effector lies on
    the last joint's axis (a flange or tool centre point), no force there turns that joint, and the first
    push acts at the last link's contact point instead (off its axis: :meth:`SerialArm.last_link_point`,
    where identification assumes it too).
    """
    from detector.control.motion import desired_motion
    from detector.model.dynamics import AnalyticModel  # a model of the true arm, only for the directions

    model = AnalyticModel(arm)
    description = model.arm
    n = description.n
    thresholds = robot_thresholds(description)
    effort = np.array(description.effort_limits)
    onsets = np.array([p.onset_s for p in PAPER_PUSHES])
    if motion is None:
        poses = np.tile(description.q_home, (len(onsets), 1))
    else:
        poses = desired_motion(model, motion, np.array(description.q_home)).rows(onsets)[:, :n]
    points = [description.last_link_point(), f"link{-(-n // 2)}" if n > 1 else description.last_link_point()]
    pushes = []
    for paper, point, q0 in zip(PAPER_PUSHES, points, poses, strict=True):
        link = description.point(point).link
        jacobian = model.point_jacobian(q0, point)
        column = jacobian[:, link]
        lever = float(np.linalg.norm(column))
        direction = column / lever if lever > 1e-9 else np.array([1.0, 0.0, 0.0])
        wanted = PUSH_TORQUE_FACTOR * thresholds[link]
        magnitude = _push_magnitude(paper.magnitude_n, jacobian, direction, link, wanted, effort)
        force = tuple(float(v) for v in np.round(direction * magnitude, 6))
        pushes.append(replace(paper, force_world=force, point=point))
    return tuple(pushes)


def _effort_bound(jacobian: np.ndarray, direction: np.ndarray, effort: np.ndarray) -> float:
    """The largest force [N] along ``direction`` that gives no joint more than
    :data:`PUSH_EFFORT_FRACTION` of its effort limit."""
    per_newton = np.abs(jacobian.T @ direction)  # |J_c^T F|_j of 1 N along the direction [N m]
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = np.where(per_newton > 1e-12, PUSH_EFFORT_FRACTION * effort / per_newton, np.inf)
    return float(bound.min())


def _push_magnitude(
    paper_n: float, jacobian: np.ndarray, direction: np.ndarray, link: int, wanted_nm: float, effort: np.ndarray
) -> float:
    """The paper's magnitude [N], raised (up to :data:`PUSH_FORCE_CAP_N`) until the own joint feels
    ``wanted_nm``, and lowered to the effort bound."""
    lever = abs(float(jacobian[:, link] @ direction))
    magnitude = paper_n
    if lever > 1e-9:
        magnitude = min(max(paper_n, wanted_nm / lever), max(paper_n, PUSH_FORCE_CAP_N))
    return min(magnitude, _effort_bound(jacobian, direction, effort))


def _arm_from(reader: _Reader, base: ArmParams | SerialArm) -> ArmParams | SerialArm:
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
        return _guard(reader, "viscous_friction", lambda: base.with_friction(fv)) if fv is not None else base
    if not (reader.has("dh_a") and isinstance(reader.raw("dh_a"), list) and len(reader.raw("dh_a")) != base.n):
        return _dataclass_from(reader, ArmParams, base=base)
    n = len(reader.raw("dh_a"))
    kwargs: dict[str, Any] = {}
    for f in fields(ArmParams):
        if not reader.has(f.name):
            default = getattr(base, f.name)
            if isinstance(default, tuple) and f.name not in _BROADCAST:
                raise reader.error(f.name, f"is required: dh_a gives {n} joints, the robot has {base.n}")
            if isinstance(default, tuple):
                kwargs[f.name] = (default[0],) * n if len(set(default)) == 1 else None
                if kwargs[f.name] is None:
                    raise reader.error(f.name, f"is required: dh_a gives {n} joints, the robot has {base.n}")
            continue
        default = getattr(base, f.name)
        if isinstance(default, tuple):
            kwargs[f.name] = reader.numbers(f.name, n, allow_scalar=f.name in _BROADCAST)
        elif isinstance(default, str):
            kwargs[f.name] = reader.string(f.name)
        else:
            kwargs[f.name] = reader.number(f.name)
    try:
        return ArmParams(**kwargs)
    except InvalidParameterError as exc:
        raise _attribute(reader, exc) from exc


def default_detectors(arm: ArmParams | None = None, on_divergence: str = "stop") -> tuple[DetectorSpec, ...]:
    """``momentum``, ``paper`` and ``adaptive`` at their defaults: the paper's gains for ``paper``, this
    project's recommended ones for the others, thresholds +-2 N m (section 5). ``on_divergence``: what a
    diverging one does (the scenarios of robots other than the paper's ``record`` it: the paper's law at
    the paper's gains was tuned for the paper's arm, and its divergence should not hide the others)."""
    nominal = arm if arm is not None else ArmParams()
    return tuple(
        DetectorSpec(kind, arm=nominal, on_divergence=on_divergence) for kind in ("momentum", "paper", "adaptive")
    )


@dataclass(frozen=True)
class Scenario:
    """A named episode with its detectors.

    Attributes:
        name: the name users see (``collision-testbed run NAME``).
        description: one line.
        episode: the simulated episode.
        detectors: the detectors that watch it.
        source: the file it came from, or ``<built-in>``.
        robot: the simulated robot's short name, which default output names carry
            (:func:`detector.robot.registry.robot_label`).
    """

    name: str = DEFAULT_SCENARIO
    description: str = "the paper's motion and pushes; paper detector at the paper's gains, the others at ours"
    episode: EpisodeConfig = field(default_factory=EpisodeConfig)
    detectors: tuple[DetectorSpec, ...] = field(default_factory=default_detectors)
    source: str = "<built-in>"
    robot: str = "arm3r"

    @property
    def output_name(self) -> str:
        """The default name of this scenario's outputs: ``<scenario>-<robot>``."""
        return f"{self.name}-{self.robot}"

    def to_dict(self) -> dict[str, Any]:
        """Every parameter actually used, as plain JSON-able data (for summary.json)."""
        return {
            "name": self.name,
            "description": self.description,
            "source": self.source,
            "episode": _plain(self.episode),
            "detectors": {d.name: {"kind": d.kind, **_plain(d)} for d in self.detectors},
        }


def _plain(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        out = {f.name: _plain(getattr(obj, f.name)) for f in fields(obj)}
        kind = next((name for name, cls in _PATHS.items() if isinstance(obj, cls)), None)
        if kind is not None:
            out = {"type": kind, **out}
        return out
    if isinstance(obj, tuple | list):
        return [_plain(v) for v in obj]
    return obj


# ---------------------------------------------------------------- parsing
class _Reader:
    """Typed access to one TOML table, recording which keys were used."""

    def __init__(self, table: Mapping[str, Any], where: str, source: str, base_dir: Path | None = None) -> None:
        self.table, self.where, self.source, self.base_dir = dict(table), where, source, base_dir
        self.used: set[str] = set()

    def _key(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def error(self, key: str, message: str) -> ConfigError:
        return ConfigError(f"{self.source}: key '{self._key(key)}': {message}")

    def has(self, key: str) -> bool:
        return key in self.table

    def raw(self, key: str) -> Any:
        self.used.add(key)
        return self.table[key]

    def number(self, key: str, default: float | None = None) -> float | None:
        if key not in self.table:
            return default
        value = self.raw(key)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(key, f"must be a number, got {value!r}")
        return float(value)

    def integer(self, key: str, default: int | None = None) -> int | None:
        if key not in self.table:
            return default
        value = self.raw(key)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"must be a whole number, got {value!r}")
        return value

    def string(self, key: str, default: str | None = None) -> str | None:
        if key not in self.table:
            return default
        value = self.raw(key)
        if not isinstance(value, str):
            raise self.error(key, f"must be a string, got {value!r}")
        return value

    def numbers(self, key: str, n: int | None = 3, allow_scalar: bool = False) -> tuple[float, ...] | None:
        """A list of ``n`` numbers (of any length for None, the caller checking it), or one number that
        stands for all of them where ``allow_scalar``."""
        if key not in self.table:
            return None
        value = self.raw(key)
        if allow_scalar and isinstance(value, int | float) and not isinstance(value, bool):
            return (float(value),) * n if n is not None else (float(value),)
        what = f"a list of {n} numbers" if n is not None else "a number or a list of numbers, one per joint"
        if not isinstance(value, list) or (len(value) != n if n is not None else not value):
            raise self.error(key, f"must be {what}, got {value!r}")
        for v in value:
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise self.error(key, f"must be {what}, got {value!r}")
        return tuple(float(v) for v in value)

    def thresholds(
        self, key: str, arm: ArmParams | SerialArm | None = None
    ) -> float | tuple[float, ...] | dict[str, tuple[float, ...]] | None:
        """One number, one per joint, or the path of a thresholds file (as ``calibrate`` writes; relative to
        the scenario file's directory): its thresholds by detector name, refused if calibrated for another
        arm than ``arm``. The count is checked against the arm's joints where the detectors are made."""
        value = self.table.get(key)
        if isinstance(value, int | float) and not isinstance(value, bool):
            self.raw(key)
            return float(value)
        if not isinstance(value, str):
            return self.numbers(key, None)
        self.raw(key)
        path = Path(value).expanduser()
        if not path.is_absolute() and self.base_dir is not None:
            path = self.base_dir / path
        try:
            return read_thresholds_file(path, arm)
        except ConfigError as exc:
            raise self.error(key, str(exc)) from exc

    def table_(self, key: str) -> _Reader | None:
        if key not in self.table:
            return None
        value = self.raw(key)
        if not isinstance(value, dict):
            raise self.error(key, f"must be a table, got {value!r}")
        return _Reader(value, self._key(key), self.source, self.base_dir)

    def finish(self) -> None:
        unknown = sorted(set(self.table) - self.used)
        if unknown:
            raise self.error(unknown[0], "unknown key")


# One number: the same for every joint.
_BROADCAST = (
    "k",
    "thresholds",
    "viscous_friction_rate",
    "coulomb_friction",
    "viscous_friction",
    "radii",
    "mass_scale",
    "com_scale",
    "inertia_scale",
)


def _attribute(
    reader: _Reader, exc: InvalidParameterError, fallback: str | None = None, rename: Mapping[str, str] | None = None
) -> ConfigError:
    """The error of a value a dataclass refused, naming the key of ``reader`` it came from.

    The field the exception names (``force_world[0]``) is the key (``force_N[0]``, through ``rename``) when
    the table has it; else ``fallback``; else the table itself with the full message.
    """
    field_name = exc.field or ""
    base = field_name.split("[", 1)[0].split(".", 1)[0]
    key = (rename or {}).get(base, base)
    if base and reader.has(key):
        rest = field_name[len(base) :]
        if rest.startswith("[") and not isinstance(reader.table[key], list):
            rest = rest.split("]", 1)[1]  # one number for every joint: its key, without an index
        return reader.error(key + rest, exc.problem)
    if fallback is not None:
        return reader.error(fallback, str(exc))
    return ConfigError(f"{reader.source}: [{reader.where or 'top level'}] {exc}")


def _field_default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    return f.default_factory()  # type: ignore[misc]


def _dataclass_from(reader: _Reader, cls: type, base: Any = None, skip: tuple[str, ...] = ()) -> Any:
    """Build ``cls`` (a frozen dataclass) from the keys of ``reader`` matching its fields, over ``base``."""
    kwargs = {}
    for f in fields(cls):
        if f.name in skip or not reader.has(f.name):
            continue
        default = getattr(base, f.name) if base is not None else _field_default(f)
        if isinstance(default, tuple) and cls is ArmChanges and isinstance(reader.raw(f.name), list):
            # One number or one per joint: the episode checks the count against its arm.
            kwargs[f.name] = reader.numbers(f.name, len(reader.raw(f.name)) or 1)
        elif isinstance(default, tuple):
            kwargs[f.name] = reader.numbers(f.name, len(default), allow_scalar=f.name in _BROADCAST)
        elif isinstance(default, bool):
            kwargs[f.name] = reader.raw(f.name)
        elif isinstance(default, str):
            kwargs[f.name] = reader.string(f.name)
        elif isinstance(default, int):
            kwargs[f.name] = reader.integer(f.name)
        else:
            kwargs[f.name] = reader.number(f.name)
    try:
        return replace(base, **kwargs) if base is not None else cls(**kwargs)
    except InvalidParameterError as exc:
        raise _attribute(reader, exc) from exc


def parse_scenario(
    data: Mapping[str, Any],
    source: str = "<config>",
    name: str | None = None,
    base_dir: str | Path | None = None,
    robot: str | None = None,
) -> Scenario:
    """A :class:`Scenario` from parsed TOML ``data``; ``source`` names the file in errors, and relative
    paths in it (a thresholds file) resolve against ``base_dir`` (the file's directory; default: the
    working directory). ``robot`` (a name of :func:`detector.robot.registry.load_robot`) replaces the
    file's ``robot`` key: the same scenario on another arm."""
    top = _Reader(data, "", source, None if base_dir is None else Path(base_dir))
    choice = RobotChoice(robot) if robot is not None else _robot_choice(top)
    if robot is not None and top.has("robot"):
        top.raw("robot")  # replaced whole: locked joints or a tool frame of another robot mean nothing here
    robot_name = canonical_name(choice.name)
    if robot is None:
        base_arm = _guard(top, "robot", lambda: load_robot(choice))
    else:  # the command line's --robot: its errors name the flag, not the scenario
        try:
            base_arm = load_robot(choice)
        except TestbedError as exc:
            raise ConfigError(f"--robot: {exc}") from exc
    name = top.string("name", name or DEFAULT_SCENARIO)
    description = top.string("description", "")
    default_error = _model_error(top)
    arm_reader = top.table_("arm")
    arm = _arm_from(arm_reader, base_arm) if arm_reader else base_arm
    if arm_reader:
        arm_reader.finish()
    given = top.thresholds("thresholds", arm)
    # A thresholds file gives each detector named in it its own; the others keep the robot's default.
    by_name = given if isinstance(given, dict) else {}
    default_thresholds = robot_thresholds(arm) if given is None or isinstance(given, dict) else given
    if given is not None and not isinstance(given, dict):
        _guard(top, "thresholds", lambda: validate_thresholds("thresholds", default_thresholds, arm.n))

    ctrl = top.table_("controller")
    gains = ControllerGains()
    controller_arm = arm
    if ctrl:
        gains = _dataclass_from(ctrl, ControllerGains)
        error = _model_error(ctrl)
        controller_arm = _guard(ctrl, "model_error", lambda: with_model_error(arm, error))
        ctrl.finish()

    # The paper's ellipse is drawn for the paper's arm; another arm gets a joint-space excitation.
    paper_arm = robot_name == DEFAULT_ROBOT and arm.n == 3
    path: EllipsePath | HoldPath | FourierExcitation = EllipsePath() if paper_arm else FourierExcitation()
    path_reader = top.table_("path")
    if path_reader:
        if not paper_arm and not path_reader.has("type"):
            raise path_reader.error(
                "type",
                f"is needed on {robot_name}: a [path] without a type is the paper's ellipse, drawn for the paper's "
                'arm; give type = "excitation" (the default of other robots) or a path that starts at its '
                "end-effector",
            )
        kind = path_reader.string("type", "ellipse" if paper_arm else "excitation")
        if kind not in _PATHS:
            raise path_reader.error("type", f"must be one of {', '.join(_PATHS)}, got {kind!r}")
        path = _dataclass_from(path_reader, _PATHS[kind], skip=("type",))
        path_reader.finish()

    pushes = PAPER_PUSHES if robot_name == DEFAULT_ROBOT else default_pushes(arm, path)
    if top.has("pushes"):
        items = top.raw("pushes")
        if not isinstance(items, list):
            raise top.error("pushes", f"must be an array of tables, got {items!r}")
        parsed = []
        for i, item in enumerate(items):
            if not isinstance(item, dict):
                raise top.error(f"pushes[{i}]", f"must be a table, got {item!r}")
            r = _Reader(item, f"pushes[{i}]", source)
            onset, duration, force = r.number("onset_s"), r.number("duration_s"), r.numbers("force_N")
            for key, value in (("onset_s", onset), ("duration_s", duration), ("force_N", force)):
                if value is None:
                    raise r.error(key, "is required")
            point = r.string("point", "ee")
            names = [c.name for c in arm.description().points]
            if point not in names:
                raise r.error("point", f"the arm has no contact point {point!r}; it has {', '.join(names)}")
            parsed.append(
                _guard(
                    r,
                    "duration_s",
                    lambda o=onset, d=duration, f=force, c=point: Push(o, d, f, c),
                    {"force_world": "force_N"},
                )
            )
            r.finish()
        pushes = tuple(parsed)

    changes_reader = top.table_("changes")
    changes = ArmChanges()
    if changes_reader:
        table_coulomb = None
        given = changes_reader.table.get("coulomb_friction")
        if isinstance(given, str) and given != "robot":
            raise changes_reader.error(
                "coulomb_friction",
                f'must be one number, one per joint, or "robot" (the friction table\'s), got {given!r}',
            )
        if given == "robot":
            changes_reader.raw("coulomb_friction")
            table_coulomb = coulomb_friction_of(robot_name, tuple(j.name for j in as_serial_arm(arm).joints))
            if table_coulomb is None or len(table_coulomb) != arm.n:
                raise changes_reader.error(
                    "coulomb_friction",
                    f'"robot" takes the robot\'s Coulomb levels from its friction table, and {robot_name!r} has '
                    "none there (only the Panda's are identified): give the levels in N m",
                )
        changes = _dataclass_from(changes_reader, ArmChanges, skip=("coulomb_friction",) if table_coulomb else ())
        if table_coulomb is not None:
            changes = replace(changes, coulomb_friction=table_coulomb)
        if changes.payload_announced and not changes.has_payload:
            raise changes_reader.error(
                "payload_announced", "announces a payload, but there is none: give payload_mass_kg (> 0) too"
            )
        changes_reader.finish()

    sensors_reader = top.table_("sensors")
    sensors = _dataclass_from(sensors_reader, SensorConfig) if sensors_reader else SensorConfig()
    if sensors_reader:
        sensors_reader.finish()

    episode_kwargs = {}
    for key in ("duration_s", "settle_s", "event_merge_s"):
        value = top.number(key)
        if value is not None:
            episode_kwargs[key] = value
    for key in ("seed", "detector_decimation", "log_every"):
        value = top.integer(key)
        if value is not None:
            episode_kwargs[key] = value
    arm_window, arm_fraction = top.number("arm_window_s"), top.number("arm_fraction")
    arm_smoothing = top.number("arm_smoothing_s")
    arming = _guard(
        top,
        "arm_window_s" if arm_window is not None else "arm_fraction" if arm_fraction is not None else "arm_smoothing_s",
        lambda: ArmingConfig(
            window_s=ArmingConfig.window_s if arm_window is None else arm_window,
            fraction=ArmingConfig.fraction if arm_fraction is None else arm_fraction,
            smoothing_s=ArmingConfig.smoothing_s if arm_smoothing is None else arm_smoothing,
        ),
        rename={"window_s": "arm_window_s", "fraction": "arm_fraction", "smoothing_s": "arm_smoothing_s"},
    )
    tracking_reader = top.table_("tracking")
    tracking = _dataclass_from(tracking_reader, TrackingBounds) if tracking_reader else TrackingBounds()
    if tracking_reader:
        tracking_reader.finish()
    episode = _guard(
        top,
        "duration_s",
        lambda: EpisodeConfig(
            tracking=tracking,
            arming=arming,
            arm=arm,
            controller_arm=controller_arm,
            gains=gains,
            path=path,
            pushes=pushes,
            sensors=sensors,
            changes=changes,
            **episode_kwargs,
        ),
    )

    # What the episode schedules must fit in it (the same check as at run time, at the generated model's step).
    _guard(top, "duration_s", lambda: check_schedule(episode, TIMESTEP_S))

    detectors_reader = top.table_("detectors")
    specs = []
    if detectors_reader is None:
        nominal = _guard(top, "model_error", lambda: with_model_error(arm, default_error))
        divergence = "stop" if paper_arm else "record"
        specs = [
            replace(s, thresholds=by_name.get(s.name, default_thresholds))
            for s in default_detectors(nominal, divergence)
        ]
        unknown = sorted(set(by_name) - {s.name for s in specs})
        if unknown:
            raise top.error("thresholds", f"the thresholds file names detector {unknown[0]!r}, not in this scenario")
    else:
        if not detectors_reader.table:
            raise top.error("detectors", "is an empty table: name at least one detector, or leave it out for all three")
        for det_name in list(detectors_reader.table):
            r = detectors_reader.table_(det_name)
            assert r is not None
            kind = r.string("kind", det_name)
            if kind not in DETECTOR_KINDS:
                raise r.error("kind", f"unknown detector {kind!r}; choose from {', '.join(DETECTOR_KINDS)}")
            config = _dataclass_from(r, DETECTOR_KINDS[kind][1], skip=("kind",))
            error = _model_error(r, default_error)
            own = r.thresholds("thresholds", arm)
            if isinstance(own, dict):
                if det_name not in own:
                    raise r.error("thresholds", f"the thresholds file has no line for detector {det_name!r}")
                own = own[det_name]
            thresholds = own if own is not None else by_name.get(det_name, default_thresholds)
            on_divergence = r.string("on_divergence", "stop")
            rule_reader = r.table_("state_thresholds")
            rule = None
            if rule_reader is not None:
                rule = _dataclass_from(rule_reader, StateThresholds)
                rule_reader.finish()
            nominal = _guard(r, "model_error", lambda e=error: with_model_error(arm, e))
            specs.append(
                _guard(
                    r,
                    "thresholds",
                    lambda k=kind, c=config, n=nominal, t=thresholds, d=det_name, o=on_divergence, s=rule: DetectorSpec(
                        k, c, arm=n, thresholds=t, name=d, on_divergence=o, state_thresholds=s
                    ),
                )
            )
            r.finish()
        detectors_reader.finish()
    top.finish()
    return Scenario(
        name=name,
        description=description,
        episode=episode,
        detectors=tuple(specs),
        source=source,
        robot=robot_label(choice.name),
    )


def _robot_choice(top: _Reader) -> RobotChoice:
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


def _robot_path(reader: _Reader, name: str) -> str:
    """A robot file's path relative to the scenario file's directory; a name as it is."""
    if not name.endswith((".urdf", ".xml")) or reader.base_dir is None:
        return name
    path = Path(name).expanduser()
    return str(path if path.is_absolute() else reader.base_dir / path)


def _model_error(reader: _Reader, default: float | dict = 0.0) -> float | dict:
    """``model_error``: a fraction, or a table (per-link fractions, or random with a seed)."""
    if not reader.has("model_error"):
        return default
    value = reader.raw("model_error")
    if isinstance(value, dict):
        _guard(reader, "model_error", lambda: with_model_error(ArmParams(), value))
        return value
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise reader.error("model_error", f"must be a fraction or a table, got {value!r}")
    return float(value)


def _guard(reader: _Reader, key: str, make: Any, rename: Mapping[str, str] | None = None) -> Any:
    """``make()``, its :class:`InvalidParameterError` named after the key it came from (``key`` if unknown)."""
    try:
        return make()
    except InvalidParameterError as exc:
        raise _attribute(reader, exc, key, rename) from exc


_TOML_LIMIT = 16 * 2**20  # [bytes]; the built-in scenario files are under 1 kB


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """Parse the TOML file ``path``; one-line :class:`ConfigError` naming the file for anything else.

    Refuses what cannot be read, binary files, text that is not UTF-8 (UTF-16 above all, as some editors
    save) and invalid TOML. ``what`` names the kind of file in the message (``scenario``, ``sweep`` ...).
    """
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{path}: the {what} file is a directory")
    try:
        with open(path, "rb") as f:
            raw = f.read(_TOML_LIMIT + 1)  # bounded: a device or a huge file is not read whole
    except OSError as exc:
        raise ConfigError(f"cannot read {what} file {str(path)!r}: {exc.strerror}") from exc
    if len(raw) > _TOML_LIMIT:
        raise ConfigError(f"{path}: the {what} file is larger than {_TOML_LIMIT // 2**20} MiB: not a {what} file")
    if raw.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE, codecs.BOM_UTF32_LE, codecs.BOM_UTF32_BE)):
        raise ConfigError(
            f"{path}: the {what} file is UTF-16 or UTF-32 text; TOML files must be UTF-8: save it as UTF-8"
        )
    if b"\x00" in raw:
        raise ConfigError(f"{path}: the {what} file is binary (it holds NUL bytes), not TOML text")
    try:
        text = raw.decode("utf-8").removeprefix("\ufeff")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise ConfigError(
            f"{path}: the {what} file is not UTF-8 text (byte 0x{raw[exc.start]:02x} on line {line}, "
            f"offset {exc.start}); "
            "TOML files must be UTF-8"
        ) from exc
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from exc


def load_scenario(path: str | Path, robot: str | None = None) -> Scenario:
    """Read and validate a scenario file (on the robot ``robot`` instead of the file's, if given)."""
    path = Path(path)
    return parse_scenario(
        read_toml(path, "scenario"), source=str(path), name=path.stem, base_dir=path.parent, robot=robot
    )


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


def builtin_scenarios(robot: str | None = None) -> dict[str, Scenario]:
    """The built-in scenarios by name: the files of :data:`SCENARIO_DIR`, and ``paper-collision`` embedded;
    on the robot ``robot`` (default: the paper's arm)."""
    paper = robot in (None, DEFAULT_ROBOT)
    out = {DEFAULT_SCENARIO: Scenario() if paper else parse_scenario({}, "<built-in>", DEFAULT_SCENARIO, robot=robot)}
    if not SCENARIO_DIR.is_dir():  # a broken installation, not an empty list
        raise ConfigError(f"the built-in scenarios are missing (no directory {str(SCENARIO_DIR)!r}): reinstall")
    for path in sorted(SCENARIO_DIR.glob("*.toml")):
        try:
            scenario = load_scenario(path, robot=robot)
        except TestbedError as exc:
            if not paper:  # written for the paper's arm only (its path): not offered on another robot
                continue
            raise ConfigError(f"built-in scenario {path.name} is broken: {exc}") from exc  # pragma: no cover
        out[scenario.name] = scenario
    return out
