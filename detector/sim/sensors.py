"""What a real robot gives the controller and the detectors: joint position, velocity and applied torque.

The readings come from MuJoCo's ``sensordata`` (``jointpos``, ``jointvel``, ``actuatorfrc``), never from
its internal state, and pass through an optional latency of whole steps, encoder quantization of the
position and Gaussian noise, all off by default and seeded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from detector._validate import non_negative, non_negative_int, positive_int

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
    """The sensor imperfections of one episode: its seeded noise and its encoder resolution.

    The step loop's sensing stages (:func:`detector.episode.loop.sense_state` and ``sense_torque``) apply
    them to MuJoCo's readings: latency, then quantization of the position, then this noise. The noise of
    each step is one row of 3n standard normals (position, velocity, torque, n each) times the configured
    standard deviations, drawn from one seeded generator chunk by chunk; numpy's stream does not depend on
    how it is split, so the same seed gives the same noise, to the bit.

    Args:
        config: the imperfections.
        seed: seed of the noise generator.
        n: the number of joints of the arm.
    """

    def __init__(self, config: SensorConfig | None = None, seed: int = 0, n: int = 3) -> None:
        self.config = config if config is not None else SensorConfig()
        self.n = positive_int("Sensors", "n", n)
        self._rng = np.random.default_rng(seed)
        c = self.config
        self._std = np.repeat([c.position_noise_std, c.velocity_noise_std, c.torque_noise_std], self.n)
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
