"""One episode: MuJoCo steps the arm under the controller while detectors watch (paper section 4.5).

Data flows one way: simulator -> sensors -> controller and detectors -> logs. The detectors are passive
(nothing they compute reaches the arm), so several run side by side on the same simulated motion.
"""

from __future__ import annotations

import itertools
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from detector._validate import fail, non_negative, positive, positive_int, show
from detector.control.controller import ControllerGains, control_law
from detector.control.excitation import FourierExcitation
from detector.control.motion import desired_motion
from detector.control.tracking import TrackingBounds
from detector.control.trajectory import CartesianPath, EllipsePath
from detector.detectors import DETECTOR_KINDS, AdaptiveResidual, Detector, PythonConfig, load_python_detector
from detector.episode import loop
from detector.episode.loop import LOG_CARTESIAN, LOG_JOINT, ChunkInputs, Logs, LoopState, MjViews, StepConfig
from detector.evaluation.arming import ArmingConfig
from detector.evaluation.metrics import DetectorMetrics, EpisodeTruth, ResidualRecord, evaluate, push_windows
from detector.evaluation.thresholds import PAPER_THRESHOLDS, StateThresholds, validate_thresholds
from detector.exceptions import DivergenceError, InvalidParameterError, SensorError, TrackingError
from detector.model.dynamics import AnalyticModel, as_serial_arm
from detector.robot.arm import ArmParams
from detector.robot.description import SerialArm
from detector.robot.mjcf_file import INTEGRATORS
from detector.sim.changes import ArmChanges
from detector.sim.pushes import PAPER_PUSHES, Push, force_rows
from detector.sim.sensors import SensorConfig, Sensors
from detector.sim.simulator import Simulator, physics_error

INTEGRATOR_NAMES = {int(v): k for k, v in INTEGRATORS.items()}

__all__ = [
    "DetectorSpec",
    "EpisodeConfig",
    "DetectorTrace",
    "EpisodeResult",
    "run_episode",
    "validate_episode",
    "build_detector",
    "check_schedule",
    "LOG_FIELDS",
]

LOG_FIELDS = LOG_JOINT + LOG_CARTESIAN
"""The per-step logs of an episode (:class:`EpisodeResult` has one array of each)."""

Arm = ArmParams | SerialArm


def _thresholds(owner: str, value: object, n: int) -> tuple[float, ...]:
    """Per-joint thresholds [N m] of an n-joint arm: one number or n, each > 0; the paper's uniform three
    (the default) stand for n equal ones."""
    if isinstance(value, tuple | list) and n != len(value) and len(value) == 3 and len(set(value)) == 1:
        value = value[0]
    return validate_thresholds(owner, value, n)


@dataclass(frozen=True)
class DetectorSpec:
    """One detector of an episode.

    Attributes:
        kind: ``momentum``, ``paper`` or ``adaptive``.
        config: its settings (``MomentumConfig``, ``PaperConfig`` or ``AdaptiveConfig``); None for the
            defaults of the kind.
        arm: the detector's nominal arm (its model may be wrong: that is the point of adaptation).
        thresholds: T_j [N m] (section 5: 2).
        name: the label in every output; the kind by default.
        on_divergence: ``stop`` (the episode stops with :class:`DivergenceError`) or ``record`` (this
            detector stops, its residual and X_hat are NaN from then on, and its trace and summary say when
            and why; the others run on).
        state_thresholds: its alarms judged against thresholds that follow the state
            (:class:`~detector.evaluation.thresholds.StateThresholds`) instead of the fixed ``thresholds``;
            None: fixed (the paper's).
    """

    kind: str
    config: object | None = None
    arm: Arm = field(default_factory=ArmParams)
    thresholds: tuple[float, ...] = PAPER_THRESHOLDS
    name: str = ""
    on_divergence: str = "stop"
    state_thresholds: StateThresholds | None = None

    def __post_init__(self) -> None:
        if self.kind not in DETECTOR_KINDS:
            raise InvalidParameterError(f"unknown detector {self.kind!r}; choose from {', '.join(DETECTOR_KINDS)}")
        config_cls = DETECTOR_KINDS[self.kind][1]
        if self.config is None:
            object.__setattr__(self, "config", config_cls())
        elif not isinstance(self.config, config_cls):
            raise InvalidParameterError(
                f"detector {self.kind!r} takes a {config_cls.__name__}, got {type(self.config).__name__}"
            )
        n = as_serial_arm(self.arm).n
        object.__setattr__(self, "thresholds", _thresholds(f"DetectorSpec({self.kind})", self.thresholds, n))
        if self.on_divergence not in ("stop", "record"):
            problem = f"must be 'stop' or 'record', got {self.on_divergence!r}"
            raise InvalidParameterError(f"DetectorSpec.on_divergence {problem}", field="on_divergence", problem=problem)
        if not self.name:
            object.__setattr__(self, "name", self.kind)
        rule = self.state_thresholds
        if rule is not None and not isinstance(rule, StateThresholds):
            raise InvalidParameterError(f"DetectorSpec.state_thresholds must be a StateThresholds, got {rule!r}")
        if rule is not None and rule.noise_sigmas > 0.0 and not hasattr(self.config, "k"):
            problem = f"needs the detector's observer gain k, which a {type(self.config).__name__} does not have"
            raise InvalidParameterError(
                f"detector {self.name!r}: state_thresholds.noise_sigmas {problem}",
                field="state_thresholds.noise_sigmas",
                problem=problem,
            )

    @property
    def threshold_gains(self) -> np.ndarray:
        """The observer gains k_j [1/s] the noise of its residual scales with (n)."""
        n = len(self.thresholds)
        return np.broadcast_to(np.asarray(getattr(self.config, "k", 0.0), dtype=float), (n,)).copy()


