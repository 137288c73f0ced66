"""One episode: MuJoCo steps the arm under the controller while detectors watch (paper section 4.5).

Data flows one way: simulator -> sensors -> controller and detectors -> logs. The detectors are passive
(nothing they compute reaches the arm), so several run side by side on the same simulated motion.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from detector._validate import non_negative, positive, positive_int
from detector.arm import N_JOINTS, ArmParams
from detector.controller import ComputedTorqueController, ControllerGains
from detector.detectors import DETECTOR_KINDS, AdaptiveResidual, Detector
from detector.dynamics import AnalyticModel
from detector.exceptions import InvalidParameterError
from detector.metrics import DetectorMetrics, evaluate
from detector.pushes import PAPER_PUSHES, Push, force_at
from detector.sensors import SensorConfig, Sensors
from detector.simulator import Simulator
from detector.thresholds import PAPER_THRESHOLDS, validate_thresholds
from detector.trajectory import CartesianPath, EllipsePath, JointTrajectory

__all__ = ["DetectorSpec", "EpisodeConfig", "DetectorTrace", "EpisodeResult", "run_episode", "build_detector"]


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
    """

    kind: str
    config: object | None = None
    arm: ArmParams = field(default_factory=ArmParams)
    thresholds: tuple[float, float, float] = PAPER_THRESHOLDS
    name: str = ""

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
        object.__setattr__(self, "thresholds", validate_thresholds(f"DetectorSpec({self.kind})", self.thresholds))
        if not self.name:
            object.__setattr__(self, "name", self.kind)


def build_detector(spec: DetectorSpec, dt_s: float) -> Detector:
    """Instantiate the detector a spec describes, on its own nominal model."""
    cls = DETECTOR_KINDS[spec.kind][0]
    model = AnalyticModel(spec.arm)
    if cls is AdaptiveResidual:
        return AdaptiveResidual(model, dt_s, spec.config, thresholds=spec.thresholds)  # type: ignore[arg-type]
    return cls(model, dt_s, spec.config)  # type: ignore[call-arg]


