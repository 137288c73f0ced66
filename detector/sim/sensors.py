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

from detector._validate import non_negative, non_negative_int, positive_int
from detector.exceptions import SensorError

__all__ = ["SensorConfig", "Sensors", "DEFAULT_NOISE"]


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


DEFAULT_NOISE = SensorConfig(
    position_noise_std=1e-5, velocity_noise_std=2e-3, torque_noise_std=0.02, encoder_counts_per_rev=2**18
)
"""This project's "default sensor noise" for the unknown-dynamics scenarios and the long run: an 18-bit
encoder (24 urad a count) with 10 urad of noise, 2 mrad/s on the velocity, 0.02 N m on the torque reading."""


class Sensors:
    """Turns true readings into sensed ones; one instance per episode.

    The noise of each step is one row of 3n standard normals (position, velocity, torque, n each) times
    the configured standard deviations, drawn in blocks from one seeded generator, so that the reference and
    the compiled step loops see the same noise, to the bit (for n = 3, the same draws as before n was
    generic: ``standard_normal((4096, 9))`` a block).

    Args:
        config: the imperfections.
        seed: seed of the noise generator (the same seed gives the same noise, to the bit).
        n: the number of joints of the arm.
    """

    _BLOCK = 4096

    def __init__(self, config: SensorConfig | None = None, seed: int = 0, n: int = 3) -> None:
        self.config = config if config is not None else SensorConfig()
        self.n = positive_int("Sensors", "n", n)
        self._rng = np.random.default_rng(seed)
        c = self.config
        self._std = np.repeat([c.position_noise_std, c.velocity_noise_std, c.torque_noise_std], self.n)
        self._block = np.zeros((0, 3 * self.n))
        self._row = np.zeros(3 * self.n)
        self._next = 0
        self._state_buffer: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=self.config.latency_steps + 1)
        self._torque_buffer: deque[np.ndarray] = deque(maxlen=self.config.latency_steps + 1)
        counts = self.config.encoder_counts_per_rev
        self._quantum = 2.0 * math.pi / counts if counts else 0.0

    @property
    def quantum_rad(self) -> float:
        """Encoder resolution 2 pi / counts [rad], 0 when the position is not quantized."""
        return self._quantum

    def noise(self, rows: int) -> np.ndarray:
        """The next ``rows`` rows of noise (rows x 3n: position, velocity, torque) [rad, rad/s, N m]."""
        if not np.any(self._std):
            return np.zeros((rows, 3 * self.n))
        return self._rng.standard_normal((rows, 3 * self.n)) * self._std

    def _check(self, name: str, value: np.ndarray, time_s: float) -> None:
        if not np.all(np.isfinite(value)):
            joint = int(np.flatnonzero(~np.isfinite(value))[0])
            raise SensorError(f"joint {joint + 1} {name} sensor read {float(value[joint])} at t = {time_s:.3f} s")

    def sense_state(self, q_true: np.ndarray, qd_true: np.ndarray, time_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Sensed (q, qd) from the true ones [rad, rad/s]; call once per physics step, in order."""
        self._check("position", q_true, time_s)
        self._check("velocity", qd_true, time_s)
        if self._next == len(self._block):
            self._block, self._next = self.noise(self._BLOCK), 0
        self._row = self._block[self._next]
        self._next += 1
        self._state_buffer.append((q_true.copy(), qd_true.copy()))
        q, qd = (v.copy() for v in self._state_buffer[0])  # oldest = latency_steps old once full
        if self._quantum:
            q = np.round(q / self._quantum) * self._quantum
        n = self.n
        return q + self._row[:n], qd + self._row[n : 2 * n]

    def sense_torque(self, tau_true: np.ndarray, time_s: float) -> np.ndarray:
        """Sensed applied torque [N m] from the ``actuatorfrc`` reading; after :meth:`sense_state`."""
        self._check("torque", tau_true, time_s)
        self._torque_buffer.append(tau_true.copy())
        return self._torque_buffer[0] + self._row[2 * self.n :]
