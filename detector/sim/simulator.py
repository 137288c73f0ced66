"""The MuJoCo side: loading the arm's model and applying end-effector forces.

Nothing in the detector library imports this module: the detectors see only sensor readings.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from detector.exceptions import ModelFileError, PhysicsError
from detector.model.spatial import cross
from detector.robot.arm import N_JOINTS, ArmParams, LinkInertia
from detector.robot.mjcf import to_mjcf

__all__ = ["load_model", "ee_force_to_xfrc", "Simulator", "physics_error"]

_REQUIRED = (
    [(mujoco.mjtObj.mjOBJ_JOINT, f"joint{i + 1}") for i in range(N_JOINTS)]
    + [(mujoco.mjtObj.mjOBJ_BODY, f"link{i + 1}") for i in range(N_JOINTS)]
    + [(mujoco.mjtObj.mjOBJ_ACTUATOR, f"motor{i + 1}") for i in range(N_JOINTS)]
    + [(mujoco.mjtObj.mjOBJ_SITE, "ee")]
    + [(mujoco.mjtObj.mjOBJ_SENSOR, f"joint{i + 1}_{kind}") for kind in ("pos", "vel") for i in range(N_JOINTS)]
    + [(mujoco.mjtObj.mjOBJ_SENSOR, f"motor{i + 1}_torque") for i in range(N_JOINTS)]
)


def load_model(source: ArmParams | str | Path | None = None) -> mujoco.MjModel:
    """Compile the arm's MJCF.

    Args:
        source: an :class:`ArmParams` (compiled through :func:`detector.to_mjcf`), the path of an MJCF
            file, or None for the paper's arm.

    Raises:
        ModelFileError: the file cannot be read or compiled, or lacks one of the named elements the
            testbed relies on (``joint1..3`` hinges, ``link1..3``, ``motor1..3``, the ``ee`` site and the
            joint position, velocity and torque sensors), or its sensors are not in the expected order.
    """
    if source is None or isinstance(source, ArmParams):
        label = "to_mjcf(ArmParams(...))"
        try:
            model = mujoco.MjModel.from_xml_string(to_mjcf(source))
        except ValueError as exc:  # pragma: no cover - to_mjcf output always compiles for valid params
            raise ModelFileError(f"generated MJCF does not compile: {exc}") from exc
    else:
        label = str(source)
        if not Path(source).is_file():
            raise ModelFileError(f"model file {label!r} does not exist")
        try:
            model = mujoco.MjModel.from_xml_path(label)
        except ValueError as exc:
            raise ModelFileError(f"model file {label!r} does not compile: {exc}") from exc
    for obj, name in _REQUIRED:
        if mujoco.mj_name2id(model, obj, name) < 0:
            raise ModelFileError(f"model {label!r} has no {obj.name.removeprefix('mjOBJ_').lower()} named {name!r}")
    if model.nq != N_JOINTS or model.nv != N_JOINTS or model.nu != N_JOINTS:
        raise ModelFileError(
            f"model {label!r} must have {N_JOINTS} joints and actuators, has nq={model.nq} nu={model.nu}"
        )
    if not np.all(model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE):
        raise ModelFileError(f"model {label!r}: every joint must be a hinge")
    # The step loop reads sensordata as [q (3), qd (3), tau (3)]: enforce that layout.
    for k in range(3 * N_JOINTS):
        if model.sensor_adr[k] != k or model.sensor_dim[k] != 1:
            raise ModelFileError(f"model {label!r}: sensor {k} is not the scalar at sensordata[{k}]")
    expected = [f"joint{i + 1}_pos" for i in range(N_JOINTS)] + [f"joint{i + 1}_vel" for i in range(N_JOINTS)]
    expected += [f"motor{i + 1}_torque" for i in range(N_JOINTS)]
    for k, name in enumerate(expected):
        if mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SENSOR, k) != name:
            raise ModelFileError(f"model {label!r}: sensor {k} must be {name!r}")
    return model


_WARNING_TEXT = {
    "mjWARN_INERTIA": "an inertia matrix too close to singular",
    "mjWARN_CONTACTFULL": "too many contacts",
    "mjWARN_CNSTRFULL": "too many constraints",
    "mjWARN_VGEOMFULL": "too many visual geoms",
    "mjWARN_BADQPOS": "NaN, Inf or huge value in qpos at DOF {info} (joint {joint})",
    "mjWARN_BADQVEL": "NaN, Inf or huge value in qvel at DOF {info} (joint {joint})",
    "mjWARN_BADQACC": (
        "NaN, Inf or huge value in qacc at DOF {info} (joint {joint}): the simulation is unstable, MuJoCo reset it"
    ),
    "mjWARN_BADCTRL": "NaN, Inf or huge value in ctrl at actuator {info} (joint {joint}): MuJoCo zeroed every control",
}


def physics_error(
    step: int, time_s: float, warning: int, info: int = 0, force_world: np.ndarray | None = None
) -> PhysicsError:
    """The one-line error of a step at which the physics broke.

    Args:
        step: the physics step (0-based) that broke.
        time_s: its start time [s].
        warning: the index of the MuJoCo warning (``mjtWarning``), or -1 for a non-finite state without one.
        info: MuJoCo's ``lastinfo`` of the warning (the DOF or actuator).
        force_world: the push acting during that step [N], if any, to name it.
    """
    if warning < 0:
        what = "the joint state became NaN or infinite"
    else:
        try:
            name = mujoco.mjtWarning(warning).name
        except ValueError:  # pragma: no cover - a newer MuJoCo with more warnings
            name = f"warning {warning}"
        what = f"MuJoCo warned {name.removeprefix('mjWARN_')} ("
        what += _WARNING_TEXT.get(name, "see MuJoCo's message above").format(info=info, joint=info + 1) + ")"
    push = ""
    if force_world is not None and np.any(force_world):
        push = f" while a push of {float(np.linalg.norm(force_world)):.3g} N acts"
    return PhysicsError(
        f"the physics broke at step {step} (t = {time_s:.3f} s){push}: {what}; what follows is no result, so the "
        "episode is stopped"
    )


def ee_force_to_xfrc(force_world: np.ndarray, ee_position_world: np.ndarray, com_world: np.ndarray) -> np.ndarray:
    """The ``xfrc_applied`` row that acts like the force F at the end-effector.

    MuJoCo applies ``xfrc_applied`` at the body's centre of mass (``xipos``), so a force at the
    end-effector carries the moment ``(p_ee - p_com) x F`` about it. The generalized force is then
    ``J(q)^T F`` (eq. 2.4).

    Args:
        force_world: F [N], world coordinates.
        ee_position_world: p_ee [m], world.
        com_world: centre of mass of the body the end-effector is on (link 3) [m], world.

    Returns:
        ``[F; (p_ee - p_com) x F]``, the 6-vector to write into ``data.xfrc_applied[body]``.
    """
    force = np.asarray(force_world, dtype=float)
    return np.concatenate(
        [force, cross(np.asarray(ee_position_world, dtype=float) - np.asarray(com_world, dtype=float), force)]
    )


class Simulator:
    """Owns the MuJoCo ``MjModel``/``MjData`` of the simulated arm and steps it at 1 kHz.

    One physics step is split around the control, because after a plain ``mj_step`` the position and
    velocity sensors still describe the state *before* the integration:

    1. :meth:`begin_step` calls ``mj_step1`` (position and velocity stages, their sensors): ``q_sensor``
       and ``qd_sensor`` now hold the state at the current time, fresh.
    2. :meth:`apply` writes ``ctrl`` and the end-effector push into ``xfrc_applied`` (through
       :func:`ee_force_to_xfrc`, using ``site_xpos`` and ``xipos`` from step 1), and returns the true
       external torque ``J^T F`` from ``mj_jacSite`` as ground truth.
    3. :meth:`end_step` calls ``mj_step2`` (actuation, acceleration with the applied force, the
       ``actuatorfrc`` sensor, integration): ``tau_sensor`` holds the torque applied during the step.

    Args:
        source: the simulated arm, as for :func:`load_model`.
    """

    def __init__(self, source: ArmParams | str | Path | None = None) -> None:
        self.model = load_model(source)
        self.data = mujoco.MjData(self.model)
        self.dt_s = float(self.model.opt.timestep)
        self._ee = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, "ee")
        self._body = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, f"link{N_JOINTS}")
        n = N_JOINTS
        # Views, not copies: they follow the data as MuJoCo writes it.
        self.q_sensor = self.data.sensordata[0:n]
        self.qd_sensor = self.data.sensordata[n : 2 * n]
        self.tau_sensor = self.data.sensordata[2 * n : 3 * n]
        self._jacp = np.zeros((3, n))
        # A view of MuJoCo's warning counters (mjData.warning[i].number), zeroed by every reset.
        self.warning_counts = self.data.warning.number

    def reset(self, q0: np.ndarray) -> None:
        """At rest at ``q0`` [rad], time 0, no force (``mj_resetData`` then ``mj_forward``)."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = q0
        mujoco.mj_forward(self.model, self.data)

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    def begin_step(self) -> None:
        mujoco.mj_step1(self.model, self.data)

    def apply(self, tau: np.ndarray, force_world: np.ndarray) -> np.ndarray:
        """Command ``tau`` [N m] and push with ``force_world`` [N] at the ee; return the true J^T F [N m]."""
        self.data.ctrl[:] = tau
        if np.any(force_world):
            self.data.xfrc_applied[self._body] = ee_force_to_xfrc(
                force_world, self.data.site_xpos[self._ee], self.data.xipos[self._body]
            )
            mujoco.mj_jacSite(self.model, self.data, self._jacp, None, self._ee)
            return self._jacp.T @ force_world
        self.data.xfrc_applied[self._body] = 0.0
        return np.zeros(N_JOINTS)

    def end_step(self) -> None:
        mujoco.mj_step2(self.model, self.data)

    def ee_position_world(self) -> np.ndarray:
        """End-effector position [m] at the start of the current step (after :meth:`begin_step`)."""
        return self.data.site_xpos[self._ee].copy()

    def set_link_inertia(self, link: int, inertia: LinkInertia) -> None:
        """Give body ``link{link}`` new inertial parameters (a payload), keeping the simulation's state.

        Writes ``body_mass``, ``body_ipos`` and the principal moments and axes (``body_inertia``,
        ``body_iquat``) of the inertia about the centre of mass, then calls ``mj_setConst`` so that MuJoCo's
        derived constants follow; ``mj_setConst`` also resets ``qpos`` to ``qpos0``, so the state is saved
        and restored around it.
        """
        body = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, f"link{link}")
        moments, axes = np.linalg.eigh(np.asarray(inertia.inertia_com))
        if np.linalg.det(axes) < 0.0:
            axes[:, 0] = -axes[:, 0]  # a rotation, not a reflection
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, axes.flatten())
        self.model.body_mass[body] = inertia.mass
        self.model.body_ipos[body] = inertia.com
        self.model.body_inertia[body] = moments
        self.model.body_iquat[body] = quat
        saved = {name: getattr(self.data, name).copy() for name in ("qpos", "qvel", "act", "qacc_warmstart")}
        time_s = self.data.time
        mujoco.mj_setConst(self.model, self.data)
        for name, value in saved.items():
            getattr(self.data, name)[:] = value
        self.data.time = time_s

    def set_viscous_friction(self, values: tuple[float, float, float]) -> None:
        """Joint damping ``f_v`` [N m s/rad] from now on (``dof_damping``)."""
        self.model.dof_damping[:] = values

    def set_coulomb_friction(self, values: tuple[float, float, float]) -> None:
        """Coulomb friction [N m] of each joint (``dof_frictionloss``), which no detector's model has."""
        self.model.dof_frictionloss[:] = values

    def check_physics(self, step: int, force_world: np.ndarray | None = None) -> None:
        """Raise :class:`PhysicsError` if MuJoCo warned since the reset or the state is not finite."""
        counts = self.warning_counts
        if counts.any():
            w = int(np.flatnonzero(counts)[0])
            info = int(self.data.warning[w].lastinfo)
            raise physics_error(step, step * self.dt_s, w, info, force_world)
        if not (np.isfinite(self.data.qpos).all() and np.isfinite(self.data.qvel).all()):
            raise physics_error(step, step * self.dt_s, -1, 0, force_world)

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings raised so far, by name (empty when none)."""
        return {mujoco.mjtWarning(i).name: int(w.number) for i, w in enumerate(self.data.warning) if int(w.number) > 0}