@dataclass(frozen=True)
class EpisodeConfig:
    """Everything about one simulated episode except the detectors; the defaults are the paper's.

    Attributes:
        duration_s: simulated time [s] (section 4.5: 40).
        arm: the simulated arm.
        controller_arm: the controller's nominal arm (eq. 4.1 uses M_hat, C_hat, G_hat).
        gains: k_p, k_d (section 5).
        path: the desired end-effector path (section 4.2).
        pushes: the external pushes (section 4.3).
        sensors: sensor imperfections (none by default).
        detector_decimation: detectors run every this many physics steps (1 = at 1 kHz).
        seed: seed of the sensor noise.
        settle_s: after each push, this long [s] still belongs to its window in the metrics.
    """

    duration_s: float = 40.0
    arm: ArmParams = field(default_factory=ArmParams)
    controller_arm: ArmParams = field(default_factory=ArmParams)
    gains: ControllerGains = field(default_factory=ControllerGains)
    path: CartesianPath = field(default_factory=EllipsePath)
    pushes: tuple[Push, ...] = PAPER_PUSHES
    sensors: SensorConfig = field(default_factory=SensorConfig)
    detector_decimation: int = 1
    seed: int = 0
    settle_s: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "duration_s", positive("EpisodeConfig", "duration_s", self.duration_s))
        object.__setattr__(
            self, "detector_decimation", positive_int("EpisodeConfig", "detector_decimation", self.detector_decimation)
        )
        object.__setattr__(self, "settle_s", non_negative("EpisodeConfig", "settle_s", self.settle_s))
        object.__setattr__(self, "pushes", tuple(self.pushes))
        for i, push in enumerate(self.pushes):
            if not isinstance(push, Push):
                raise InvalidParameterError(f"EpisodeConfig.pushes[{i}] must be a Push, got {push!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise InvalidParameterError(f"EpisodeConfig.seed must be a whole number >= 0, got {self.seed!r}")


@dataclass
class DetectorTrace:
    """What one detector produced: its samples, residuals, adapted parameters and metrics.

    Attributes:
        spec: the detector.
        t: sample times, M [s].
        residual: M x 3 [N m], r -> tau_ext.
        parameters: M x c adapted X_hat, or None for a fixed-parameter detector.
        adapting: M, whether the sample adapted the parameters.
        q_sensed: M x 3, the sensed positions it saw [rad].
        metrics: detection, false alarms, envelope (:func:`detector.metrics.evaluate`).
        base_names: names of the base parameters (the columns of ``parameters``).
    """

    spec: DetectorSpec
    t: np.ndarray
    residual: np.ndarray
    parameters: np.ndarray | None
    adapting: np.ndarray
    q_sensed: np.ndarray
    metrics: DetectorMetrics
    base_names: tuple[str, ...]


@dataclass
class EpisodeResult:
    """The time series of an episode at the physics rate, and each detector's trace.

    All arrays have one row per physics step k, describing the state at ``t[k] = k dt`` and the torque
    and force applied during the step that follows.
    """

    config: EpisodeConfig
    t: np.ndarray  # N [s]
    q: np.ndarray  # N x 3 true joint positions [rad]
    qd: np.ndarray  # N x 3 true joint velocities [rad/s]
    q_sensed: np.ndarray  # N x 3 [rad]
    qd_sensed: np.ndarray  # N x 3 [rad/s]
    q_des: np.ndarray  # N x 3 [rad]
    qd_des: np.ndarray  # N x 3 [rad/s]
    qdd_des: np.ndarray  # N x 3 [rad/s^2]
    tau: np.ndarray  # N x 3 commanded = applied torque [N m]
    tau_ext: np.ndarray  # N x 3 true external torque J^T F [N m]
    force: np.ndarray  # N x 3 true end-effector force [N], world
    ee: np.ndarray  # N x 3 end-effector position [m], world
    ee_des: np.ndarray  # N x 3 desired end-effector position [m], world
    detectors: dict[str, DetectorTrace]
    wall_time_s: float
    mujoco_warnings: dict[str, int]

    @property
    def qdd(self) -> np.ndarray:
        """Actual joint accelerations by differences of the true velocity, N x 3 [rad/s^2]."""
        out = np.zeros_like(self.qd)
        out[:-1] = np.diff(self.qd, axis=0) / (self.t[1] - self.t[0])
        out[-1] = out[-2]
        return out


def run_episode(
    config: EpisodeConfig,
    detectors: Sequence[DetectorSpec],
    progress: Callable[[float], None] | None = None,
) -> EpisodeResult:
    """Simulate one episode with the given detectors side by side.

    Args:
        config: the scenario.
        detectors: the detectors (names must differ).
        progress: called with the fraction done, about a hundred times per episode.

    Raises:
        InvalidParameterError: duplicate detector names.
        TrajectoryError: the path is out of reach or singular somewhere in the episode (checked before the
            simulation starts).
        SensorError: a sensor reading is not finite.
        DivergenceError: an adaptive detector diverged.
    """
    names = [spec.name for spec in detectors]
    if len(set(names)) != len(names):
        raise InvalidParameterError(f"detector names must differ, got {names}")
    wall_start = time.perf_counter()
    sim = Simulator(config.arm)
    dt = sim.dt_s
    n_steps = round(config.duration_s / dt)
    controller_model = AnalyticModel(config.controller_arm)
    controller = ComputedTorqueController(controller_model, config.gains)
    trajectory = JointTrajectory(controller_model, config.path, np.array(config.arm.q_home))
    trajectory.check(config.duration_s)
    sensors = Sensors(config.sensors, seed=config.seed)
    decimation = config.detector_decimation
    dets = [build_detector(spec, dt * decimation) for spec in detectors]

    n = N_JOINTS
    log = {name: np.zeros((n_steps, n)) for name in EpisodeResult.__dataclass_fields__ if name not in _NOT_LOGGED}
    n_det = (n_steps + decimation - 1) // decimation
    det_r = [np.zeros((n_det, n)) for _ in dets]
    det_x = [np.zeros((n_det, d.model.base.size)) if d.parameters is not None else None for d in dets]
    det_gate = [np.zeros(n_det, dtype=bool) for _ in dets]
    det_q = np.zeros((n_det, n))
    t = np.arange(n_steps) * dt

    sim.reset(np.array(config.arm.q_home))
    report_every = max(1, n_steps // 100)
    for k in range(n_steps):
        tk = t[k]
        sim.begin_step()
        q_s, qd_s = sensors.sense_state(sim.q_sensor, sim.qd_sensor, tk)
        q_d, qd_d, qdd_d = trajectory(tk)
        tau = controller(q_s, qd_s, q_d, qd_d, qdd_d)
        force = force_at(config.pushes, k, dt)
        log["tau_ext"][k] = sim.apply(tau, force)
        log["ee"][k] = sim.ee_position_world()
        log["q"][k] = sim.data.qpos
        log["qd"][k] = sim.data.qvel
        sim.end_step()
        tau_s = sensors.sense_torque(sim.tau_sensor, tk)
        log["q_sensed"][k], log["qd_sensed"][k] = q_s, qd_s
        log["q_des"][k], log["qd_des"][k], log["qdd_des"][k] = q_d, qd_d, qdd_d
        log["tau"][k], log["force"][k] = tau, force
        log["ee_des"][k] = config.path(tk)[0]
        if k % decimation == 0:
            i = k // decimation
            det_q[i] = q_s
            for j, det in enumerate(dets):
                det_r[j][i] = det.update(q_s, qd_s, tau_s)
                det_gate[j][i] = det.adapting
                x = det_x[j]
                if x is not None:
                    x[i] = det.parameters
        if progress is not None and k % report_every == 0:
            progress(k / n_steps)
    if progress is not None:
        progress(1.0)

    t_det = t[::decimation]
    traces = {}
    for j, (spec, det) in enumerate(zip(detectors, dets, strict=True)):
        metrics = evaluate(t_det, det_r[j], spec.thresholds, config.pushes, det_q, det.model, config.settle_s)
        traces[spec.name] = DetectorTrace(
            spec=spec,
            t=t_det,
            residual=det_r[j],
            parameters=det_x[j],
            adapting=det_gate[j],
            q_sensed=det_q,
            metrics=metrics,
            base_names=det.model.base.names,
        )
    return EpisodeResult(
        config=config,
        t=t,
        detectors=traces,
        wall_time_s=time.perf_counter() - wall_start,
        mujoco_warnings=sim.warnings(),
        **log,
    )


_NOT_LOGGED = {"config", "t", "detectors", "wall_time_s", "mujoco_warnings"}