def model_has_coulomb(spec: DetectorSpec) -> bool:
    """Whether the detector's model has the Coulomb term (its config's ``coulomb``; True for a detector
    whose config does not say: the momentum observer's model has f_c as its arm gives it)."""
    return bool(getattr(spec.config, "coulomb", True))


def detector_model(spec: DetectorSpec) -> AnalyticModel:
    """The detector's own nominal model: its arm, with the Coulomb term as its config says."""
    return AnalyticModel(spec.arm, coulomb=model_has_coulomb(spec))


def build_detector(spec: DetectorSpec, dt_s: float, announcements: tuple[tuple[float, float], ...] = ()) -> Detector:
    """Instantiate the detector a spec describes, on its own nominal model (:func:`detector_model`);
    ``announcements`` are the ``(from, to)`` windows [s] of announced load changes, which the adaptive
    residual is told of."""
    cls = DETECTOR_KINDS[spec.kind][0]
    model = detector_model(spec)
    if isinstance(spec.config, PythonConfig):
        return load_python_detector(spec.config, model, dt_s, spec.name)
    if cls is AdaptiveResidual:
        return AdaptiveResidual(
            model,
            dt_s,
            spec.config,  # type: ignore[arg-type]
            thresholds=spec.thresholds,
            announcements=announcements,
        )
    return cls(model, dt_s, spec.config)  # type: ignore[call-arg]


