"""The computed-torque controller of the paper (eq. 4.1)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from detector._validate import positive
from detector.model.dynamics import AnalyticModel

__all__ = ["ControllerGains", "ComputedTorqueController"]


@dataclass(frozen=True)
class ControllerGains:
    """Gains of eq. 4.2, ``K_p = k_p I`` and ``K_d = k_d I``.

    Attributes:
        kp: proportional gain k_p [1/s^2] (section 5: 80).
        kd: derivative gain k_d [1/s] (section 5: 15). The critically damped choice the paper mentions,
            ``k_d = 2 sqrt(k_p)``, would be 17.9; the paper ran 15 and so does this default.
    """

    kp: float = 80.0
    kd: float = 15.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "kp", positive("ControllerGains", "kp", self.kp))
        object.__setattr__(self, "kd", positive("ControllerGains", "kd", self.kd))


class ComputedTorqueController:
    """Feedback linearization (eq. 4.1) on the controller's own nominal model and the sensed state.

    .. math:: \\tau = \\hat M(q)[\\ddot q_d + K_p (q_d - q) + K_d(\\dot q_d - \\dot q)]
              + \\hat C(q, \\dot q)\\dot q + \\hat G(q) + \\hat\\tau_f

    which is the model's inverse dynamics at the commanded acceleration.
    """

    def __init__(self, model: AnalyticModel, gains: ControllerGains | None = None) -> None:
        self.model = model
        self.gains = gains if gains is not None else ControllerGains()

    def __call__(
        self, q: np.ndarray, qd: np.ndarray, q_des: np.ndarray, qd_des: np.ndarray, qdd_des: np.ndarray
    ) -> np.ndarray:
        """Joint torque [N m] from the sensed (q, qd) and the desired (q_d, qd_d, qdd_d)."""
        command = qdd_des + self.gains.kp * (q_des - q) + self.gains.kd * (qd_des - qd)
        return self.model.inverse_dynamics(q, qd, command)
