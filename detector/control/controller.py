r"""The computed-torque controller of the paper (eq. 4.1), compiled once for any n.

.. math:: \tau = \hat M(q)\,[\ddot q_d + K_p (q_d - q) + K_d(\dot q_d - \dot q)]
          + \hat C(q, \dot q)\dot q + \hat G(q) + \hat\tau_f

is the controller's model's inverse dynamics at the commanded acceleration
``u = qdd_d + K_p (q_d - q) + K_d (qd_d - qd)``, so :func:`computed_torque` is one Newton-Euler pass
(:func:`detector.model.kernels.rnea`) at u: O(n), no M to form or solve. The episode calls it from its
compiled loop; :class:`ComputedTorqueController` calls the same function from Python.

The friction compensation ``tau_f_hat = f_v v_v + f_c tanh(v_c / w)`` takes its viscous term at the
sensed velocity (``viscous_from = "sensed"``, eq. 4.1) and its Coulomb term, by default, at the *desired*
velocity (``coulomb_from = "desired"``): a feedforward. At the sensed velocity the Coulomb term is a
positive feedback of gain ``f_c / w`` (50 N m s/rad for 1 N m at w = 0.02 rad/s) that the arm's friction
cancels only while the joint slides: MuJoCo's friction loss is a constraint with static friction, which
holds a joint still up to f_c and acts at the velocity at the end of the step. On a joint whose
``f_c dt / (w M_jj)`` is of order 1 (1 N m on the 0.1 kg m^2 of the xArm7's wrist at 2 ms: 1.0), the
compensation breaks the joint loose and it runs away. Fed forward, the compensation cancels the friction
wherever the joint moves along its path and adds nothing a feedback could amplify. Either term can be
taken at either velocity (``"sensed"`` for both: eq. 4.1 read literally; ``"desired"`` for both: a pure
feedforward, whose viscous term lets the arm's own damping act on the tracking error).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from detector._validate import fail, positive
from detector.model import kernels
from detector.model.dynamics import AnalyticModel
from detector.model.kernels import COULOMB_WIDTH_RAD_S, inline, jit

__all__ = [
    "ControllerGains",
    "ControlLaw",
    "ControlWork",
    "control_law",
    "control_work",
    "ComputedTorqueController",
    "computed_torque",
]

FRICTION_FROM = ("desired", "sensed")


@dataclass(frozen=True)
class ControllerGains:
    """Gains of eq. 4.2, ``K_p = k_p I`` and ``K_d = k_d I``.

    Attributes:
        kp: proportional gain k_p [1/s^2] (section 5: 80).
        kd: derivative gain k_d [1/s] (section 5: 15). The critically damped choice the paper mentions,
            ``k_d = 2 sqrt(k_p)``, would be 17.9; the paper ran 15 and so does this default.
        viscous_from: the velocity the viscous compensation ``f_v qd`` is taken at: ``"sensed"`` (eq. 4.1,
            the default) or ``"desired"`` (a feedforward); module docstring.
        coulomb_from: the velocity the Coulomb compensation ``f_c tanh(qd / w)`` is taken at: ``"desired"``
            (a feedforward, the default) or ``"sensed"`` (eq. 4.1 read literally).
    """

    kp: float = 80.0
    kd: float = 15.0
    viscous_from: str = "sensed"
    coulomb_from: str = "desired"

    def __post_init__(self) -> None:
        object.__setattr__(self, "kp", positive("ControllerGains", "kp", self.kp))
        object.__setattr__(self, "kd", positive("ControllerGains", "kd", self.kd))
        for name in ("viscous_from", "coulomb_from"):
            if getattr(self, name) not in FRICTION_FROM:
                raise fail("ControllerGains", name, f"must be 'desired' or 'sensed', got {getattr(self, name)!r}")


class ControlLaw(NamedTuple):
    """Eq. 4.1 as the compiled step reads it.

    Attributes:
        kin: the controller model's kinematics.
        pi: its standard parameters (13 n), with f_v and f_c zeroed where the friction is fed forward.
        friction: (2n) ``[f_v, f_c]`` fed forward at the desired velocity (zeros: none, or in ``pi``).
        kp, kd: the gains of eq. 4.2 [1/s^2], [1/s].
    """

    kin: kernels.Kinematics
    pi: np.ndarray
    friction: np.ndarray
    kp: float
    kd: float


class ControlWork(NamedTuple):
    """Scratch of :func:`computed_torque`: the chain (n, 2n + 2, 6), poses (n, 3, 3) and (n, 3), left
    filled at the sensed state, and the commanded acceleration u (n) [rad/s^2]."""

    chain: np.ndarray
    rot: np.ndarray
    org: np.ndarray
    cmd: np.ndarray


def control_law(model: AnalyticModel, gains: ControllerGains) -> ControlLaw:
    """The :class:`ControlLaw` of a controller model and its gains: the friction terms fed forward
    (``"desired"``) moved out of ``pi`` into ``friction``."""
    pi = model.standard_parameters()
    n = model.n
    friction = np.zeros(2 * n)
    for k, source in enumerate((gains.viscous_from, gains.coulomb_from)):
        if source == "desired":
            part = slice((10 + k) * n, (11 + k) * n)
            friction[k * n : (k + 1) * n] = pi[part]
            pi[part] = 0.0
    return ControlLaw(model.kinematics, pi, friction, gains.kp, gains.kd)


def control_work(n: int) -> ControlWork:
    return ControlWork(np.zeros((n, kernels.chain_rows(n), 6)), np.zeros((n, 3, 3)), np.zeros((n, 3)), np.zeros(n))


@inline
def computed_torque(law, work, q, qd, desired, row, tau):
    """Eq. 4.1: ``tau`` (n) [N m] from the sensed (q, qd) and the desired motion of one step.

    ``tau = M_hat u + C_hat qd + G_hat + f_v v + f_c tanh(v / w)`` with
    ``u = qdd_d + k_p (q_d - q) + k_d (qd_d - qd)`` and v the desired velocity (or the sensed one): the
    model's inverse dynamics (:func:`detector.model.kernels.rnea`) at u, and the fed-forward friction
    (module docstring).

    Args:
        law: the :class:`ControlLaw`.
        work: the :class:`ControlWork` scratch; ``work.cmd`` receives u.
        q, qd: the sensed state [rad, rad/s].
        desired: rows ``[q_d, qd_d, qdd_d]`` (3n each) of the desired motion; ``row`` is this step's.
        tau: (n) receives the torque.
    """
    n = q.shape[0]
    cmd = work.cmd
    for j in range(n):
        feedback = law.kp * (desired[row, j] - q[j]) + law.kd * (desired[row, n + j] - qd[j])
        cmd[j] = desired[row, 2 * n + j] + feedback
    kernels.chain(law.kin, q, qd, work.rot, work.org, work.chain)
    kernels.rnea(work.chain, law.pi, qd, cmd, tau)
    for j in range(n):
        fv, fc, v = law.friction[j], law.friction[n + j], desired[row, n + j]
        if fv != 0.0 or fc != 0.0:
            tau[j] += fv * v + (fc * math.tanh(v / COULOMB_WIDTH_RAD_S) if fc != 0.0 else 0.0)


@jit
def _computed_torque(law, work, q, qd, desired, tau):
    computed_torque(law, work, q, qd, desired, 0, tau)


class ComputedTorqueController:
    """Feedback linearization (eq. 4.1) on the controller's own nominal model and the sensed state.

    Args:
        model: the controller's model (M_hat, C_hat, G_hat, tau_f_hat of eq. 4.1).
        gains: k_p, k_d of eq. 4.2 (the paper's by default).
    """

    def __init__(self, model: AnalyticModel, gains: ControllerGains | None = None) -> None:
        self.model = model
        self.gains = gains if gains is not None else ControllerGains()
        self._law = control_law(model, self.gains)
        self._work = control_work(model.n)

    def __call__(
        self, q: np.ndarray, qd: np.ndarray, q_des: np.ndarray, qd_des: np.ndarray, qdd_des: np.ndarray
    ) -> np.ndarray:
        """Joint torque [N m] from the sensed (q, qd) and the desired (q_d, qd_d, qdd_d)."""
        tau = np.zeros(self.model.n)
        desired = np.concatenate([np.asarray(v, dtype=float).reshape(-1) for v in (q_des, qd_des, qdd_des)])
        state = [np.ascontiguousarray(v, dtype=float) for v in (q, qd)]
        _computed_torque(self._law, self._work, *state, desired[None, :], tau)
        return tau

    @property
    def commanded_acceleration(self) -> np.ndarray:
        """The commanded acceleration u [rad/s^2] of the last call."""
        return self._work.cmd.copy()
