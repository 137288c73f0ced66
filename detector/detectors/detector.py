"""The interface every collision detector implements."""

from __future__ import annotations

import abc

import numpy as np

from detector._validate import fail, positive, show, vector
from detector.model.dynamics import AnalyticModel

__all__ = ["Detector", "gain_vector", "check_step"]


def gain_vector(owner: str, name: str, value: float | tuple[float, ...]) -> np.ndarray:
    """A per-joint positive gain from a number or 3 numbers (K = diag(k), eq. 3.6)."""
    gains = np.array(vector(owner, name, value, broadcast=True))
    for i, g in enumerate(gains):
        if g <= 0.0:
            raise fail(owner, f"{name}[{i}]", f"must be > 0, got {show(g)}")
    return gains


def check_step(owner: str, name: str, gains: np.ndarray, dt_s: float) -> None:
    """A first-order filter ``x += k dt (u - x)`` is stable only while ``k dt < 2``: refuse the others."""
    worst = float(np.max(gains))
    if worst * dt_s >= 2.0:
        raise fail(
            owner, name, f"= {worst:g} 1/s is unstable at the detector's dt = {dt_s:g} s (needs {name} * dt < 2)"
        )


class Detector(abc.ABC):
    """A residual-based collision detector fed one step of sensor data at a time.

    Every detector reports its residual in one convention: an estimate of the external joint torque,
    ``r -> tau_ext`` (+J^T F) [N m]. It sees only what a real robot gives: the sensed q, qd and the torque
    applied by the motors, never the simulator's state.

    Args:
        model: the detector's own nominal model (may differ from the simulated arm).
        dt_s: the detector's sample time [s].
    """

    name: str = "detector"

    def __init__(self, model: AnalyticModel, dt_s: float) -> None:
        self.model = model
        self.dt_s = positive(type(self).__name__, "dt_s", dt_s)
        self.time_s = 0.0
        self.samples = 0

    @abc.abstractmethod
    def update(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Take the sample (q [rad], qd [rad/s], tau [N m]) and return the residual r [N m]."""

    def _advance(self) -> None:
        self.samples += 1
        self.time_s = self.samples * self.dt_s

    @property
    def parameters(self) -> np.ndarray | None:
        """The current estimate X_hat of the base parameters, for adaptive detectors; None otherwise."""
        return None

    @property
    def adapting(self) -> bool:
        """Whether the last update adapted the parameters."""
        return False