@dataclass(frozen=True)
class EpisodeConfig:
    """Everything about one simulated episode except the detectors; the defaults are the paper's.

    Attributes:
        duration_s: simulated time [s] (section 4.5: 40).
        arm: the simulated arm.
        controller_arm: the controller's nominal arm (eq. 4.1 uses M_hat, C_hat, G_hat).
        gains: k_p, k_d (section 5).
        path: the desired motion: an end-effector path (section 4.2; followed through inverse kinematics) or a
            joint-space :class:`FourierExcitation` (for any arm).
        pushes: the external pushes (section 4.3).
        sensors: sensor imperfections (none by default).
        detector_decimation: detectors run every this many physics steps (1 = at 1 kHz).
        seed: seed of the sensor noise.
        settle_s: after each push, this long [s] still belongs to its window in the metrics.
        changes: what happens to the simulated arm that no detector is told (payload, friction).
        log_every: keep every N-th physics step in the logs, and every N-th detector sample of X_hat (for
            long runs; residuals and alarms are always kept at the detector rate, so no alarm is lost).
        event_merge_s: alarms less than this apart [s] count as one event (a residual hovering at its
            threshold with sensor noise on top crosses it many times within milliseconds).
        arming: from when on each detector's alarms count in the metrics
            (:class:`~detector.evaluation.arming.ArmingConfig`; on by default, 0.5 s at half the
            thresholds); ``ArmingConfig(window_s=0.0)`` counts from the start, as the paper does.
        tracking: the bounds the arm must keep for the episode to be a result
            (:class:`~detector.control.tracking.TrackingBounds`).
    """

    duration_s: float = 40.0
    arm: Arm = field(default_factory=ArmParams)
    controller_arm: Arm = field(default_factory=ArmParams)
    gains: ControllerGains = field(default_factory=ControllerGains)
    path: CartesianPath | FourierExcitation = field(default_factory=EllipsePath)
    pushes: tuple[Push, ...] = PAPER_PUSHES
    sensors: SensorConfig = field(default_factory=SensorConfig)
    detector_decimation: int = 1
    seed: int = 0
    settle_s: float = 1.0
    changes: ArmChanges = field(default_factory=ArmChanges)
    log_every: int = 1
    event_merge_s: float = 0.1
    arming: ArmingConfig = field(default_factory=ArmingConfig)
    tracking: TrackingBounds = field(default_factory=TrackingBounds)

    def __post_init__(self) -> None:
        object.__setattr__(self, "duration_s", positive("EpisodeConfig", "duration_s", self.duration_s))
        object.__setattr__(
            self, "detector_decimation", positive_int("EpisodeConfig", "detector_decimation", self.detector_decimation)
        )
        object.__setattr__(self, "settle_s", non_negative("EpisodeConfig", "settle_s", self.settle_s))
        object.__setattr__(self, "log_every", positive_int("EpisodeConfig", "log_every", self.log_every))
        object.__setattr__(self, "event_merge_s", non_negative("EpisodeConfig", "event_merge_s", self.event_merge_s))
        if not isinstance(self.changes, ArmChanges):
            raise InvalidParameterError(f"EpisodeConfig.changes must be an ArmChanges, got {self.changes!r}")
        if not isinstance(self.arming, ArmingConfig):
            raise InvalidParameterError(f"EpisodeConfig.arming must be an ArmingConfig, got {self.arming!r}")
        if not isinstance(self.tracking, TrackingBounds):
            raise InvalidParameterError(f"EpisodeConfig.tracking must be a TrackingBounds, got {self.tracking!r}")
        object.__setattr__(self, "pushes", tuple(self.pushes))
        for i, push in enumerate(self.pushes):
            if not isinstance(push, Push):
                raise InvalidParameterError(f"EpisodeConfig.pushes[{i}] must be a Push, got {push!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise fail("EpisodeConfig", "seed", f"must be a whole number >= 0, got {show(self.seed)}")

    def left_out_by(self, duration_s: float) -> list[str]:
        """What :meth:`shortened` would leave out of, or cut short in, a ``duration_s`` [s] episode."""
        notes = []
        for i, p in enumerate(self.pushes):
            if p.onset_s >= duration_s:
                notes.append(
                    f"push {i + 1} (at {p.onset_s:g} s) begins after the {duration_s:g} s episode and is left out"
                )
            elif p.end_s > duration_s:
                notes.append(
                    f"push {i + 1} (at {p.onset_s:g} s for {p.duration_s:g} s) would end after the {duration_s:g} s "
                    f"episode and is cut to {duration_s - p.onset_s:g} s"
                )
        if self.changes.has_payload and self.changes.payload_at_s >= duration_s:
            notes.append(
                f"the payload (at {self.changes.payload_at_s:g} s) comes after the {duration_s:g} s episode "
                "and is left out"
            )
        return notes

    def shortened(self, duration_s: float) -> EpisodeConfig:
        """This episode cut to ``duration_s`` [s], without the pushes and payload that would come after it.

        An episode that schedules something after its end is refused when it runs; this is the explicit way
        to take a shorter look at a longer scenario (``collision-testbed run --duration`` prints what it
        leaves out). A push that begins before the new end but would last beyond it is cut to end with the
        episode (and :meth:`left_out_by` says so).
        """
        pushes = tuple(
            p if p.end_s <= duration_s else replace(p, duration_s=duration_s - p.onset_s)
            for p in self.pushes
            if p.onset_s < duration_s
        )
        changes = self.changes
        if changes.has_payload and changes.payload_at_s >= duration_s:
            changes = replace(changes, payload_mass_kg=0.0, payload_at_s=0.0)
        return replace(self, duration_s=duration_s, pushes=pushes, changes=changes)


@dataclass
class DetectorTrace:
    """What one detector produced: its samples, residuals, adapted parameters and metrics.

    Attributes:
        spec: the detector.
        t: sample times, M [s].
        residual: M x n [N m], r -> tau_ext.
        parameters: adapted X_hat at the times ``parameters_t`` (every ``log_every``-th sample), or None
            for a fixed-parameter detector.
        adapting: M, whether the sample adapted the parameters.
        q_sensed: M x n, the sensed positions it saw [rad].
        metrics: detection, false alarms, envelope (:func:`detector.evaluation.metrics.evaluate`).
        base_names: names of the base parameters (the columns of ``parameters``).
        diverged_at_s: when the detector diverged (``on_divergence = "record"``), else None.
        divergence: what diverged, else None.
        parameters_t: the times of the rows of ``parameters`` [s].
        threshold_series: T_j(t), M x n [N m], with state-dependent thresholds
            (:attr:`DetectorSpec.state_thresholds`); None: the fixed ``spec.thresholds``.
    """

    spec: DetectorSpec
    t: np.ndarray
    residual: np.ndarray
    parameters: np.ndarray | None
    adapting: np.ndarray
    q_sensed: np.ndarray
    metrics: DetectorMetrics
    base_names: tuple[str, ...]
    diverged_at_s: float | None = None
    divergence: str | None = None
    parameters_t: np.ndarray | None = None
    threshold_series: np.ndarray | None = None


@dataclass(frozen=True)
class ArmState:
    """What the step loop measured of the simulated arm itself (:class:`~detector.control.tracking.TrackingBounds`).

    Attributes:
        max_tracking_error_rad: per joint, the largest true ``|q - q_d|`` on contact-free steps [rad].
        saturated_s: per joint, how long its command was on its effort limit in all [s].
        longest_saturation_s: per joint, the longest such stretch [s].
        contact_s: how long the arm's own geometry touched [s] (a user's file keeps its collision geoms).
        first_contact_s: when it first did [s], None if never.
        failure: the first failure the episode ran on past (``tracking.allow``), in one line; None if none.
        timestep_s: the physics step it was simulated at [s].
        integrator: MuJoCo's integrator it was simulated with (``Euler``, ``implicitfast`` ...).
    """

    max_tracking_error_rad: tuple[float, ...]
    saturated_s: tuple[float, ...]
    longest_saturation_s: tuple[float, ...]
    contact_s: float = 0.0
    first_contact_s: float | None = None
    failure: str | None = None
    timestep_s: float = 0.001
    integrator: str = "Euler"


@dataclass
class EpisodeResult:
    """The time series of an episode at the physics rate, and each detector's trace.

    All arrays have one row per logged physics step k (every step unless ``log_every`` says otherwise),
    describing the state at ``t[k]`` and the torque and force applied during the step that follows.
    """

    config: EpisodeConfig
    t: np.ndarray  # N [s]
    q: np.ndarray  # N x n true joint positions [rad]
    qd: np.ndarray  # N x n true joint velocities [rad/s]
    q_sensed: np.ndarray  # N x n [rad]
    qd_sensed: np.ndarray  # N x n [rad/s]
    q_des: np.ndarray  # N x n [rad]
    qd_des: np.ndarray  # N x n [rad/s]
    qdd_des: np.ndarray  # N x n [rad/s^2]
    tau: np.ndarray  # N x n commanded = applied torque [N m]
    tau_ext: np.ndarray  # N x n true external torque sum J_c^T F [N m]
    force: np.ndarray  # N x 3 the pushes' summed force [N], world (each at its contact point)
    ee: np.ndarray  # N x 3 end-effector position [m], world
    ee_des: np.ndarray  # N x 3 desired end-effector position [m], world
    detectors: dict[str, DetectorTrace]
    wall_time_s: float
    mujoco_warnings: dict[str, int]
    engine: str = "compiled"  # the step loop that produced it (one since issue 12)
    arm_state: ArmState | None = None  # tracking, saturation and contacts of the simulated arm

    def true_parameters(self, name: str, t_s: float | None = None) -> np.ndarray:
        """The simulated arm's base parameters X at ``t_s`` [s] (default: the end), as detector ``name``'s
        model parameterizes them: what its adaptation should find. The arm as its changes left it (payload
        attached, viscous friction drifted), with the changes' Coulomb friction (MuJoCo's frictionloss) as
        the level f_c of the model's smooth term."""
        spec = self.detectors[name].spec
        t_s = self.config.duration_s if t_s is None else t_s
        arm = as_serial_arm(self.config.changes.arm_at(self.config.arm, t_s))
        arm = arm.with_friction(coulomb=self.config.changes.coulomb_of(arm))
        return detector_model(spec).with_arm(arm).parameters()

    @property
    def qdd(self) -> np.ndarray:
        """Actual joint accelerations by differences of the true velocity, N x n [rad/s^2]."""
        out = np.zeros_like(self.qd)
        out[:-1] = np.diff(self.qd, axis=0) / (self.t[1] - self.t[0])
        out[-1] = out[-2]
        return out


class _Plan:
    """Everything the episode needs, built and validated once, before anything runs."""

    def __init__(self, config: EpisodeConfig, detectors: Sequence[DetectorSpec]) -> None:
        names = [spec.name for spec in detectors]
        if len(set(names)) != len(names):
            raise InvalidParameterError(f"detector names must differ, got {names}")
        self.config = config
        self.specs = tuple(detectors)
        self.arm = as_serial_arm(config.arm)
        self.n = self.arm.n
        for who, other in [
            ("controller_arm", config.controller_arm),
            *((f"detector {s.name!r}", s.arm) for s in self.specs),
        ]:
            m = as_serial_arm(other).n
            if m != self.n:
                raise InvalidParameterError(
                    f"the {who} has {m} joints but the simulated arm has {self.n}: they must describe the same robot"
                )
        self.sim = Simulator(config.arm)
        self.dt = self.sim.dt_s
        self.n_steps = round(config.duration_s / self.dt)
        check_schedule(config, self.dt)
        self.decimation = config.detector_decimation
        self.controller_model = AnalyticModel(config.controller_arm)
        self.trajectory = desired_motion(self.controller_model, config.path, np.array(self.arm.q_home))
        self.sensors = Sensors(config.sensors, seed=config.seed, n=self.n)
        self.changes = config.changes.per_joint(self.n)
        told = config.changes.announcements()
        self.detectors = [build_detector(spec, self.dt * self.decimation, told) for spec in self.specs]
        self.detector_models = [d.model for d in self.detectors]
        self.push_points = []
        for i, push in enumerate(config.pushes):
            try:
                point = self.arm.point(push.point)
            except InvalidParameterError as exc:
                raise InvalidParameterError(str(exc), field=f"pushes[{i}].point") from None
            self.push_points.append(self.sim.point_in_body(point.name))
        changes = config.changes
        self.payload_step = round(changes.payload_at_s / self.dt) if changes.has_payload else None
        self.log_every = config.log_every
        self.n_log = -(-self.n_steps // self.log_every)
        self.n_det = -(-self.n_steps // self.decimation)
        self.n_param_log = -(-self.n_det // self.log_every)
        self._check_memory()

    def log_bytes(self, log_every: int | None = None) -> int:
        """What the episode's logs take in memory [bytes] with ``log_every`` (default: the episode's).

        The physics-rate logs (``LOG_FIELDS``, N x n or N x 3 each, and their times), per detector its
        residual, gate and time at the detector rate and, for adapting detectors, X_hat at every
        ``log_every``-th sample, the sensed positions (and velocities, for thresholds that follow them)
        at the detector rate, and the thresholds that follow the state (with their temporaries).
        """
        every = self.log_every if log_every is None else log_every
        n_log = -(-self.n_steps // every)
        n_param = -(-self.n_det // every)
        physics = n_log * (len(LOG_JOINT) * self.n + len(LOG_CARTESIAN) * 3 + 1) * 8
        per_detector = self.n_det * (self.n * 8 + 1 + 8)  # residual, gate, time
        parameters = sum(n_param * d.model.base.size * 8 for d in self.detectors if d.parameters is not None)
        sensed = self.n_det * self.n * 8 * (2 if self.keeps_velocity else 1)  # q (and qd) at the detector rate
        # T_j(t) of each detector whose thresholds follow the state, and two temporaries of its size
        following = sum(1 for s in self.specs if s.state_thresholds is not None and s.state_thresholds.active)
        series = following * self.n_det * self.n * 8 + (2 * self.n_det * self.n * 8 if following else 0)
        return physics + len(self.detectors) * per_detector + sensed + parameters + series

    @property
    def keeps_velocity(self) -> bool:
        """Whether a detector's thresholds follow the sensed velocity, which is then kept at its rate."""
        return any(s.state_thresholds is not None and s.state_thresholds.velocity_gain > 0.0 for s in self.specs)

    def _check_memory(self) -> None:
        """Refuse, before any work, an episode whose logs would not fit in the memory available."""
        need = self.log_bytes()
        available = available_memory_bytes()
        if available is None or need <= available:
            return
        config = self.config
        hint = next(
            (
                f"log_every = {e} needs about {_gib(self.log_bytes(e))}"
                for e in (10, 100, 1000)
                if self.log_bytes(e) <= available
            ),
            None,
        )
        advice = (
            f"keep every N-th step with the scenario key log_every ({hint}) or shorten the episode"
            if hint
            else "shorten the episode or raise detector_decimation (residuals are kept at the detector rate)"
        )
        raise InvalidParameterError(
            f"a {config.duration_s:g} s episode ({self.n_steps} steps of {self.dt:g} s, log_every = "
            f"{config.log_every}) would keep about {_gib(need)} of logs in memory, more than the "
            f"{_gib(available)} available: {advice}",
            field="duration_s",
        )

    def reset(self) -> None:
        """The simulated arm at rest at q0 with its Coulomb friction and the episode's on top."""
        self.sim.reset(np.array(self.arm.q_home))
        if any(self.changes.coulomb_friction):
            self.sim.set_coulomb_friction(self.changes.coulomb_of(self.arm))

    def attach_payload(self) -> None:
        """Attach the payload to the simulated arm at its end-effector (at ``payload_step``)."""
        self.sim.add_point_mass(self.config.changes.payload_mass_kg, self.arm.ee.name)

    def contact_free(self, k0: int, k1: int) -> np.ndarray:
        """Per step of [k0, k1), whether no push acts and none ended less than ``settle_s`` before."""
        return ~push_windows(np.arange(k0, k1) * self.dt, self.config.pushes, self.config.settle_s)

    def force_rows(self, k0: int, k1: int) -> np.ndarray:
        """Each push's force over steps [k0, k1) [N], world: P x rows x 3."""
        if not self.config.pushes:
            return np.zeros((0, k1 - k0, 3))
        return np.stack([force_rows((push,), k0, k1, self.dt) for push in self.config.pushes])


def check_schedule(cfg: EpisodeConfig, dt: float) -> None:
    """Everything the episode schedules must happen within it, on whole physics steps of ``dt`` [s].

    Raises:
        InvalidParameterError: an episode shorter than two steps; a push beginning at or after the end,
            ending after it, or shorter than half a step; a payload at or after the end; a sensor latency
            not shorter than the episode. Its ``field`` names what to change (``pushes[0].duration_s``).
    """
    n_steps = round(cfg.duration_s / dt)
    if n_steps < 2:
        raise InvalidParameterError(
            f"EpisodeConfig.duration_s = {cfg.duration_s:g} s is shorter than two physics steps ({dt:g} s)",
            field="duration_s",
            problem=f"{cfg.duration_s:g} s is shorter than two physics steps ({dt:g} s)",
        )
    for i, push in enumerate(cfg.pushes):
        if push.onset_s >= cfg.duration_s:
            raise InvalidParameterError(
                f"push {i + 1} begins at {push.onset_s:g} s, not before the end of the {cfg.duration_s:g} s "
                "episode: lengthen the episode or drop the push (--no-push, --push, a scenario's [[pushes]])",
                field=f"pushes[{i}].onset_s",
            )
        k0, k1 = push.window_steps(dt)
        if k1 <= k0:
            raise InvalidParameterError(
                f"push {i + 1} lasts {push.duration_s:g} s, less than half a physics step "
                f"({dt:g} s): it would never act",
                field=f"pushes[{i}].duration_s",
            )
        if k1 > n_steps:
            raise InvalidParameterError(
                f"push {i + 1} (at {push.onset_s:g} s for {push.duration_s:g} s) ends at {push.end_s:g} s, after "
                f"the end of the {cfg.duration_s:g} s episode: shorten the push or lengthen the episode",
                field=f"pushes[{i}].duration_s",
            )
    changes = cfg.changes
    if changes.has_payload and changes.payload_at_s >= cfg.duration_s:
        raise InvalidParameterError(
            f"the payload is attached at {changes.payload_at_s:g} s, not before the end of the "
            f"{cfg.duration_s:g} s episode",
            field="changes.payload_at_s",
        )
    latency = cfg.sensors.latency_steps
    if latency >= n_steps:
        raise InvalidParameterError(
            f"the sensor latency of {latency} steps ({latency * dt:g} s) is not shorter than the "
            f"{cfg.duration_s:g} s episode: no reading would ever reach the controller and the detectors",
            field="sensors.latency_steps",
        )


def available_memory_bytes() -> int | None:
    """Memory available to a new allocation [bytes]: ``MemAvailable`` of /proc/meminfo, else the physical
    memory (``sysconf``), else None (unknown: nothing is refused)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, OSError, ValueError):
        return None


def _gib(n_bytes: int) -> str:
    return f"{n_bytes / 2**30:.1f} GiB" if n_bytes >= 2**30 else f"{n_bytes / 2**20:.0f} MiB"


def validate_episode(config: EpisodeConfig, detectors: Sequence[DetectorSpec]) -> None:
    """Everything :func:`run_episode` checks before it simulates (the schedule, the path in reach, each
    detector's settings, the memory its logs need), without simulating: raises what it would raise."""
    _Plan(config, detectors)


def run_episode(
    config: EpisodeConfig,
    detectors: Sequence[DetectorSpec],
    progress: Callable[[float], None] | None = None,
) -> EpisodeResult:
    """Simulate one episode with the given detectors side by side.

    Args:
        config: the scenario.
        detectors: the detectors (names must differ).
        progress: called with the fraction done, after every chunk of simulated time.

    Raises:
        InvalidParameterError: duplicate detector names, arms of different sizes, a push at a point the
            arm does not have.
        TrajectoryError: the path is out of reach or singular somewhere in the episode (checked every
            10 ms before the simulation starts).
        SensorError: a sensor reading is not finite.
        PhysicsError: MuJoCo warned or the state became non-finite.
        DivergenceError: a detector with ``on_divergence = "stop"`` diverged.
    """
    wall_start = time.perf_counter()
    plan = _Plan(config, detectors)
    raw = _simulate(plan, progress)
    return _assemble(plan, raw, time.perf_counter() - wall_start)


def _loop_records(plan: _Plan) -> tuple[MjViews, StepConfig, LoopState]:
    """The step loop's views of MuJoCo's memory, its configuration and its state, for ``plan``."""
    config, sim, dt, n = plan.config, plan.sim, plan.dt, plan.n
    model, data = sim.model, sim.data
    lat = config.sensors.latency_steps
    mj = MjViews(
        model=np.uint64(model._address),
        data=np.uint64(data._address),
        sensordata=data.sensordata,
        ctrl=data.ctrl,
        xfrc_applied=data.xfrc_applied,
        xpos=data.xpos,
        xmat=data.xmat,
        xipos=data.xipos,
        site_xpos=data.site_xpos,
        qpos=data.qpos,
        qvel=data.qvel,
        warnings=sim.warning_counts,
        dof_damping=model.dof_damping,
    )
    cfg = StepConfig(
        dt=dt,
        decimation=plan.decimation,
        latency=lat,
        quantum=plan.sensors.quantum_rad,
        log_every=plan.log_every,
        ee_site=sim.site_id("ee"),
        law=control_law(plan.controller_model, config.gains),
        push_body=np.array([b for b, _ in plan.push_points], dtype=np.int64),
        push_point=np.array([p for _, p in plan.push_points], dtype=float).reshape(-1, 3),
        viscous0=np.array(plan.arm.viscous_friction, dtype=float),
        viscous_rate=np.array(plan.changes.viscous_friction_rate, dtype=float),
        drift=bool(any(plan.changes.viscous_friction_rate)),
        effort=np.array(plan.arm.effort_limits, dtype=float),
        track_bound=config.tracking.max_error_rad,
        saturation_steps=max(1, round(config.tracking.max_saturation_s / dt)),
        stop_on_failure=not config.tracking.allow,
        contact_sensor=plan.sim.contact_sensor,
    )
    st = LoopState(
        state_ring=np.zeros((lat + 1, 2 * n)),
        torque_ring=np.zeros((lat + 1, n)),
        counters=np.zeros(2, dtype=np.int64),
        q_s=np.zeros(n),
        qd_s=np.zeros(n),
        tau_s=np.zeros(n),
        tau=np.zeros(n),
        tau_ext=np.zeros(n),
        cmd=np.zeros(n),
        rot=np.zeros((n, 3, 3)),
        org=np.zeros((n, 3)),
        chain=np.zeros((n, 2 * n + 2, 6)),
        point=np.zeros(3),
        jacp=np.zeros((3, model.nv)),
        jacr=np.zeros((3, model.nv)),
        status=np.zeros(4, dtype=np.int64),
        track=np.zeros(n),
        saturation=np.zeros((3, n), dtype=np.int64),
        contacts=np.array([0, -1], dtype=np.int64),
        failure=np.zeros(4, dtype=np.int64),
    )
    return mj, cfg, st


def _simulate(plan: _Plan, progress: Callable[[float], None] | None) -> dict:
    """The episode, chunk by chunk: the compiled step loop, then each detector over its samples."""
    config, dt, n = plan.config, plan.dt, plan.n
    plan.trajectory.check(config.duration_s)
    plan.trajectory.reset()
    logs = Logs(np.zeros((len(LOG_JOINT), plan.n_log, n)), np.zeros((len(LOG_CARTESIAN), plan.n_log, 3)))
    mj, cfg, st = _loop_records(plan)
    dets = plan.detectors
    m_det = plan.n_det
    det_r = [np.zeros((m_det, n)) for _ in dets]
    det_gate = [np.zeros(m_det, dtype=bool) for _ in dets]
    det_x = [np.zeros((plan.n_param_log, d.model.base.size)) if d.parameters is not None else None for d in dets]
    det_q = np.zeros((m_det, n))
    det_qd = np.zeros((m_det, n)) if plan.keeps_velocity else None
    diverged: list[tuple[float, str] | None] = [None] * len(dets)
    per_chunk = -(-loop.CHUNK_STEPS // plan.decimation) + 1
    stream = loop.Stream(np.zeros((per_chunk, n)), np.zeros((per_chunk, n)), np.zeros((per_chunk, n)))
    plan.reset()
    splits = [plan.payload_step] if plan.payload_step is not None and plan.payload_step < plan.n_steps else []
    bounds = sorted({*range(0, plan.n_steps, loop.CHUNK_STEPS), plan.n_steps, *splits})
    for k0, k1 in itertools.pairwise(bounds):
        if k0 == plan.payload_step:
            plan.attach_payload()
        desired, ee_desired = plan.trajectory.sample(np.arange(k0, k1) * dt)
        inputs = ChunkInputs(
            desired=desired,
            ee_desired=ee_desired,
            force=plan.force_rows(k0, k1),
            noise=plan.sensors.noise(k1 - k0),
            free=plan.contact_free(k0, k1),
        )
        m = int(loop.run_chunk(k0, k1, mj, cfg, inputs, st, logs, stream))
        i0 = int(st.counters[1]) - m
        det_q[i0 : i0 + m] = stream.q[:m]
        if det_qd is not None:
            det_qd[i0 : i0 + m] = stream.qd[:m]
        for j, det in enumerate(dets):
            # Each detector over the chunk's samples, in its own loop (compiled for the built-in ones);
            # X_hat goes to the rows of the samples whose index is a multiple of log_every.
            x = det_x[j]
            first = -(-i0 // plan.log_every)
            params = x[first : first + det.logged_rows(m, plan.log_every)] if x is not None else None
            rows = slice(i0, i0 + m)
            q, qd, tau = stream.q[:m], stream.qd[:m], stream.tau[:m]
            out = det.run(q, qd, tau, det_r[j][rows], det_gate[j][rows], params, plan.log_every)
            if out is not None and diverged[j] is None:
                if plan.specs[j].on_divergence == "stop":
                    raise DivergenceError(out.message)
                diverged[j] = (out.time_s, out.message)
        if st.status[0] != loop.OK:
            _raise_status(plan, st)
        if progress is not None:
            progress(k1 / plan.n_steps)
    return {
        "log": {name: logs.joint[i] for i, name in enumerate(LOG_JOINT)}
        | {name: logs.cartesian[i] for i, name in enumerate(LOG_CARTESIAN)},
        "residuals": det_r,
        "parameters": det_x,
        "adapting": det_gate,
        "q_sensed": det_q,
        "qd_sensed": det_qd,
        "diverged": diverged,
        "arm_state": _arm_state(plan, st),
    }


def _arm_state(plan: _Plan, st: LoopState) -> ArmState:
    """What the loop measured of the arm itself: tracking, saturation, contacts, the failure it let pass."""
    failure = _failure_message(plan, st.failure, st.track) if st.failure[0] != loop.OK else None
    return ArmState(
        max_tracking_error_rad=tuple(float(v) for v in st.track),
        saturated_s=tuple(float(v) * plan.dt for v in st.saturation[1]),
        longest_saturation_s=tuple(float(v) * plan.dt for v in st.saturation[2]),
        contact_s=float(st.contacts[0]) * plan.dt,
        first_contact_s=None if st.contacts[1] < 0 else float(st.contacts[1]) * plan.dt,
        failure=failure,
        timestep_s=plan.dt,
        integrator=INTEGRATOR_NAMES.get(int(plan.sim.model.opt.integrator), "unknown"),
    )


def _failure_message(plan: _Plan, status: np.ndarray, track: np.ndarray) -> str:
    """The line of a lost tracking, a saturation or a contact (``status = [code, step, a, b]``; ``track``
    the largest contact-free error of each joint so far [rad])."""
    code, k, a, _ = (int(v) for v in status)
    t = k * plan.dt
    bounds = plan.config.tracking
    joint = plan.arm.joints[a].name if code in (loop.TRACKING, loop.SATURATED) else ""
    if code == loop.TRACKING:
        return (
            f"the arm lost its path: joint {a + 1} ({joint}) passed {bounds.max_error_rad:g} rad from it at "
            f"t = {t:.3f} s with no push acting (tracking.max_error_rad; largest error so far "
            f"{float(track[a]):.3g} rad)"
        )
    if code == loop.SATURATED:
        return (
            f"joint {a + 1} ({joint}) has been commanded its effort limit of {plan.arm.joints[a].effort_limit:g} N m "
            f"for {bounds.max_saturation_s:g} s at t = {t:.3f} s (tracking.max_saturation_s): the controller no "
            "longer linearizes the arm"
        )
    return (
        f"the arm's geometry touched{plan.sim.contact_names()} ({a} contact(s) at t = {t:.3f} s), a contact the "
        "ground truth has no torque for; the scenario's path or home pose runs the arm into itself or its base"
    )


def _raise_status(plan: _Plan, st: LoopState) -> None:
    code, k, a, b = (int(v) for v in st.status)
    t = k * plan.dt
    if code in (loop.TRACKING, loop.SATURATED, loop.CONTACT):
        hint = "; what follows is no result (tracking.allow = true runs on and reports it)"
        raise TrackingError(_failure_message(plan, st.status, st.track) + hint)
    if code == loop.PHYSICS:
        info = int(plan.sim.data.warning[a].lastinfo) if a >= 0 else 0
        raise physics_error(k, t, a, info, plan.force_rows(k, k + 1).sum(axis=0)[0])
    channel = ("position", "velocity", "torque")[a]
    value = plan.sim.data.sensordata[plan.n * a + b]
    raise SensorError(f"joint {b + 1} {channel} sensor read {float(value)} at t = {t:.3f} s")


def _assemble(plan: _Plan, raw: dict, wall_time_s: float) -> EpisodeResult:
    """Metrics and traces from the raw logs of either loop."""
    config = plan.config
    t = np.arange(plan.n_log) * plan.dt * plan.log_every
    t_det = np.arange(plan.n_det) * plan.dt * plan.decimation
    traces = {}
    for j, (spec, model) in enumerate(zip(plan.specs, plan.detector_models, strict=True)):
        residual = raw["residuals"][j]
        rule = spec.state_thresholds
        series = None
        if rule is not None and rule.active:
            series = rule.series(
                np.asarray(spec.thresholds),
                model,
                spec.threshold_gains,
                raw["q_sensed"],
                raw["qd_sensed"],
                config.sensors.velocity_noise_std,
            )
        record = ResidualRecord(
            t_det, residual, spec.thresholds, raw["q_sensed"], model, name=spec.name, threshold_series=series
        )
        metrics = evaluate(record, EpisodeTruth.of(config))
        traces[spec.name] = DetectorTrace(
            spec=spec,
            t=t_det,
            residual=residual,
            parameters=raw["parameters"][j],
            adapting=raw["adapting"][j],
            q_sensed=raw["q_sensed"],
            metrics=metrics,
            base_names=model.base.names,
            diverged_at_s=raw["diverged"][j][0] if raw["diverged"][j] else None,
            divergence=raw["diverged"][j][1] if raw["diverged"][j] else None,
            parameters_t=t_det[:: plan.log_every] if raw["parameters"][j] is not None else None,
            threshold_series=series,
        )
    return EpisodeResult(
        config=config,
        t=t,
        detectors=traces,
        wall_time_s=wall_time_s,
        mujoco_warnings=plan.sim.warnings(),
        arm_state=raw["arm_state"],
        **raw["log"],
    )
