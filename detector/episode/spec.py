"""What an episode is: its configuration (the paper's by default) and its detectors, validated.

Data flows one way: simulator -> sensors -> controller and detectors -> logs (:mod:`detector.episode.run`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from detector._validate import fail, non_negative, positive, positive_int, show
from detector.control.controller import ControllerGains
from detector.control.excitation import FourierExcitation
from detector.control.tracking import TrackingBounds
from detector.control.trajectory import CartesianPath, EllipsePath
from detector.detectors import KINDS, BuildContext, Detector
from detector.detectors.registry import build
from detector.episode.loop import LOG_CARTESIAN, LOG_JOINT
from detector.evaluation.arming import ArmingConfig
from detector.evaluation.metrics import EpisodeTruth
from detector.evaluation.thresholds import PAPER_THRESHOLDS, StateThresholds, validate_thresholds
from detector.exceptions import InvalidParameterError
from detector.model.dynamics import AnalyticModel, as_serial_arm
from detector.robot.arm import ArmParams
from detector.robot.description import SerialArm
from detector.sim.changes import ArmChanges
from detector.sim.pushes import PAPER_PUSHES, Push
from detector.sim.sensors import SensorConfig

__all__ = [
    "Arm",
    "DetectorSpec",
    "EpisodeConfig",
    "LOG_FIELDS",
    "build_detector",
    "check_schedule",
    "detector_model",
    "model_has_coulomb",
]

LOG_FIELDS = LOG_JOINT + LOG_CARTESIAN
"""The per-step logs of an episode (:class:`~detector.episode.result.EpisodeResult` has one array of each)."""

Arm = ArmParams | SerialArm


def _thresholds(owner: str, value: object, width: int) -> tuple[float, ...]:
    """Thresholds of a residual of ``width`` entries (n joints, or 1 for a scalar residual): one number or
    one per entry, each > 0; the paper's uniform three (the default) stand for ``width`` equal ones."""
    if isinstance(value, tuple | list) and width != len(value) and len(value) == 3 and len(set(value)) == 1:
        value = value[0]
    return validate_thresholds(owner, value, width)


@dataclass(frozen=True)
class DetectorSpec:
    """One detector of an episode.

    Attributes:
        kind: a registered kind (:data:`detector.detectors.KINDS`: ``momentum``, ``paper``, ``adaptive``,
            ``python`` ...).
        config: its settings (the kind's config class: ``MomentumConfig`` ...); None for the defaults.
        arm: the detector's nominal arm (its model may be wrong: that is the point of adaptation).
        thresholds: T_j [the residual's unit] (section 5: 2 N m), one per entry of the residual (one per
            joint, or one for a scalar residual).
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
        if self.kind not in KINDS:
            raise InvalidParameterError(f"unknown detector {self.kind!r}; choose from {', '.join(KINDS)}")
        config_cls = KINDS[self.kind].config
        if self.config is None:
            object.__setattr__(self, "config", config_cls())
        elif not isinstance(self.config, config_cls):
            raise InvalidParameterError(
                f"detector {self.kind!r} takes a {config_cls.__name__}, got {type(self.config).__name__}"
            )
        width = 1 if getattr(KINDS[self.kind].detector, "scalar", False) else as_serial_arm(self.arm).n
        object.__setattr__(self, "thresholds", _thresholds(f"DetectorSpec({self.kind})", self.thresholds, width))
        if self.on_divergence not in ("stop", "record"):
            problem = f"must be 'stop' or 'record', got {self.on_divergence!r}"
            raise InvalidParameterError(f"DetectorSpec.on_divergence {problem}", field="on_divergence", problem=problem)
        if not self.name:
            object.__setattr__(self, "name", self.kind)
        rule = self.state_thresholds
        if rule is not None and not isinstance(rule, StateThresholds):
            raise InvalidParameterError(f"DetectorSpec.state_thresholds must be a StateThresholds, got {rule!r}")
        if rule is not None and width == 1:
            problem = "follow the state of each joint; a scalar residual has one fixed threshold"
            raise InvalidParameterError(
                f"detector {self.name!r}: state_thresholds {problem}", field="state_thresholds", problem=problem
            )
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
    ``announcements`` are the ``(from, to)`` windows [s] of announced load changes, which detectors that
    use them (the adaptive residual) are told of."""
    context = BuildContext(spec.name, np.array(spec.thresholds, dtype=float), tuple(announcements))
    return build(spec.kind, detector_model(spec), dt_s, spec.config, context)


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

    def truth(self) -> EpisodeTruth:
        """What the evaluation scores against: the pushes, settle and merge times, arming and load changes
        (each announced one with the window of ``changes.announce_window_s``)."""
        changes = self.changes
        loads = tuple((at, changes.announce_window_s, told) for at, told in changes.load_changes())
        return EpisodeTruth(self.pushes, self.settle_s, self.event_merge_s, self.arming, loads)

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
