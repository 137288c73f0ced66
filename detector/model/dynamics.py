r"""The analytic model of the arm: kinematics, M, C, G, friction, inverse dynamics and regressors.

Computed from the arm's description alone (:class:`detector.robot.SerialArm`, or an
:class:`detector.ArmParams` through its description; never from MuJoCo or Pinocchio), for any number n of
joints. Every equation is written once, in :mod:`detector.model.kernels` (the equations are in its
docstring), compiled; this class is their Python face, and the step loop and the detectors call the same
compiled functions. The regressors over the *standard* parameters (eq. 2.3 ``tau = Y pi``, the momentum
``p = Y_p pi`` and ``beta = Y_beta pi``) reduce to the *base* parameters X, the identifiable combinations
of those (:mod:`detector.model.base_parameters`), by a column selection.

Symbols (code -> paper): ``mass_matrix`` -> M(q), ``coriolis_matrix`` -> C(q, qd) with
``C(q, qd) qd`` the paper's C vector, ``gravity`` -> G(q), ``friction`` -> tau_f (eq. 2.2, with a smooth
Coulomb term the paper has not), ``regressor`` -> Y(q, qd, qdd), ``parameters()`` -> X, ``ee_jacobian``
-> J(q) of eq. 2.4, and ``point_jacobian`` -> J_c(q) of any named contact point.
"""

from __future__ import annotations

import numpy as np

from detector.model import kernels
from detector.model.base_parameters import BaseParameters, find_base_parameters
from detector.robot.arm import ArmParams, as_serial_arm
from detector.robot.description import EE, SerialArm, quat_to_matrix

__all__ = ["AnalyticModel", "standard_size", "as_serial_arm"]


standard_size = kernels.standard_size


def kinematics_of(arm: SerialArm) -> kernels.Kinematics:
    """The arrays the kernels read for ``arm``'s geometry."""
    return kernels.Kinematics(
        off_pos=np.array([j.position for j in arm.joints], dtype=float),
        off_rot=np.array([quat_to_matrix(j.quat) for j in arm.joints], dtype=float),
        axis=np.array([j.axis for j in arm.joints], dtype=float),
        gravity=np.array([0.0, 0.0, -arm.gravity]),
    )


_BASE_CACHE: dict[tuple, BaseParameters] = {}


