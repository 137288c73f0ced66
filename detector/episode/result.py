"""What an episode produced: the time series at the physics rate, each detector's trace, the arm's state."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from detector.episode.spec import DetectorSpec, EpisodeConfig, detector_model
from detector.evaluation.metrics import DetectorMetrics
from detector.model.dynamics import as_serial_arm

__all__ = ["DetectorTrace", "ArmState", "EpisodeResult"]


@dataclass
class DetectorTrace:
    """What one detector produced: its samples, residuals, adapted parameters and metrics.

    Attributes:
        spec: the detector.
        t: sample times, M [s].
        residual: M x width [unit]: r -> tau_ext (width n, N m), or a scalar residual (width 1).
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
        unit: the residual's unit (``N m`` for joint torques).
        first_alarm_s: when the residual first crossed its fixed thresholds, as the step loop saw it at
            that step [s] (None: never; None also for a detector run outside the loop, in Python).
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
    unit: str = "N m"
    first_alarm_s: float | None = None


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
