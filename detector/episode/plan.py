"""Everything an episode needs, built and validated once, before anything runs."""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from detector.control.motion import desired_motion
from detector.episode.loop import LOG_CARTESIAN, LOG_JOINT
from detector.episode.spec import DetectorSpec, EpisodeConfig, build_detector, check_schedule
from detector.evaluation.metrics import push_windows
from detector.exceptions import InvalidParameterError
from detector.model.dynamics import AnalyticModel, as_serial_arm
from detector.sim.pushes import force_rows
from detector.sim.sensors import Sensors
from detector.sim.simulator import Simulator

__all__ = ["Plan", "available_memory_bytes", "validate_episode"]


class Plan:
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
        self.thresholds = [_fit_thresholds(s, d) for s, d in zip(self.specs, self.detectors, strict=True)]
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
        per_detector = sum(self.n_det * (d.width * 8 + 1 + 8) for d in self.detectors)  # residual, gate, time
        parameters = sum(n_param * d.model.base.size * 8 for d in self.detectors if d.parameters is not None)
        sensed = self.n_det * self.n * 8 * (2 if self.keeps_velocity else 1)  # q (and qd) at the detector rate
        # T_j(t) of each detector whose thresholds follow the state, and two temporaries of its size
        following = sum(1 for s in self.specs if s.state_thresholds is not None and s.state_thresholds.active)
        series = following * self.n_det * self.n * 8 + (2 * self.n_det * self.n * 8 if following else 0)
        return physics + per_detector + sensed + parameters + series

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
    Plan(config, detectors)


def _fit_thresholds(spec: DetectorSpec, detector: object) -> np.ndarray:
    """The detector's fixed thresholds, one per entry of its residual: a scalar Python detector (whose
    width is known once it is built) takes one threshold, given once or as equal ones."""
    thresholds = np.array(spec.thresholds, dtype=float)
    width = detector.width  # type: ignore[attr-defined]
    if thresholds.size == width:
        return thresholds
    if width == 1 and np.all(thresholds == thresholds[0]):
        return thresholds[:1]
    raise InvalidParameterError(
        f"detector {spec.name!r}: its residual has {width} entries but {thresholds.size} thresholds were given",
        field="thresholds",
    )
