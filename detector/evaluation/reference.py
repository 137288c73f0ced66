"""The two independent references the analytic model is held to, for any serial arm: MuJoCo and Pinocchio.

MuJoCo loads the MJCF the testbed simulates (generated, ``to_mjcf(arm)``, or the arm's own file as the
testbed edits it), Pinocchio the MJCF generated from the arm's description; each computes, with its own
algorithms, the quantities that :class:`detector.AnalyticModel` computes from the description. MuJoCo's
constraints are off (joint limits and contacts exert nothing at rest; friction loss, a soft constraint, is
compared apart: :func:`detector.evaluation.file_check.friction_gap`), so the model they are held to is the
rigid body with armature and viscous friction (``AnalyticModel(arm, coulomb=False)``). An arm read from a
file is also held to both references reading that file itself (:mod:`detector.evaluation.file_check`). The
tests and the ``collision-testbed check`` command use these thin wrappers, so that what the command prints
is what the tests assert.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from detector.exceptions import InvalidParameterError
from detector.model.dynamics import AnalyticModel, as_serial_arm
from detector.model.kernels import COULOMB_WIDTH_RAD_S
from detector.robot.arm import ArmParams
from detector.robot.description import EE, SerialArm
from detector.robot.mjcf import to_mjcf
from detector.robot.mjcf_file import site_name
from detector.sim.simulator import load_model

__all__ = ["MujocoReference", "PinocchioReference", "Agreement", "agreement", "random_states"]

Arm = ArmParams | SerialArm | None


class MujocoReference:
    """MuJoCo's own dynamics of the arm (``mj_inverse``, ``mj_fullM``, ``qfrc_bias``, ``mj_jacSite``)."""

    def __init__(self, arm: Arm = None) -> None:
        self.model = load_model(arm if arm is not None else ArmParams())
        self.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
        self.data = mujoco.MjData(self.model)
        self.n = int(self.model.nv)
        self._file = isinstance(arm, SerialArm) and arm.simulates_file

    def site(self, point: str = EE) -> int:
        """The id of the site of a contact point (``testbed/<point>`` in an arm's own file)."""
        site = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, site_name(point) if self._file else point)
        if site < 0:
            raise InvalidParameterError(f"the simulated arm has no site for the contact point {point!r}")
        return site

    def _set(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        self.data.qpos[:] = q
        self.data.qvel[:] = 0.0 if qd is None else qd
        self.data.xfrc_applied[:] = 0.0
        self.data.ctrl[:] = 0.0

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """``qfrc_inverse`` = M qdd + bias - qfrc_passive, and qfrc_passive = -f_v qd (damping)."""
        self._set(q, qd)
        self.data.qacc[:] = qdd
        mujoco.mj_inverse(self.model, self.data)
        return self.data.qfrc_inverse.copy()

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """``mj_fullM`` of MuJoCo's sparse inertia after ``mj_forward``, n x n [kg m^2]."""
        self._set(q)
        mujoco.mj_forward(self.model, self.data)
        out = np.zeros((self.n, self.n))
        mujoco.mj_fullM(self.model, self.data, out)
        return out

    def bias(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``qfrc_bias`` = C(q, qd) qd + G(q)."""
        self._set(q, qd)
        mujoco.mj_forward(self.model, self.data)
        return self.data.qfrc_bias.copy()

    def point_position(self, q: np.ndarray, point: str = EE) -> np.ndarray:
        """``site_xpos`` of a contact point's site [m], world."""
        self._set(q)
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.site_xpos[self.site(point)].copy()

    def point_jacobian(self, q: np.ndarray, point: str = EE) -> np.ndarray:
        """``mj_jacSite`` (position rows) of a contact point's site, 3 x n."""
        self._set(q)
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        jacp = np.zeros((3, self.n))
        mujoco.mj_jacSite(self.model, self.data, jacp, None, self.site(point))
        return jacp

    def ee_position(self, q: np.ndarray) -> np.ndarray:
        return self.point_position(q)

    def ee_jacobian(self, q: np.ndarray) -> np.ndarray:
        return self.point_jacobian(q)

    def generalized_force_of_point_force(self, q: np.ndarray, force_world: np.ndarray, point: str = EE) -> np.ndarray:
        """The joint torque of a force at a contact point, by MuJoCo's own ``mj_applyFT`` at that site.

        Independent of how the step loop writes a push (:meth:`generalized_force_of_xfrc` checks that).
        """
        self._set(q)
        mujoco.mj_forward(self.model, self.data)
        site = self.site(point)
        body = int(self.model.site_bodyid[site])
        qfrc = np.zeros(self.model.nv)
        force = np.asarray(force_world, dtype=float)
        mujoco.mj_applyFT(self.model, self.data, force, np.zeros(3), self.data.site_xpos[site].copy(), body, qfrc)
        return qfrc

    def generalized_force_of_xfrc(self, q: np.ndarray, xfrc_applied: np.ndarray) -> np.ndarray:
        """The joint torque MuJoCo's dynamics make of an ``xfrc_applied`` array (nbody x 6) at q, at rest.

        Runs ``mj_forward`` with zero control and returns ``M qacc + qfrc_bias - qfrc_passive``: everything
        but the applied wrenches cancels.
        """
        self._set(q)
        self.data.xfrc_applied[:] = xfrc_applied
        mujoco.mj_forward(self.model, self.data)
        m = np.zeros((self.n, self.n))
        mujoco.mj_fullM(self.model, self.data, m)
        tau = m @ self.data.qacc + self.data.qfrc_bias - self.data.qfrc_passive
        self.data.xfrc_applied[:] = 0.0
        return tau

    def generalized_force_of_ee_force(self, q: np.ndarray, force_world: np.ndarray) -> np.ndarray:
        return self.generalized_force_of_point_force(q, force_world)


class PinocchioReference:
    """Pinocchio on the model ``pinocchio.buildModelFromMJCF`` builds from the same MJCF (written to a
    temporary file: pinocchio 4.1's ``buildModelFromXML`` reads URDF only).

    Pinocchio's ``rnea`` ignores joint damping, so the viscous friction f_v qd is added here (its armature,
    read from the MJCF, it keeps); its MJCF parser also leaves ``<option gravity>`` aside (the model keeps
    Pinocchio's default 9.81), so gravity is set from the same description. Its joint frames are the MJCF
    bodies' frames, so its inertial parameters (``toDynamicParameters``: ``[m, m c, I_xx, I_xy, I_yy, I_xz,
    I_yz, I_zz]`` about the joint frame) are the first 10 n of :meth:`AnalyticModel.standard_parameters`;
    the last 3 n (f_v, f_c, I_a) it has not.
    """

    def __init__(self, arm: Arm = None) -> None:
        self.arm = as_serial_arm(arm)
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / f"{self.arm.name}.xml"
            path.write_text(to_mjcf(arm if arm is not None else ArmParams()))
            self.model = pin.buildModelFromMJCF(str(path))
        self.model.gravity.linear = np.array([0.0, 0.0, -self.arm.gravity])
        self.data = self.model.createData()
        self.n = self.model.nv
        self._fv = np.array(self.arm.viscous_friction)

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """``pinocchio.rnea`` + f_v qd: the rigid body with armature and viscous friction [N m]."""
        return pin.rnea(self.model, self.data, q, qd, qdd) + self._fv * qd

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        m = np.array(pin.crba(self.model, self.data, q)).reshape(self.n, self.n)
        return np.triu(m) + np.triu(m, 1).T  # crba fills the upper triangle only

    def coriolis_matrix(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        return np.array(pin.computeCoriolisMatrix(self.model, self.data, q, qd)).reshape(self.n, self.n)

    def torque_regressor(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """``computeJointTorqueRegressor``: n x 10n, 10 columns per joint in its joint frame, no friction."""
        # Pinocchio hands back a flat row for a 1-joint arm.
        return np.array(pin.computeJointTorqueRegressor(self.model, self.data, q, qd, qdd)).reshape(self.n, -1)

    def standard_regressor(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Pinocchio's regressor with the friction columns ``diag(qd)`` and ``diag(tanh(qd / w))`` and the
        armature columns ``diag(qdd)`` appended: n x 13n, our order (the appended columns are the model's
        definition, written here again from eq. 2.2, the width and M + diag(I_a), not taken from our code)."""
        width = COULOMB_WIDTH_RAD_S
        friction = [np.diag(qd), np.diag(np.tanh(np.asarray(qd) / width))]
        return np.hstack([self.torque_regressor(q, qd, qdd), *friction, np.diag(qdd)])

    def standard_parameters(self) -> np.ndarray:
        """The 10 n inertial parameters Pinocchio read from the MJCF (``toDynamicParameters`` per joint)."""
        return np.concatenate([self.model.inertias[j].toDynamicParameters() for j in range(1, self.model.njoints)])


def random_states(
    n: int, seed: int, q_max: float = np.pi, qd_max: float = 3.0, qdd_max: float = 10.0, joints: int = 3
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """``n`` seeded uniform random (q, qd, qdd) of a ``joints``-joint arm, |q| <= q_max [rad],
    |qd| <= qd_max [rad/s], |qdd| <= qdd_max [rad/s^2], drawn state by state as q, qd, qdd from
    ``numpy.random.default_rng(seed)``."""
    rng = np.random.default_rng(seed)
    return [
        (
            rng.uniform(-q_max, q_max, joints),
            rng.uniform(-qd_max, qd_max, joints),
            rng.uniform(-qdd_max, qdd_max, joints),
        )
        for _ in range(n)
    ]


@dataclass(frozen=True)
class Agreement:
    """Largest absolute differences between the analytic model and the references over random states."""

    inverse_dynamics_mujoco: float  # [N m]
    inverse_dynamics_pinocchio: float  # [N m]
    regressor_times_x_mujoco: float  # Y(q, qd, qdd) X vs mj_inverse [N m]
    mass_matrix_mujoco: float  # [kg m^2]
    mass_matrix_pinocchio: float  # [kg m^2]
    bias_mujoco: float  # C qd + G vs qfrc_bias [N m]
    max_torque: float  # largest |tau| seen, for scale [N m]
    standard_regressor_pinocchio: float = 0.0  # Y_std vs computeJointTorqueRegressor | diag(qd), entries
    point_jacobian_mujoco: float = 0.0  # J_c of every contact point vs mj_jacSite [m]
    n_joints: int = 3

    def torque_rows(self) -> list[tuple[str, float, str]]:
        """(label, value, unit) of each compared quantity, in the order ``check`` prints them."""
        return [
            ("inverse dynamics vs mj_inverse", self.inverse_dynamics_mujoco, "N m"),
            ("inverse dynamics vs pinocchio.rnea + f_v qd", self.inverse_dynamics_pinocchio, "N m"),
            ("Y(q, qd, qdd) X vs mj_inverse", self.regressor_times_x_mujoco, "N m"),
            ("M(q) vs mj_fullM", self.mass_matrix_mujoco, "kg m^2"),
            ("M(q) vs pinocchio.crba", self.mass_matrix_pinocchio, "kg m^2"),
            ("C(q, qd) qd + G(q) vs qfrc_bias", self.bias_mujoco, "N m"),
            ("Y_std vs pinocchio regressor | diag(qd)", self.standard_regressor_pinocchio, "(entries)"),
            ("J_c of every contact point vs mj_jacSite", self.point_jacobian_mujoco, "m"),
        ]

    @property
    def worst(self) -> float:
        """The largest of the differences (every one is round-off when the model is right)."""
        return max(value for _, value, _ in self.torque_rows())


def agreement(arm: Arm = None, n_states: int = 100, seed: int = 0) -> Agreement:
    """Compare the analytic model with MuJoCo and Pinocchio over ``n_states`` seeded random states.

    Args:
        arm: the arm (an :class:`ArmParams` or a :class:`SerialArm`; None for the paper's).
        n_states: how many random states (:func:`random_states`).
        seed: their seed.
    """
    arm = arm if arm is not None else ArmParams()
    model = AnalyticModel(arm, coulomb=False)  # the Coulomb term is a friction law of its own (module docstring)
    mj, pn = MujocoReference(arm), PinocchioReference(arm)
    points = [p.name for p in model.arm.points]
    x = model.parameters()
    err = dict.fromkeys(("inverse_dynamics_mujoco", "inverse_dynamics_pinocchio", "regressor_times_x_mujoco"), 0.0)
    err |= dict.fromkeys(("mass_matrix_mujoco", "mass_matrix_pinocchio", "bias_mujoco", "max_torque"), 0.0)
    err |= dict.fromkeys(("standard_regressor_pinocchio", "point_jacobian_mujoco"), 0.0)
    for q, qd, qdd in random_states(n_states, seed, joints=model.n):
        tau = model.inverse_dynamics(q, qd, qdd)
        tau_mj = mj.inverse_dynamics(q, qd, qdd)
        m = model.mass_matrix(q)
        y_std = model.standard_regressor(q, qd, qdd)
        updates = {
            "inverse_dynamics_mujoco": np.abs(tau - tau_mj).max(),
            "inverse_dynamics_pinocchio": np.abs(tau - pn.inverse_dynamics(q, qd, qdd)).max(),
            "regressor_times_x_mujoco": np.abs(model.regressor(q, qd, qdd) @ x - tau_mj).max(),
            "mass_matrix_mujoco": np.abs(m - mj.mass_matrix(q)).max(),
            "mass_matrix_pinocchio": np.abs(m - pn.mass_matrix(q)).max(),
            "bias_mujoco": np.abs(model.coriolis_matrix(q, qd) @ qd + model.gravity(q) - mj.bias(q, qd)).max(),
            "max_torque": np.abs(tau_mj).max(),
            "standard_regressor_pinocchio": np.abs(y_std - pn.standard_regressor(q, qd, qdd)).max(),
            "point_jacobian_mujoco": max(
                np.abs(model.point_jacobian(q, p) - mj.point_jacobian(q, p)).max() for p in points
            ),
        }
        for key, value in updates.items():
            err[key] = max(err[key], float(value))
    return Agreement(**err, n_joints=model.n)