class AnalyticModel:
    """The separately parameterized rigid-body model of an n-joint arm (paper eq. 2.1 - 3.4).

    Args:
        params: the arm this model believes in (it may differ from the simulated one): an
            :class:`ArmParams` (the paper's 3R by default, or any DH chain) or a :class:`SerialArm`.
        coulomb: whether the model has the Coulomb term ``f_c tanh(qd / w)`` (its levels f_c among the
            base parameters X, so that an adaptation can learn them); False: the paper's viscous-only
            friction (eq. 2.2), the arm's f_c taken as 0.
        armature: whether the model has the armature term ``diag(I_a)`` in M (each I_a among the base
            parameters, so that an adaptation can learn it); None (default): when the arm has armature on
            some joint; False: the arm's I_a taken as 0.
    """

    def __init__(
        self, params: ArmParams | SerialArm | None = None, coulomb: bool = True, armature: bool | None = None
    ) -> None:
        self.params = params if params is not None else ArmParams()
        self.arm = as_serial_arm(self.params)
        if not coulomb:
            self.arm = self.arm.with_friction(coulomb=0.0)
        self.armature = any(a > 0.0 for a in self.arm.armature) if armature is None else bool(armature)
        if not self.armature:
            self.arm = self.arm.with_armature(0.0)
        self.coulomb = bool(coulomb)
        self.n = self.arm.n
        self.kinematics = kinematics_of(self.arm)
        self._pi = self.arm.standard_parameters()
        n = self.n
        self._rot, self._org = np.zeros((n, 3, 3)), np.zeros((n, 3))
        self._chain = np.zeros((n, kernels.chain_rows(n), 6))
        # The base parameters depend on the geometry only: found once per geometry.
        key = (self.arm.kinematic_key(), self.coulomb, self.armature)
        if key not in _BASE_CACHE:
            _BASE_CACHE[key] = find_base_parameters(
                self.standard_regressor, n, coulomb=self.coulomb, armature=self.armature
            )
        self.base: BaseParameters = _BASE_CACHE[key]
        self._x = self.base.from_standard(self._pi)

    # ------------------------------------------------------------------ helpers
    def _state(self, q: np.ndarray, qd: np.ndarray | None = None) -> np.ndarray:
        q = np.ascontiguousarray(q, dtype=float)
        qd = np.zeros(self.n) if qd is None else np.ascontiguousarray(qd, dtype=float)
        kernels.chain(self.kinematics, q, qd, self._rot, self._org, self._chain)
        return self._chain

    def _point(self, name: str) -> tuple[int, np.ndarray]:
        p = self.arm.point(name)
        return p.link, np.array(p.position)

    # ------------------------------------------------------------------ kinematics
    def point_position(self, q: np.ndarray, point: str = EE) -> np.ndarray:
        """Position of a named contact point [m], world (default the end-effector, p_e(q))."""
        link, local = self._point(point)
        out = np.zeros((1, 3))
        kernels.point_positions(self.kinematics, np.atleast_2d(np.asarray(q, dtype=float)), link, local, out)
        return out[0]

    def point_jacobian(self, q: np.ndarray, point: str = EE) -> np.ndarray:
        """Position Jacobian J_c(q) of a named contact point, world, 3 x n (eq. 2.4: tau_ext = J_c^T F).

        Column j is ``z_j x (p - o_j)`` for the joints before the point's link, 0 for those after it.
        """
        return self.point_jacobians(np.atleast_2d(q), point)[0]

    def point_positions(self, q: np.ndarray, point: str = EE) -> np.ndarray:
        """:meth:`point_position` at many configurations: q is N x n, the result N x 3 [m]."""
        qs = np.ascontiguousarray(np.asarray(q, dtype=float).reshape(-1, self.n))
        link, local = self._point(point)
        out = np.zeros((len(qs), 3))
        kernels.point_positions(self.kinematics, qs, link, local, out)
        return out

    def point_jacobians(self, q: np.ndarray, point: str = EE) -> np.ndarray:
        """:meth:`point_jacobian` at many configurations: q is N x n, the result N x 3 x n."""
        qs = np.ascontiguousarray(np.asarray(q, dtype=float).reshape(-1, self.n))
        link, local = self._point(point)
        out = np.zeros((len(qs), 3, self.n))
        kernels.point_jacobians(self.kinematics, qs, link, local, out)
        return out

    def point_jacobian_dot(self, q: np.ndarray, qd: np.ndarray, point: str = EE) -> np.ndarray:
        """Time derivative of :meth:`point_jacobian` along the motion qd, 3 x n."""
        link, local = self._point(point)
        kernels.poses(self.kinematics, np.ascontiguousarray(q, dtype=float), self._rot, self._org)
        p, jac, jac_dot = np.zeros(3), np.zeros((3, self.n)), np.zeros((3, self.n))
        kernels.point_jacobian(self.kinematics, self._rot, self._org, link, local, p, jac)
        qd = np.ascontiguousarray(qd, dtype=float)
        kernels.point_jacobian_dot(
            self.kinematics, self._rot, self._org, link, p, qd, jac_dot, np.zeros((2 * self.n, 3))
        )
        return jac_dot

    def ee_position(self, q: np.ndarray) -> np.ndarray:
        """End-effector position p_e(q) in world coordinates [m]."""
        return self.point_position(q)

    def ee_jacobian(self, q: np.ndarray) -> np.ndarray:
        """Position Jacobian J(q) of the end-effector, world coordinates, 3 x n (eq. 2.4)."""
        return self.point_jacobian(q)

    def ee_jacobian_dot(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Time derivative of :meth:`ee_jacobian` along the motion, 3 x n."""
        return self.point_jacobian_dot(q, qd)

    def ee_positions(self, q: np.ndarray) -> np.ndarray:
        """:meth:`ee_position` at many configurations at once: q is N x n, the result N x 3 [m]."""
        return self.point_positions(q)

    def ee_jacobians(self, q: np.ndarray) -> np.ndarray:
        """:meth:`ee_jacobian` at many configurations at once: q is N x n, the result N x 3 x n."""
        return self.point_jacobians(q)

    def body_poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World rotations (N x n x 3 x 3) and origins (N x n x 3) of the body frames, q: N x n."""
        qs = np.ascontiguousarray(np.asarray(q, dtype=float).reshape(-1, self.n))
        rots, orgs = np.zeros((len(qs), self.n, 3, 3)), np.zeros((len(qs), self.n, 3))
        kernels.poses_many(self.kinematics, qs, rots, orgs)
        return rots, orgs

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia matrix M(q) (eq. 2.1), symmetric positive definite, n x n."""
        out = np.zeros((self.n, self.n))
        kernels.mass_matrix(self._state(q), self._pi, out)
        return out

    def mass_row_norms(self, q: np.ndarray) -> np.ndarray:
        """``||row j of M(q)||_2`` of every joint at many configurations: q is N x n, the result N x n
        [kg m^2] (the scale of the velocity noise a momentum residual passes on:
        :class:`~detector.evaluation.thresholds.StateThresholds`)."""
        qs = np.ascontiguousarray(np.asarray(q, dtype=float).reshape(-1, self.n))
        out = np.zeros((len(qs), self.n))
        kernels.mass_row_norms(self.kinematics, qs, self._pi, out)
        return out

    def coriolis_matrix(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Coriolis/centrifugal matrix C(q, qd) with M_dot = C + C^T (eq. 3.1); ``C qd`` is eq. 2.1's term."""
        out = np.zeros((self.n, self.n))
        kernels.coriolis_matrix(self._state(q, qd), self._pi, out)
        return out

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Gravity torque G(q) (eq. 2.1) [N m]."""
        out = np.zeros(self.n)
        kernels.gravity_torque(self._state(q), self._pi, out)
        return out

    def friction(self, qd: np.ndarray) -> np.ndarray:
        """Joint friction ``tau_f = f_v qd + f_c tanh(qd / w)`` [N m] (eq. 2.2, viscous, and the Coulomb
        term of :data:`~detector.model.kernels.COULOMB_WIDTH_RAD_S`; 0 where f_c is)."""
        out = np.zeros(self.n)
        kernels.friction(self._pi, np.ascontiguousarray(qd, dtype=float), out)
        return out

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Joint torque tau = M qdd + C qd + G + tau_f of eq. 2.1 with tau_ext = 0 (Newton-Euler) [N m]."""
        out = np.zeros(self.n)
        kernels.rnea(
            self._state(q, qd),
            self._pi,
            np.ascontiguousarray(qd, dtype=float),
            np.ascontiguousarray(qdd, dtype=float),
            out,
        )
        return out

    def momentum(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Generalized momentum p = M(q) qd (eq. 3.2) [kg m^2/s]."""
        p, beta = np.zeros(self.n), np.zeros(self.n)
        kernels.momentum_beta(self._state(q, qd), self._pi, np.ascontiguousarray(qd, dtype=float), p, beta)
        return p

    def beta(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """beta = G(q) + tau_f - C(q, qd)^T qd, so that p_dot = tau + tau_ext - beta (eq. 3.3) [N m]."""
        p, beta = np.zeros(self.n), np.zeros(self.n)
        kernels.momentum_beta(self._state(q, qd), self._pi, np.ascontiguousarray(qd, dtype=float), p, beta)
        return beta

    # ------------------------------------------------------------------ regressors
    @property
    def n_standard(self) -> int:
        return standard_size(self.n)

    def with_arm(self, arm: ArmParams | SerialArm) -> AnalyticModel:
        """The model of another arm of the same kind: the same Coulomb and armature terms as this one."""
        return AnalyticModel(arm, coulomb=self.coulomb, armature=self.armature)

    def standard_parameters(self) -> np.ndarray:
        """The 13 n standard parameters: per link ``[m, mc (3), I_O (6)]`` in Pinocchio's order, then f_v,
        then f_c, then the armature I_a."""
        return self._pi.copy()

    def standard_regressor(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Y_std with ``Y_std @ standard_parameters() == inverse_dynamics(q, qd, qdd)``, n x 13n."""
        y = np.zeros((self.n, self.n_standard))
        qd = np.ascontiguousarray(qd, dtype=float)
        kernels.id_regressor(self._state(q, qd), qd, np.ascontiguousarray(qdd, dtype=float), y)
        return y

    def standard_momentum_regressor(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Y_p,std with ``Y_p,std @ standard_parameters() == momentum(q, qd)``, n x 13n."""
        y = np.zeros((self.n, self.n_standard))
        kernels.momentum_regressor(self._state(q, qd), np.ascontiguousarray(qd, dtype=float), y)
        return y

    def standard_beta_regressor(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Y_beta,std with ``Y_beta,std @ standard_parameters() == beta(q, qd)``, n x 13n."""
        y = np.zeros((self.n, self.n_standard))
        qd = np.ascontiguousarray(qd, dtype=float)
        kernels.beta_regressor(self._state(q, qd), qd, y)
        return y

    def parameters(self) -> np.ndarray:
        """The base parameter vector X of this arm (eq. 2.3); see :attr:`base` for the definitions."""
        return self._x.copy()

    def regressor(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Y(q, qd, qdd) over the base parameters: ``regressor(q, qd, qdd) @ parameters() == tau`` (eq. 2.3)."""
        return self.standard_regressor(q, qd, qdd)[:, self.base.columns]

    def momentum_regressor(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Y_p(q, qd) with ``p = Y_p X`` (eq. 3.2); no acceleration needed."""
        return self.standard_momentum_regressor(q, qd)[:, self.base.columns]

    def beta_regressor(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Y_beta(q, qd) with ``beta = G + tau_f - C^T qd = Y_beta X`` (eq. 3.3); no acceleration needed."""
        return self.standard_beta_regressor(q, qd)[:, self.base.columns]
