r"""The analytic model of the arm: kinematics, M, C, G, friction, inverse dynamics and regressors.

Computed from :class:`detector.ArmParams` alone (never from MuJoCo or Pinocchio), by spatial vector
algebra over the serial chain (Featherstone 2008). Every body ``i`` has a joint screw ``S_i`` (world
coordinates, the world-frame Jacobian column of every body ``>= i``), a world-to-body transform ``X_i`` and a
constant spatial inertia ``I_i`` built from its 10 standard parameters ``pi_i``. With
``s_ij = X_i S_j`` (column j of body i's body Jacobian), ``v_i = sum_{j<=i} S_j qd_j`` and the spatial
acceleration ``a_i = sum_{j<=i} (S_j qdd_j + v_j x S_j qd_j)``:

.. math::

    M_{jk} &= \sum_{i \ge \max(j,k)} s_{ij}^T I_i s_{ik}                                   \\
    \tau_j &= \sum_{i \ge j} s_{ij}^T \big(I_i (a_i - a_g) + v_i \times^* I_i v_i\big) + f_{v,j}\dot q_j
             \quad\text{(eq. 2.1, } \tau_{ext}=0)                                          \\
    G_j    &= -\sum_{i \ge j} s_{ij}^T I_i a_g                                             \\
    C_{jk} &= \sum_{i \ge \max(j,k)} s_{ij}^T \big(I_i (v_k \times s_{ik}) + B(I_i, v_i) s_{ik}\big)
             \quad\text{(Echeandia \& Wensing 2021)}                                       \\
    p_j    &= \sum_{i \ge j} s_{ij}^T I_i v_i   \quad\text{(eq. 3.2, } p = M\dot q)          \\
    \beta_j &= \sum_{i \ge j} s_{ij}^T \big(v_j \times^* I_i v_i - I_i a_g\big) + f_{v,j}\dot q_j
             = G + \tau_f - C^T \dot q \quad\text{(eq. 3.3)}

where ``a_g = [0; g]`` is the spatial acceleration of gravity, every quantity of the i-th term is in body i's
coordinates, and ``B`` is :func:`detector.model.spatial.coriolis_factor`, which makes ``M_dot - 2C``
skew-symmetric (eq. 3.1). The last line follows from ``p_dot_j = S_dot_j . H_j + S_j . H_dot_j`` with
``H_j`` the momentum of the subtree from body j and ``S_dot_j = v_j x S_j``. Each sum is linear in ``pi_i``
through :func:`detector.model.spatial.inertia_regressor`, which gives the regressors of eq. 2.3 (``tau = Y X``),
of the momentum (``p = Y_p X``) and of beta (``beta = Y_beta X``) over the *standard* parameters; the
*base* parameters X are the identifiable combinations of those (:mod:`detector.model.base_parameters`).

Symbols (code -> paper): ``mass_matrix`` -> M(q), ``coriolis_matrix`` -> C(q, qd) with
``C(q, qd) qd`` the paper's C vector, ``gravity`` -> G(q), ``friction`` -> tau_f (eq. 2.2),
``regressor`` -> Y(q, qd, qdd), ``parameters()`` -> X, ``ee_jacobian`` -> J(q) of eq. 2.4.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from detector.model.base_parameters import BaseParameters, find_base_parameters
from detector.model.spatial import (
    coriolis_factor,
    cross,
    force_cross,
    inertia_regressor,
    motion_cross,
    plucker_from_world,
    spatial_inertia,
)
from detector.robot.arm import N_JOINTS, ArmParams, link_inertias

__all__ = ["AnalyticModel", "N_STANDARD"]

N_STANDARD = 10 * N_JOINTS + N_JOINTS
"""Standard parameters: 10 inertial per link (Pinocchio's order) then 3 viscous friction coefficients."""


_BASE_CACHE: dict[tuple, BaseParameters] = {}


def _rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass
class _Chain:
    """Kinematic quantities of one state, shared by the public methods (all body i ordered 0..2)."""

    rotations: list[np.ndarray]  # R_i, body -> world
    origins: list[np.ndarray]  # o_i, world [m]
    screws: list[np.ndarray]  # S_i, world spatial motion vectors
    xforms: list[np.ndarray]  # X_i, world -> body i motion transform
    velocities: list[np.ndarray]  # v_i, world spatial
    jac: list[list[np.ndarray]]  # jac[i][j] = s_ij = X_i S_j for j <= i
    gravity_body: list[np.ndarray]  # X_i a_g


class AnalyticModel:
    """The separately parameterized rigid-body model of the arm (paper eq. 2.1 - 3.4).

    Args:
        params: the arm this model believes in; it may differ from the simulated one.
    """

    def __init__(self, params: ArmParams | None = None) -> None:
        self.params = params if params is not None else ArmParams()
        p = self.params
        self.n = N_JOINTS
        inertias = link_inertias(p)
        self._pi = np.stack([li.standard_parameters() for li in inertias])
        self._inertia = [spatial_inertia(pi) for pi in self._pi]
        self._fv = np.array(p.viscous_friction)
        # Fixed part of the DH transform from body i-1 to body i: Tz(d) Tx(a) Rx(alpha) of joint i-1.
        self._offset_pos = [np.zeros(3)] + [np.array([p.dh_a[i], 0.0, p.dh_d[i]]) for i in range(N_JOINTS - 1)]
        self._offset_rot = [np.eye(3)] + [_rot_x(p.dh_alpha[i]) for i in range(N_JOINTS - 1)]
        self._ee_pos = p.ee_offset()
        self._a_g = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -p.gravity])
        # The base parameters depend on the geometry only (DH table and gravity): found once per geometry.
        key = (p.dh_alpha, p.dh_a, p.dh_d, p.gravity)
        if key not in _BASE_CACHE:
            _BASE_CACHE[key] = find_base_parameters(self.standard_regressor)
        self.base: BaseParameters = _BASE_CACHE[key]
        self._x = self.base.from_standard(self.standard_parameters())

    # ------------------------------------------------------------------ kinematics
    def _chain(self, q: np.ndarray, qd: np.ndarray | None = None) -> _Chain:
        rot, pos = np.eye(3), np.zeros(3)
        rotations, origins, screws, xforms = [], [], [], []
        for i in range(self.n):
            pos = pos + rot @ self._offset_pos[i]
            rot = rot @ self._offset_rot[i] @ _rot_z(q[i])
            z = rot[:, 2]
            rotations.append(rot)
            origins.append(pos)
            screws.append(np.concatenate([z, cross(pos, z)]))
            xforms.append(plucker_from_world(rot, pos))
        velocities = []
        v = np.zeros(6)
        for i in range(self.n):
            v = v + screws[i] * (0.0 if qd is None else qd[i])
            velocities.append(v)
        jac = [[xforms[i] @ screws[j] for j in range(i + 1)] for i in range(self.n)]
        gravity_body = [x @ self._a_g for x in xforms]
        return _Chain(rotations, origins, screws, xforms, velocities, jac, gravity_body)

    def ee_position(self, q: np.ndarray) -> np.ndarray:
        """End-effector position p_e(q) in world coordinates [m] (origin of DH frame 3)."""
        ch = self._chain(q)
        return ch.origins[-1] + ch.rotations[-1] @ self._ee_pos

    def ee_jacobian(self, q: np.ndarray) -> np.ndarray:
        """Position Jacobian J(q) of the end-effector, world coordinates, 3x3 (eq. 2.4: tau_ext = J^T F).

        Column j is ``z_j x (p_e - o_j)`` with ``z_j`` and ``o_j`` the axis and a point of joint j.
        """
        ch = self._chain(q)
        p_e = ch.origins[-1] + ch.rotations[-1] @ self._ee_pos
        return np.column_stack([cross(ch.rotations[j][:, 2], p_e - ch.origins[j]) for j in range(self.n)])

    def body_poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World rotations (n x 3 x 3 x 3) and origins (n x 3 x 3) of the three body frames, q: n x 3."""
        q = np.asarray(q, dtype=float).reshape(-1, self.n)
        n = len(q)
        rot = np.broadcast_to(np.eye(3), (n, 3, 3))
        pos = np.zeros((n, 3))
        rotations, origins = [], []
        for i in range(self.n):
            pos = pos + rot @ self._offset_pos[i]
            c, s = np.cos(q[:, i]), np.sin(q[:, i])
            rz = np.zeros((n, 3, 3))
            rz[:, 0, 0], rz[:, 0, 1], rz[:, 1, 0], rz[:, 1, 1], rz[:, 2, 2] = c, -s, s, c, 1.0
            rot = rot @ self._offset_rot[i] @ rz
            rotations.append(rot)
            origins.append(pos)
        return np.stack(rotations, axis=1), np.stack(origins, axis=1)

    def ee_positions(self, q: np.ndarray) -> np.ndarray:
        """:meth:`ee_position` at many configurations at once: q is n x 3, the result n x 3 [m]."""
        rot, org = self.body_poses(q)
        return org[:, -1] + rot[:, -1] @ self._ee_pos

    def ee_jacobians(self, q: np.ndarray) -> np.ndarray:
        """:meth:`ee_jacobian` at many configurations at once: q is n x 3, the result n x 3 x 3."""
        rot, org = self.body_poses(q)
        p_e = org[:, -1] + rot[:, -1] @ self._ee_pos
        return np.stack([np.cross(rot[:, j, :, 2], p_e - org[:, j]) for j in range(self.n)], axis=2)

    def ee_jacobian_dot(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Time derivative of :meth:`ee_jacobian` along the motion, 3x3.

        Column j is ``(w_j x z_j) x (p_e - o_j) + z_j x (pd_e - od_j)`` with the world angular velocity
        ``w_j`` of body j and the velocities of the end-effector and of the joint's origin.
        """
        ch = self._chain(q, qd)
        p_e = ch.origins[-1] + ch.rotations[-1] @ self._ee_pos
        v_e = ch.velocities[-1]
        pd_e = v_e[3:] + cross(v_e[:3], p_e)
        cols = []
        for j in range(self.n):
            w, z, o = ch.velocities[j][:3], ch.rotations[j][:, 2], ch.origins[j]
            od = ch.velocities[j][3:] + cross(w, o)
            cols.append(cross(cross(w, z), p_e - o) + cross(z, pd_e - od))
        return np.column_stack(cols)

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia matrix M(q) (eq. 2.1), symmetric positive definite, 3x3."""
        ch = self._chain(q)
        m = np.zeros((self.n, self.n))
        for i in range(self.n):
            jac = np.column_stack(ch.jac[i])
            m[: i + 1, : i + 1] += jac.T @ self._inertia[i] @ jac
        return m

    def coriolis_matrix(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Coriolis/centrifugal matrix C(q, qd) with M_dot = C + C^T (eq. 3.1); ``C qd`` is eq. 2.1's term."""
        ch = self._chain(q, qd)
        c = np.zeros((self.n, self.n))
        for i in range(self.n):
            jac = np.column_stack(ch.jac[i])
            v_i = ch.xforms[i] @ ch.velocities[i]
            # d/dt of body i's Jacobian column k is v_k x s_ik (the axis of joint k moves with body k).
            jac_dot = np.column_stack(
                [motion_cross(ch.xforms[i] @ ch.velocities[k]) @ ch.jac[i][k] for k in range(i + 1)]
            )
            inertia = self._inertia[i]
            c[: i + 1, : i + 1] += jac.T @ (inertia @ jac_dot + coriolis_factor(inertia, v_i) @ jac)
        return c

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Gravity torque G(q) (eq. 2.1) [N m]."""
        ch = self._chain(q)
        g = np.zeros(self.n)
        for i in range(self.n):
            w = self._inertia[i] @ ch.gravity_body[i]
            for j in range(i + 1):
                g[j] -= ch.jac[i][j] @ w
        return g

    def friction(self, qd: np.ndarray) -> np.ndarray:
        """Viscous joint friction tau_f = f_v qd (eq. 2.2) [N m]."""
        return self._fv * qd

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Joint torque tau = M qdd + C qd + G + tau_f of eq. 2.1 with tau_ext = 0 (Newton-Euler) [N m]."""
        ch = self._chain(q, qd)
        tau = self.friction(qd)
        acc = np.zeros(6)
        for i in range(self.n):
            acc = acc + ch.screws[i] * qdd[i] + motion_cross(ch.velocities[i]) @ ch.screws[i] * qd[i]
            x = ch.xforms[i]
            v_i, a_i = x @ ch.velocities[i], x @ acc
            inertia = self._inertia[i]
            wrench = inertia @ (a_i - ch.gravity_body[i]) + force_cross(v_i) @ inertia @ v_i
            for j in range(i + 1):
                tau[j] += ch.jac[i][j] @ wrench
        return tau

    def momentum(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Generalized momentum p = M(q) qd (eq. 3.2) [kg m^2/s]."""
        ch = self._chain(q, qd)
        p = np.zeros(self.n)
        for i in range(self.n):
            h = self._inertia[i] @ (ch.xforms[i] @ ch.velocities[i])
            for j in range(i + 1):
                p[j] += ch.jac[i][j] @ h
        return p

    def beta(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """beta = G(q) + tau_f - C(q, qd)^T qd, so that p_dot = tau + tau_ext - beta (eq. 3.3) [N m]."""
        ch = self._chain(q, qd)
        out = self.friction(qd)
        for i in range(self.n):
            x, inertia = ch.xforms[i], self._inertia[i]
            h = inertia @ (x @ ch.velocities[i])
            w_g = inertia @ ch.gravity_body[i]
            for j in range(i + 1):
                out[j] += ch.jac[i][j] @ (force_cross(x @ ch.velocities[j]) @ h - w_g)
        return out

    # ------------------------------------------------------------------ regressors
    def standard_parameters(self) -> np.ndarray:
        """The 33 standard parameters: per link ``[m, mc (3), I_O (6)]`` in Pinocchio's order, then f_v."""
        return np.concatenate([self._pi.ravel(), self._fv])

    def standard_regressor(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Y_std with ``Y_std @ standard_parameters() == inverse_dynamics(q, qd, qdd)``, 3x33."""
        ch = self._chain(q, qd)
        y = np.zeros((self.n, N_STANDARD))
        acc = np.zeros(6)
        for i in range(self.n):
            acc = acc + ch.screws[i] * qdd[i] + motion_cross(ch.velocities[i]) @ ch.screws[i] * qd[i]
            x = ch.xforms[i]
            v_i, a_i = x @ ch.velocities[i], x @ acc
            block = inertia_regressor(a_i - ch.gravity_body[i]) + force_cross(v_i) @ inertia_regressor(v_i)
            for j in range(i + 1):
                y[j, 10 * i : 10 * i + 10] = ch.jac[i][j] @ block
        y[:, 10 * self.n :] = np.diag(qd)
        return y

    def standard_momentum_regressor(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Y_p,std with ``Y_p,std @ standard_parameters() == momentum(q, qd)``, 3x33."""
        ch = self._chain(q, qd)
        y = np.zeros((self.n, N_STANDARD))
        for i in range(self.n):
            block = inertia_regressor(ch.xforms[i] @ ch.velocities[i])
            for j in range(i + 1):
                y[j, 10 * i : 10 * i + 10] = ch.jac[i][j] @ block
        return y

    def standard_beta_regressor(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Y_beta,std with ``Y_beta,std @ standard_parameters() == beta(q, qd)``, 3x33."""
        ch = self._chain(q, qd)
        y = np.zeros((self.n, N_STANDARD))
        for i in range(self.n):
            x = ch.xforms[i]
            k_v = inertia_regressor(x @ ch.velocities[i])
            k_g = inertia_regressor(ch.gravity_body[i])
            for j in range(i + 1):
                y[j, 10 * i : 10 * i + 10] = ch.jac[i][j] @ (force_cross(x @ ch.velocities[j]) @ k_v - k_g)
        y[:, 10 * self.n :] = np.diag(qd)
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
