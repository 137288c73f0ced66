"""The MuJoCo side: loading the arm's model and applying end-effector forces.

Nothing in the detector library imports this module: the detectors see only sensor readings.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from detector.arm import N_JOINTS, ArmParams
from detector.exceptions import ModelFileError
from detector.mjcf import to_mjcf

__all__ = ["load_model", "ee_force_to_xfrc"]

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
    return np.concatenate([force, np.cross(np.asarray(ee_position_world) - np.asarray(com_world), force)])
