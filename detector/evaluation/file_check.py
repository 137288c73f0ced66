"""The analytic model of a robot read from a file, held to MuJoCo and Pinocchio each loading that file itself.

:mod:`detector.evaluation.reference` compares the model with MuJoCo and Pinocchio on the MJCF the testbed
simulates (generated, or the user's file as the testbed edits it). Here the references read the user's own
file (``MjModel.from_xml_path`` and ``pinocchio.buildModelFromMJCF`` for an MJCF, the URDF for a URDF,
whose meshes MuJoCo would need are left out of its copy: a URDF's inertias are explicit), with every joint
the testbed locks held at its value with zero velocity and acceleration, so that the rows of the arm's
joints are the dynamics of the locked arm. Constraints are off in MuJoCo's copy (the equalities and tendons
of a locked gripper, limits and contacts exert nothing at rest; friction loss is compared apart), so
``qfrc_inverse = M qdd + C qd + G - qfrc_passive`` is the rigid body with armature and damping.

A URDF gives no armature and no identified friction (its ``<dynamics>`` is simulator tuning): the model's,
from the per-robot table, are added to Pinocchio's torque and to MuJoCo's with its damping switched off.
An MJCF actuator's own armature and damping (MuJoCo 4), which Pinocchio's MJCF parser does not read, are
added to Pinocchio's side as MuJoCo reads them (gear^2 times each).
An MJCF body that moves with the arm and has no ``<inertial>`` takes its inertia from its geoms, which
MuJoCo computes (mesh volumes included) and Pinocchio's MJCF parser does not: Pinocchio is then no
reference for that file, and the check says which body (the generated MJCF, with the inertias written out,
still holds the model to Pinocchio).

The friction laws differ by construction: the model's Coulomb term is ``f_c tanh(qd / w)``, MuJoCo's
``frictionloss`` a soft constraint, at most ``f_c`` in magnitude (all of it while a joint slides, less while
it sticks, and less on a joint so light that its soft constraint creeps). :func:`friction_gap` measures the
two at the same states: MuJoCo's constraint force in forward dynamics under the torque that the model
says gives the state's acceleration.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from detector.exceptions import ModelFileError
from detector.model.dynamics import AnalyticModel
from detector.model.kernels import COULOMB_WIDTH_RAD_S
from detector.robot.description import SerialArm
from detector.robot.mjcf_file import simulation_model

__all__ = ["FileReference", "FileAgreement", "file_agreement", "friction_gap"]


def _urdf_without_geometry(path: Path) -> str:
    """The URDF's text without its ``<visual>`` and ``<collision>`` elements (MuJoCo would look for their
    meshes; the dynamics are in the ``<inertial>`` elements)."""
    root = ET.parse(path).getroot()
    for link in root.iter("link"):
        for kind in ("visual", "collision"):
            for element in link.findall(kind):
                link.remove(element)
    return ET.tostring(root, encoding="unicode")


_ON_JOINT = (int(mujoco.mjtTrn.mjTRN_JOINT), int(mujoco.mjtTrn.mjTRN_JOINTINPARENT))  # gear acts on a joint


def _first_line(exc: Exception) -> str:
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    return "; ".join(lines[:2]) if lines else type(exc).__name__


class FileReference:
    """MuJoCo and Pinocchio on the arm's own file, its locked joints held (module docstring).

    Args:
        arm: an arm read from an MJCF or URDF file (its ``model_file``).

    Raises:
        ModelFileError: an arm not read from a file, or a file one of the references reads differently (a
            joint of the arm it does not have).
    """

    def __init__(self, arm: SerialArm) -> None:
        mf = arm.model_file
        if mf is None:
            raise ModelFileError(f"the arm {arm.name!r} is not read from a file")
        self.arm, self.path, self.urdf = arm, Path(mf.path), mf.kind == "urdf"
        self.n = arm.n
        names = [j.name for j in arm.joints]
        locked = dict(mf.locked)
        # MuJoCo
        try:
            if self.urdf:
                self.mj = mujoco.MjModel.from_xml_string(_urdf_without_geometry(self.path))
                self.mj.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_DAMPER)
            else:
                self.mj = mujoco.MjModel.from_xml_path(str(self.path))
        except ValueError as exc:
            raise ModelFileError(f"MuJoCo cannot read {self.path} as a reference: {_first_line(exc)}") from None
        self.mj.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
        self.mj.opt.gravity[:] = (0.0, 0.0, -arm.gravity)
        self.md = mujoco.MjData(self.mj)
        self.mj_dof = np.array([self._mj_joint(name, "dofadr") for name in names])
        self.mj_qpos0 = self.md.qpos.copy()
        for name, value in locked.items():
            self.mj_qpos0[self._mj_joint(name, "qposadr")] = value
        self.mj_q = np.array([self._mj_joint(name, "qposadr") for name in names])
        # Pinocchio
        build = pin.buildModelFromUrdf if self.urdf else pin.buildModelFromMJCF
        try:
            self.pin = build(str(self.path))
        except (ValueError, RuntimeError) as exc:
            raise ModelFileError(f"Pinocchio cannot read {self.path} as a reference: {_first_line(exc)}") from None
        self.pin.gravity.linear = np.array([0.0, 0.0, -arm.gravity])
        self.pd = self.pin.createData()
        self.pin_joints = [self._pin_joint(name) for name in names]
        self.pin_q0 = pin.neutral(self.pin)
        for name, value in locked.items():
            self._set_pin(self.pin_q0, self._pin_joint(name), value)
        self.pin_v = np.array([self.pin.joints[j].idx_v for j in self.pin_joints])
        self.pinocchio_unable = None if self.urdf else _geom_inertia_body(self.path, self.mj, names)
        """Why Pinocchio cannot read this file's inertias (a body that moves with the arm and takes them
        from its geoms), or None."""
        extra = np.array(arm.viscous_friction) if self.urdf else np.zeros(self.n)
        self._viscous = extra  # the table's f_v added to MuJoCo's torque (its damping is off)
        self._armature = np.array(arm.armature) if self.urdf else np.zeros(self.n)
        damping = np.asarray(self.pin.damping, dtype=float)[self.pin_v]
        drive_armature, drive_damping = self._drives(names)
        self._pin_viscous = np.array(arm.viscous_friction) if self.urdf else damping + drive_damping
        self._pin_armature = self._armature + drive_armature

    def _drives(self, names: list[str]) -> tuple[np.ndarray, np.ndarray]:
        """What MuJoCo 4 actuators add to their joints (gear^2 times their own armature and damping), as
        MuJoCo reads the file: Pinocchio's MJCF parser knows joints only, so it is added to its side."""
        armature, damping = np.zeros(self.n), np.zeros(self.n)
        if self.urdf or not hasattr(self.mj, "actuator_armature"):
            return armature, damping
        joint_of = {self._mj_joint(name, "dofadr"): k for k, name in enumerate(names)}
        for a in range(self.mj.nu):
            if int(self.mj.actuator_trntype[a]) not in _ON_JOINT:
                continue
            k = joint_of.get(int(self.mj.jnt_dofadr[self.mj.actuator_trnid[a, 0]]))
            if k is not None:
                g2 = float(self.mj.actuator_gear[a, 0]) ** 2
                armature[k] += g2 * float(self.mj.actuator_armature[a])
                damping[k] += g2 * float(np.ravel(self.mj.actuator_damping[a])[0])
        return armature, damping

    def _mj_joint(self, name: str, what: str) -> int:
        j = mujoco.mj_name2id(self.mj, mujoco.mjtObj.mjOBJ_JOINT, name)
        if j < 0:
            raise ModelFileError(f"MuJoCo reading {self.path} has no joint {name!r}")
        return int(getattr(self.mj, f"jnt_{what}")[j])

    def _pin_joint(self, name: str) -> int:
        if not self.pin.existJointName(name):
            raise ModelFileError(f"Pinocchio reading {self.path} has no joint {name!r}")
        return int(self.pin.getJointId(name))

    def _set_pin(self, q: np.ndarray, joint: int, value: float) -> None:
        jm = self.pin.joints[joint]
        if jm.nq == 2:  # a continuous joint: (cos, sin)
            q[jm.idx_q : jm.idx_q + 2] = (math.cos(value), math.sin(value))
        else:
            q[jm.idx_q] = value

    def _pin_state(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> tuple[np.ndarray, ...]:
        qp = self.pin_q0.copy()
        for j, value in zip(self.pin_joints, q, strict=True):
            self._set_pin(qp, j, float(value))
        v, a = np.zeros(self.pin.nv), np.zeros(self.pin.nv)
        v[self.pin_v], a[self.pin_v] = qd, qdd
        return qp, v, a

    def inverse_dynamics_mujoco(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """The arm's rows of ``mj_inverse`` on the file (rigid body, armature, damping) [N m]."""
        self.md.qpos[:] = self.mj_qpos0
        self.md.qpos[self.mj_q] = q
        self.md.qvel[:], self.md.qacc[:] = 0.0, 0.0
        self.md.qvel[self.mj_dof], self.md.qacc[self.mj_dof] = qd, qdd
        mujoco.mj_inverse(self.mj, self.md)
        return self.md.qfrc_inverse[self.mj_dof] + self._viscous * qd + self._armature * qdd

    def mass_matrix_mujoco(self, q: np.ndarray) -> np.ndarray:
        self.md.qpos[:] = self.mj_qpos0
        self.md.qpos[self.mj_q] = q
        self.md.qvel[:] = 0.0
        mujoco.mj_forward(self.mj, self.md)
        full = np.zeros((self.mj.nv, self.mj.nv))
        mujoco.mj_fullM(self.mj, self.md, full)
        return full[np.ix_(self.mj_dof, self.mj_dof)] + np.diag(self._armature)

    def inverse_dynamics_pinocchio(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """The arm's rows of ``pinocchio.rnea`` on the file, with the damping Pinocchio read (``model.damping``;
        rnea leaves it out) and, for a URDF, the table's friction and armature [N m]."""
        tau = pin.rnea(self.pin, self.pd, *self._pin_state(q, qd, qdd))[self.pin_v]
        return tau + self._pin_viscous * qd + self._pin_armature * qdd

    def mass_matrix_pinocchio(self, q: np.ndarray) -> np.ndarray:
        qp, _, _ = self._pin_state(q, np.zeros(self.n), np.zeros(self.n))
        m = np.array(pin.crba(self.pin, self.pd, qp))
        m = np.triu(m) + np.triu(m, 1).T  # crba fills the upper triangle only
        return m[np.ix_(self.pin_v, self.pin_v)] + np.diag(self._pin_armature)


def _geom_inertia_body(path: Path, model: mujoco.MjModel, chain: list[str]) -> str | None:
    """The first body with mass that moves with the arm and has no ``<inertial>`` (MuJoCo gives it its
    geoms' inertia), or None."""
    spec = mujoco.MjSpec.from_file(str(path))
    moving = set()
    for b in range(1, model.nbody):
        parent = int(model.body_parentid[b])
        own = model.body_jntnum[b] > 0 and mujoco.mj_id2name(
            model, mujoco.mjtObj.mjOBJ_JOINT, int(model.body_jntadr[b])
        )
        if own in chain or parent in moving:
            moving.add(b)
    for b in sorted(moving):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)
        if name and not spec.body(name).explicitinertial and model.body_mass[b] > 0.0:
            return f"body {name!r} takes its inertia from its geoms, which Pinocchio's MJCF parser does not compute"
    return None


def friction_gap(arm: SerialArm, states: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> np.ndarray:
    """Per joint, the largest ``|F_mj - f_c tanh(qd / w)|`` [N m] over ``states``: ``F_mj`` is the friction
    loss force MuJoCo's simulated model (the file as the testbed edits it, limits and contacts off) applies at
    (q, qd) under the torque the model without its Coulomb term gives for qdd. Zeros for an arm without
    friction loss or not simulated from its file."""
    if arm.model_file is None or arm.model_file.kind != "mjcf" or not any(arm.coulomb_friction):
        return np.zeros(arm.n)
    model = simulation_model(arm)
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
    data = mujoco.MjData(model)
    rigid = AnalyticModel(arm, coulomb=False)
    fc = np.array(arm.coulomb_friction)
    worst = np.zeros(arm.n)
    for q, qd, qdd in states:
        data.qpos[:], data.qvel[:] = q, qd
        data.qfrc_applied[:] = rigid.inverse_dynamics(q, qd, qdd)
        data.ctrl[:] = 0.0
        mujoco.mj_forward(model, data)
        opposing = -np.asarray(data.qfrc_constraint, dtype=float)  # friction loss opposes the motion
        worst = np.maximum(worst, np.abs(opposing - fc * np.tanh(np.asarray(qd) / COULOMB_WIDTH_RAD_S)))
    return worst


@dataclass(frozen=True)
class FileAgreement:
    """Largest absolute differences between the model (without its Coulomb term) and the references reading
    the arm's own file, over random states, and the friction gap per joint."""

    inverse_dynamics_mujoco: float  # [N m]
    inverse_dynamics_pinocchio: float  # [N m]
    mass_matrix_mujoco: float  # [kg m^2]
    mass_matrix_pinocchio: float  # [kg m^2]
    friction_gap: tuple[float, ...]  # per joint [N m], reported, not checked
    kind: str = "mjcf"
    pinocchio_unable: str | None = None  # why Pinocchio is no reference for this file (its rows then nan)

    def rows(self) -> list[tuple[str, float, str]]:
        reader = "buildModelFromUrdf" if self.kind == "urdf" else "buildModelFromMJCF"
        return [
            ("inverse dynamics vs mj_inverse on the file", self.inverse_dynamics_mujoco, "N m"),
            (f"inverse dynamics vs pinocchio.rnea ({reader})", self.inverse_dynamics_pinocchio, "N m"),
            ("M(q) vs mj_fullM on the file", self.mass_matrix_mujoco, "kg m^2"),
            (f"M(q) vs pinocchio.crba ({reader})", self.mass_matrix_pinocchio, "kg m^2"),
        ]

    @property
    def worst(self) -> float:
        """The largest difference, of the references that can read the file."""
        return max(value for _, value, _ in self.rows() if not math.isnan(value))


def file_agreement(arm: SerialArm, states: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> FileAgreement:
    """Compare the model with :class:`FileReference` at ``states``, and measure :func:`friction_gap`."""
    ref = FileReference(arm)
    rigid = AnalyticModel(arm, coulomb=False)
    err = dict.fromkeys(("id_mj", "id_pin", "m_mj", "m_pin"), 0.0)
    for q, qd, qdd in states:
        tau, m = rigid.inverse_dynamics(q, qd, qdd), rigid.mass_matrix(q)
        err["id_mj"] = max(err["id_mj"], float(np.abs(tau - ref.inverse_dynamics_mujoco(q, qd, qdd)).max()))
        err["id_pin"] = max(err["id_pin"], float(np.abs(tau - ref.inverse_dynamics_pinocchio(q, qd, qdd)).max()))
        err["m_mj"] = max(err["m_mj"], float(np.abs(m - ref.mass_matrix_mujoco(q)).max()))
        err["m_pin"] = max(err["m_pin"], float(np.abs(m - ref.mass_matrix_pinocchio(q)).max()))
    if ref.pinocchio_unable is not None:
        err["id_pin"] = err["m_pin"] = math.nan
    gap = friction_gap(arm, states)
    return FileAgreement(
        err["id_mj"],
        err["id_pin"],
        err["m_mj"],
        err["m_pin"],
        tuple(float(v) for v in gap),
        arm.model_file.kind,
        ref.pinocchio_unable,
    )
