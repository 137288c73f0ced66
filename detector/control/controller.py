r"""The computed-torque controller of the paper (eq. 4.1), compiled once for any n.

.. math:: \tau = \hat M(q)\,[\ddot q_d + K_p (q_d - q) + K_d(\dot q_d - \dot q)]
          + \hat C(q, \dot q)\dot q + \hat G(q) + \hat\tau_f

is the controller's model's inverse dynamics at the commanded acceleration
``u = qdd_d + K_p (q_d - q) + K_d (qd_d - qd)``, so :func:`computed_torque` is one Newton-Euler pass
(:func:`detector.model.kernels.rnea`) at u: O(n), no M to form or solve. The episode calls it from its
compiled loop; :class:`ComputedTorqueController` calls the same function from Python.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from detector._validate import positive
from detector.model import kernels
from detector.model.dynamics import AnalyticModel
from detector.model.kernels import inline, jit

__all__ = ["ControllerGains", "ComputedTorqueController", "computed_torque"]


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


@inline
def computed_torque(kin, pi, ch, rot, org, q, qd, desired, row, kp, kd, cmd, tau):
    """Eq. 4.1: ``tau`` (n) [N m] from the sensed (q, qd) and the desired motion of one step.

    ``tau = M_hat (qdd_d + k_p (q_d - q) + k_d (qd_d - qd)) + C_hat qd + G_hat + tau_f_hat``, which is the
    model's inverse dynamics (:func:`detector.model.kernels.rnea`) at the commanded acceleration.

    Args:
        kin: the controller model's :class:`detector.model.kernels.Kinematics`.
        pi: its standard parameters (12 n, with the friction of tau_f).
        ch, rot, org: scratch chain (n, 2n + 2, 6) and poses (n, 3, 3), (n, 3); left filled at (q, qd).
        q, qd: the sensed state [rad, rad/s].
        desired: rows ``[q_d, qd_d, qdd_d]`` (3n each) of the desired motion; ``row`` is this step's.
        kp, kd: the gains of eq. 4.2 [1/s^2], [1/s].
        cmd: (n) receives the commanded acceleration u [rad/s^2].
        tau: (n) receives the torque.
    """
    n = q.shape[0]
    for j in range(n):
        feedback = kp * (desired[row, j] - q[j]) + kd * (desired[row, n + j] - qd[j])
        cmd[j] = desired[row, 2 * n + j] + feedback
    kernels.chain(kin, q, qd, rot, org, ch)
    kernels.rnea(ch, pi, qd, cmd, tau)


@jit
def _computed_torque(kin, pi, ch, rot, org, q, qd, desired, kp, kd, cmd, tau):
    computed_torque(kin, pi, ch, rot, org, q, qd, desired, 0, kp, kd, cmd, tau)


class ComputedTorqueController:
    """Feedback linearization (eq. 4.1) on the controller's own nominal model and the sensed state.

    Args:
        model: the controller's model (M_hat, C_hat, G_hat, tau_f_hat of eq. 4.1).
        gains: k_p, k_d of eq. 4.2 (the paper's by default).
    """

    def __init__(self, model: AnalyticModel, gains: ControllerGains | None = None) -> None:
        self.model = model
        self.gains = gains if gains is not None else ControllerGains()
        n = model.n
        self._pi = model.standard_parameters()
        self._chain = np.zeros((n, kernels.chain_rows(n), 6))
        self._rot, self._org = np.zeros((n, 3, 3)), np.zeros((n, 3))
        self._cmd = np.zeros(n)

    def __call__(
        self, q: np.ndarray, qd: np.ndarray, q_des: np.ndarray, qd_des: np.ndarray, qdd_des: np.ndarray
    ) -> np.ndarray:
        """Joint torque [N m] from the sensed (q, qd) and the desired (q_d, qd_d, qdd_d)."""
        tau = np.zeros(self.model.n)
        desired = np.concatenate([np.asarray(v, dtype=float).reshape(-1) for v in (q_des, qd_des, qdd_des)])
        state = [np.ascontiguousarray(v, dtype=float) for v in (q, qd)]
        _computed_torque(
            self.model.kinematics,
            self._pi,
            self._chain,
            self._rot,
            self._org,
            *state,
            desired[None, :],
            self.gains.kp,
            self.gains.kd,
            self._cmd,
            tau,
        )
        return tau

    @property
    def commanded_acceleration(self) -> np.ndarray:
        """The commanded acceleration u [rad/s^2] of the last call."""
        return self._cmd.copy()
