"""The two independent references the analytic model is held to: MuJoCo and Pinocchio.

Both load the same MJCF (``to_mjcf(params)``) and compute, with their own algorithms, the quantities that
:class:`detector.AnalyticModel` computes from :class:`detector.ArmParams`. The tests and the
``collision-testbed check`` command use these thin wrappers, so that what the command prints is what the
tests assert.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from detector.model.dynamics import AnalyticModel
from detector.robot.arm import N_JOINTS, ArmParams
from detector.robot.mjcf import to_mjcf
from detector.sim.simulator import ee_force_to_xfrc, load_model

__all__ = ["MujocoReference", "PinocchioReference", "Agreement", "agreement", "random_states"]


class MujocoReference:
    """MuJoCo's own dynamics of the arm (``mj_inverse``, ``mj_fullM``, ``qfrc_bias``, ``mj_jacSite``)."""

    def __init__(self, params: ArmParams | None = None) -> None:
        self.model = load_model(params)
        self.data = mujoco.MjData(self.model)
        self._ee = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, "ee")
        self._link3 = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, f"link{N_JOINTS}")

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
        self._set(q)
        mujoco.mj_forward(self.model, self.data)
        out = np.zeros((N_JOINTS, N_JOINTS))
        mujoco.mj_fullM(self.model, self.data, out)
        return out

    def bias(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``qfrc_bias`` = C(q, qd) qd + G(q)."""
        self._set(q, qd)
        mujoco.mj_forward(self.model, self.data)
        return self.data.qfrc_bias.copy()

    def ee_position(self, q: np.ndarray) -> np.ndarray:
        self._set(q)
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.site_xpos[self._ee].copy()

    def ee_jacobian(self, q: np.ndarray) -> np.ndarray:
        self._set(q)
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        jacp = np.zeros((3, N_JOINTS))
        mujoco.mj_jacSite(self.model, self.data, jacp, None, self._ee)
        return jacp

    def generalized_force_of_ee_force(self, q: np.ndarray, force_world: np.ndarray) -> np.ndarray:
        """The joint torque MuJoCo itself produces from an end-effector force written to ``xfrc_applied``.

        Runs ``mj_forward`` at rest with zero control and the row of :func:`ee_force_to_xfrc`, and returns
        ``M qacc + qfrc_bias - qfrc_passive``: everything but the applied force cancels.
        """
        self._set(q)
        mujoco.mj_kinematics(self.model, self.data)
        row = ee_force_to_xfrc(force_world, self.data.site_xpos[self._ee], self.data.xipos[self._link3])
        self.data.xfrc_applied[self._link3] = row
        mujoco.mj_forward(self.model, self.data)
        m = np.zeros((N_JOINTS, N_JOINTS))
        mujoco.mj_fullM(self.model, self.data, m)
        return m @ self.data.qacc + self.data.qfrc_bias - self.data.qfrc_passive


class PinocchioReference:
    """Pinocchio on the model ``pinocchio.buildModelFromMJCF`` builds from the same MJCF.

    Pinocchio's ``rnea`` ignores joint damping, so the viscous friction f_v qd is added here; its MJCF
    parser also leaves ``<option gravity>`` aside (the model keeps Pinocchio's default 9.81), so gravity
    is set from the same ArmParams.
    """

    def __init__(self, params: ArmParams | None = None) -> None:
        self.params = params if params is not None else ArmParams()
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "arm3r.xml"
            path.write_text(to_mjcf(self.params))
            self.model = pin.buildModelFromMJCF(str(path))
        self.model.gravity.linear = np.array([0.0, 0.0, -self.params.gravity])
        self.data = self.model.createData()
        self._fv = np.array(self.params.viscous_friction)

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        return pin.rnea(self.model, self.data, q, qd, qdd) + self._fv * qd

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        m = pin.crba(self.model, self.data, q)
        return np.triu(m) + np.triu(m, 1).T  # crba fills the upper triangle only

    def coriolis_matrix(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        return pin.computeCoriolisMatrix(self.model, self.data, q, qd).copy()

    def torque_regressor(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """``computeJointTorqueRegressor``: 3 x 30, 10 columns per joint in its joint frame, no friction."""
        return pin.computeJointTorqueRegressor(self.model, self.data, q, qd, qdd).copy()

    def standard_parameters(self) -> np.ndarray:
        """The 30 inertial parameters Pinocchio read from the MJCF (``toDynamicParameters`` per joint)."""
        return np.concatenate([self.model.inertias[j].toDynamicParameters() for j in range(1, self.model.njoints)])


def random_states(
    n: int, seed: int, q_max: float = np.pi, qd_max: float = 3.0, qdd_max: float = 10.0
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Seeded uniform random (q, qd, qdd) with |q| <= q_max, |qd| <= qd_max, |qdd| <= qdd_max."""
    rng = np.random.default_rng(seed)
    return [
        (
            rng.uniform(-q_max, q_max, N_JOINTS),
            rng.uniform(-qd_max, qd_max, N_JOINTS),
            rng.uniform(-qdd_max, qdd_max, N_JOINTS),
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


def agreement(params: ArmParams | None = None, n_states: int = 100, seed: int = 0) -> Agreement:
    """Compare the analytic model with MuJoCo and Pinocchio over ``n_states`` seeded random states."""
    model = AnalyticModel(params)
    mj, pn = MujocoReference(params), PinocchioReference(params)
    x = model.parameters()
    err = dict.fromkeys(Agreement.__dataclass_fields__, 0.0)
    for q, qd, qdd in random_states(n_states, seed):
        tau = model.inverse_dynamics(q, qd, qdd)
        tau_mj = mj.inverse_dynamics(q, qd, qdd)
        m = model.mass_matrix(q)
        updates = {
            "inverse_dynamics_mujoco": np.abs(tau - tau_mj).max(),
            "inverse_dynamics_pinocchio": np.abs(tau - pn.inverse_dynamics(q, qd, qdd)).max(),
            "regressor_times_x_mujoco": np.abs(model.regressor(q, qd, qdd) @ x - tau_mj).max(),
            "mass_matrix_mujoco": np.abs(m - mj.mass_matrix(q)).max(),
            "mass_matrix_pinocchio": np.abs(m - pn.mass_matrix(q)).max(),
            "bias_mujoco": np.abs(model.coriolis_matrix(q, qd) @ qd + model.gravity(q) - mj.bias(q, qd)).max(),
            "max_torque": np.abs(tau_mj).max(),
        }
        for key, value in updates.items():
            err[key] = max(err[key], float(value))
    return Agreement(**err)
