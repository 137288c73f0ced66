"""What a real robot gives the controller and the detectors: joint position, velocity and applied torque.

The readings come from MuJoCo's ``sensordata`` (``jointpos``, ``jointvel``, ``actuatorfrc``), never from
its internal state, and pass through an optional latency of whole steps, encoder quantization of the
position and Gaussian noise, all off by default and seeded.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from detector._validate import non_negative, non_negative_int
from detector.arm import N_JOINTS
from detector.exceptions import SensorError

__all__ = ["SensorConfig", "Sensors"]


@dataclass(frozen=True)
class SensorConfig:
    """Sensor imperfections (all off by default).

    Attributes:
        position_noise_std: Gaussian noise on each joint position [rad].
        velocity_noise_std: Gaussian noise on each joint velocity [rad/s].
        torque_noise_std: Gaussian noise on each applied-torque reading [N m].
        encoder_counts_per_rev: position quantization like an incremental encoder (counts per joint
            revolution); 0 for none.
        latency_steps: readings are this many physics steps old (a whole number >= 0).
    """

    position_noise_std: float = 0.0
    velocity_noise_std: float = 0.0
    torque_noise_std: float = 0.0
    encoder_counts_per_rev: int = 0
    latency_steps: int = 0

    def __post_init__(self) -> None:
        for name in ("position_noise_std", "velocity_noise_std", "torque_noise_std"):
            object.__setattr__(self, name, non_negative("SensorConfig", name, getattr(self, name)))
        for name in ("encoder_counts_per_rev", "latency_steps"):
            object.__setattr__(self, name, non_negative_int("SensorConfig", name, getattr(self, name)))

    @property
    def ideal(self) -> bool:
        return self == SensorConfig()


class Sensors:
    """Turns true readings into sensed ones; one instance per episode.

    Args:
        config: the imperfections.
        seed: seed of the noise generator (the same seed gives the same noise, to the bit).
    """

    def __init__(self, config: SensorConfig | None = None, seed: int = 0) -> None:
        self.config = config if config is not None else SensorConfig()
        self._rng = np.random.default_rng(seed)
        self._state_buffer: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=self.config.latency_steps + 1)
        self._torque_buffer: deque[np.ndarray] = deque(maxlen=self.config.latency_steps + 1)
        counts = self.config.encoder_counts_per_rev
        self._quantum = 2.0 * math.pi / counts if counts else 0.0

    def _check(self, name: str, value: np.ndarray, time_s: float) -> None:
        if not np.all(np.isfinite(value)):
            joint = int(np.flatnonzero(~np.isfinite(value))[0])
            raise SensorError(f"joint {joint + 1} {name} sensor read {float(value[joint])} at t = {time_s:.3f} s")

    def sense_state(self, q_true: np.ndarray, qd_true: np.ndarray, time_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Sensed (q, qd) from the true ones [rad, rad/s]; call once per physics step, in order."""
        self._check("position", q_true, time_s)
        self._check("velocity", qd_true, time_s)
        self._state_buffer.append((q_true.copy(), qd_true.copy()))
        q, qd = (v.copy() for v in self._state_buffer[0])  # oldest = latency_steps old once full
        if self._quantum:
            q = np.round(q / self._quantum) * self._quantum
        if self.config.position_noise_std:
            q += self._rng.normal(0.0, self.config.position_noise_std, N_JOINTS)
        if self.config.velocity_noise_std:
            qd += self._rng.normal(0.0, self.config.velocity_noise_std, N_JOINTS)
        return q, qd

    def sense_torque(self, tau_true: np.ndarray, time_s: float) -> np.ndarray:
        """Sensed applied torque [N m] from the ``actuatorfrc`` reading; once per step, in order."""
        self._check("torque", tau_true, time_s)
        self._torque_buffer.append(tau_true.copy())
        tau = self._torque_buffer[0].copy()
        if self.config.torque_noise_std:
            tau += self._rng.normal(0.0, self.config.torque_noise_std, N_JOINTS)
        return tau
