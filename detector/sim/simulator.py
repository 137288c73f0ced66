"""The MuJoCo side: loading the arm's model and applying forces at its contact points, for any n joints.

Nothing in the detector library imports this module: the detectors see only sensor readings.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from detector._validate import vector
from detector.exceptions import InvalidParameterError, ModelFileError, PhysicsError
from detector.robot.arm import ArmParams, as_serial_arm
from detector.robot.description import EE, LinkInertia, SerialArm
from detector.robot.mjcf import to_mjcf
from detector.robot.mjcf_file import SITE_PREFIX, simulation_model, site_name

__all__ = ["load_model", "Simulator", "physics_error", "expected_sensors"]


def expected_sensors(n: int, file: bool = False) -> list[str]:
    """The sensor names, in ``sensordata`` order, of an n-joint arm: ``[q (n), qd (n), tau (n)]`` (of the
    generated MJCF, or of a user's file as :mod:`detector.robot.mjcf_file` edits it)."""
    if file:
        return [f"{SITE_PREFIX}{channel}{i + 1}" for channel in ("q", "qd", "tau") for i in range(n)]
    return (
        [f"joint{i + 1}_pos" for i in range(n)]
        + [f"joint{i + 1}_vel" for i in range(n)]
        + [f"motor{i + 1}_torque" for i in range(n)]
    )


def _required(n: int) -> list[tuple[mujoco.mjtObj, str]]:
    return (
        [(mujoco.mjtObj.mjOBJ_JOINT, f"joint{i + 1}") for i in range(n)]
        + [(mujoco.mjtObj.mjOBJ_BODY, f"link{i + 1}") for i in range(n)]
        + [(mujoco.mjtObj.mjOBJ_ACTUATOR, f"motor{i + 1}") for i in range(n)]
        + [(mujoco.mjtObj.mjOBJ_SITE, EE)]
        + [(mujoco.mjtObj.mjOBJ_SENSOR, name) for name in expected_sensors(n)]
    )


def load_model(source: ArmParams | SerialArm | str | Path | None = None) -> mujoco.MjModel:
    """Compile the arm's MJCF; the number of joints n is the model's.

    Args:
        source: an :class:`ArmParams` or a :class:`SerialArm` (compiled through :func:`detector.to_mjcf`, or,
            for an arm read from an MJCF file, that file as :func:`detector.robot.mjcf_file.simulation_model`
            edits it), the path of an MJCF file in the generated layout, or None for the paper's arm.

    Raises:
        ModelFileError: the file cannot be read or compiled, or is not an arm of n hinges with one motor
            each (``nq == nv == nu == n``), or lacks one of the named elements the testbed relies on
            (``joint1..n``, ``link1..n``, ``motor1..n``, the ``ee`` site and the joint position, velocity and
            torque sensors), or its sensors are not in the layout ``[q (n), qd (n), tau (n)]``.
    """
    if isinstance(source, SerialArm) and source.simulates_file:
        return simulation_model(source)  # its layout is the editor's own (mjcf_file)
    if source is None or isinstance(source, ArmParams | SerialArm):
        label = f"to_mjcf({type(source).__name__ if source is not None else 'ArmParams'}(...))"
        try:
            model = mujoco.MjModel.from_xml_string(to_mjcf(source))
        except ValueError as exc:  # pragma: no cover - to_mjcf output always compiles for valid arms
            raise ModelFileError(f"generated MJCF does not compile: {exc}") from exc
    else:
        label = str(source)
        if not Path(source).is_file():
            raise ModelFileError(f"model file {label!r} does not exist")
        try:
            model = mujoco.MjModel.from_xml_path(label)
        except ValueError as exc:
            raise ModelFileError(f"model file {label!r} does not compile: {exc}") from exc
    n = model.nu
    if n < 1 or model.nq != n or model.nv != n:
        raise ModelFileError(
            f"model {label!r} must have one motor per joint and one hinge per joint, has nq={model.nq} "
            f"nv={model.nv} nu={model.nu}"
        )
    if not np.all(model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE):
        raise ModelFileError(f"model {label!r}: every joint must be a hinge")
    for obj, name in _required(n):
        if mujoco.mj_name2id(model, obj, name) < 0:
            raise ModelFileError(f"model {label!r} has no {obj.name.removeprefix('mjOBJ_').lower()} named {name!r}")
    # The step loop reads sensordata as [q (n), qd (n), tau (n)]: enforce that layout.
    for k, name in enumerate(expected_sensors(n)):
        if model.nsensor <= k or model.sensor_adr[k] != k or model.sensor_dim[k] != 1:
            raise ModelFileError(f"model {label!r}: sensor {k} is not the scalar at sensordata[{k}]")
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


def _per_joint(name: str, values: object, n: int) -> tuple[float, ...]:
    """n numbers from n, or from one number (or a 1-tuple, as :class:`ArmChanges` keeps one) for all."""
    if isinstance(values, tuple | list | np.ndarray) and len(values) == 1:
        values = values[0]
    return vector("Simulator", name, values, n=n, broadcast=True)


class Simulator:
    """Owns the MuJoCo ``MjModel``/``MjData`` of the simulated arm (n joints), stepped at 1 kHz.

    The step itself is :func:`detector.episode.loop.run_chunk` (``mj_step1``, the sensors and the control,
    the pushes into ``xfrc_applied``, ``mj_step2``: the position and velocity sensors of ``mj_step1``
    describe the state at the start of the step, the ``actuatorfrc`` sensor of ``mj_step2`` the torque
    applied during it). This class builds the model, resets it, and changes it between chunks: a payload
    (:meth:`set_link_inertia`), the friction (:meth:`set_viscous_friction`, :meth:`set_coulomb_friction`).

    Args:
        source: the simulated arm, as for :func:`load_model`.

    Attributes:
        n: the number of joints (from the model).
        q_sensor, qd_sensor, tau_sensor: views of the n joint positions [rad], velocities [rad/s] and
            applied torques [N m] in ``sensordata``.
    """

    def __init__(self, source: ArmParams | SerialArm | str | Path | None = None) -> None:
        self.model = load_model(source)
        self.data = mujoco.MjData(self.model)
        self.dt_s = float(self.model.opt.timestep)
        self.n = n = int(self.model.nu)
        self.from_file = isinstance(source, SerialArm) and source.simulates_file
        self.site_id(EE)  # the end-effector must be there
        # The inertia each body was given: the description's links, exactly as written into the generated
        # MJCF (MuJoCo keeps them in principal axes, to round-off); a file's bodies as MuJoCo compiled them.
        self._given: dict[int, LinkInertia] = {}
        if source is None or (isinstance(source, ArmParams | SerialArm) and not self.from_file):
            links = as_serial_arm(source).links
            self._given = {self.body_id(i + 1): link for i, link in enumerate(links)}
        # Views, not copies: they follow the data as MuJoCo writes it.
        self.q_sensor = self.data.sensordata[0:n]
        self.qd_sensor = self.data.sensordata[n : 2 * n]
        self.tau_sensor = self.data.sensordata[2 * n : 3 * n]
        # A view of MuJoCo's warning counters (mjData.warning[i].number), zeroed by every reset.
        self.warning_counts = self.data.warning.number
        sensor = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SENSOR, f"{SITE_PREFIX}contacts")
        self.contact_sensor = int(self.model.sensor_adr[sensor]) if sensor >= 0 else -1
        """Where in ``sensordata`` the number of contacts is (-1: contacts are off, the generated MJCF)."""

    def body_id(self, link: int) -> int:
        """MuJoCo's id of the body that joint ``link`` turns (``link`` 1-based, 1..n; ``link{link}`` of the
        generated MJCF)."""
        if isinstance(link, bool) or not isinstance(link, int | np.integer) or not 1 <= link <= self.n:
            raise InvalidParameterError(f"link {link!r} is not one of the arm's links 1..{self.n}")
        return int(self.model.jnt_bodyid[int(link) - 1])

    def site_id(self, point: str) -> int:
        """MuJoCo's id of the site of the contact point called ``point`` (``ee``, ``link1`` ...)."""
        name = site_name(point) if self.from_file and isinstance(point, str) else point
        site = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, name) if isinstance(point, str) else -1
        if site < 0:
            names = [mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_SITE, i) for i in range(self.model.nsite)]
            points = [
                str(s).removeprefix(SITE_PREFIX) for s in names if not self.from_file or str(s).startswith(SITE_PREFIX)
            ]
            raise InvalidParameterError(f"the simulated arm has no contact point {point!r}; it has {', '.join(points)}")
        return site

    def point_in_body(self, point: str) -> tuple[int, np.ndarray]:
        """The MuJoCo body a contact point is on and the point in that body's frame [m] (its site's)."""
        site = self.site_id(point)
        return int(self.model.site_bodyid[site]), np.asarray(self.model.site_pos[site], dtype=float).copy()

    def reset(self, q0: np.ndarray) -> None:
        """At rest at ``q0`` [rad], time 0, no force (``mj_resetData`` then ``mj_forward``)."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = q0
        mujoco.mj_forward(self.model, self.data)

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    def contact_names(self) -> str:
        """`` (body A on body B)`` of the first contact MuJoCo holds now, or nothing."""
        if not self.data.ncon:
            return ""
        c = self.data.contact[0]
        a, b = (self.model.body(int(self.model.geom_bodyid[g])).name for g in (c.geom1, c.geom2))
        return f" (body {a!r} on body {b!r})"

    def body_inertia(self, body: int) -> LinkInertia:
        """The inertial parameters of one MuJoCo body alone, in its frame (``body_mass``, ``body_ipos``,
        ``body_inertia`` in the axes ``body_iquat``)."""
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, np.asarray(self.model.body_iquat[body], dtype=float))
        rot = rot.reshape(3, 3)
        inertia = rot @ np.diag(self.model.body_inertia[body]) @ rot.T
        return LinkInertia(
            mass=float(self.model.body_mass[body]),
            com=tuple(float(v) for v in self.model.body_ipos[body]),  # type: ignore[arg-type]
            inertia_com=tuple(tuple(float(v) for v in row) for row in 0.5 * (inertia + inertia.T)),  # type: ignore[arg-type]
        )

    def add_point_mass(self, mass_kg: float, point: str) -> None:
        """Attach a point mass [kg] at a contact point (a payload at the end-effector), keeping the state:
        the point's MuJoCo body gets the inertia it was given with the mass merged in
        (:meth:`set_body_inertia`)."""
        body, position = self.point_in_body(point)
        given = self._given.get(body) or self.body_inertia(body)
        self.set_body_inertia(body, given.with_point_mass(mass_kg, position))

    def set_link_inertia(self, link: int, inertia: LinkInertia) -> None:
        """Give the body joint ``link`` (1-based) turns new inertial parameters (:meth:`set_body_inertia`)."""
        self.set_body_inertia(self.body_id(link), inertia)

    def set_body_inertia(self, body: int, inertia: LinkInertia) -> None:
        """Give a MuJoCo body new inertial parameters (in its frame), keeping the state.

        Writes ``body_mass``, ``body_ipos`` and the principal moments and axes (``body_inertia``,
        ``body_iquat``) of the inertia about the centre of mass, then calls ``mj_setConst`` so that MuJoCo's
        derived constants follow; ``mj_setConst`` also resets ``qpos`` to ``qpos0``, so the state is saved
        and restored around it.
        """
        moments, axes = np.linalg.eigh(np.asarray(inertia.inertia_com))
        if np.linalg.det(axes) < 0.0:
            axes[:, 0] = -axes[:, 0]  # a rotation, not a reflection
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, axes.flatten())
        self.model.body_mass[body] = inertia.mass
        self.model.body_ipos[body] = inertia.com
        self.model.body_inertia[body] = moments
        self.model.body_iquat[body] = quat
        self._given[body] = inertia
        saved = {name: getattr(self.data, name).copy() for name in ("qpos", "qvel", "act", "qacc_warmstart")}
        time_s = self.data.time
        mujoco.mj_setConst(self.model, self.data)
        for name, value in saved.items():
            getattr(self.data, name)[:] = value
        self.data.time = time_s

    def set_viscous_friction(self, values: tuple[float, ...] | float) -> None:
        """Joint damping ``f_v`` [N m s/rad] from now on (``dof_damping``): n values, or one for all."""
        self.model.dof_damping[:] = _per_joint("viscous_friction", values, self.n)

    def set_coulomb_friction(self, values: tuple[float, ...] | float) -> None:
        """Coulomb friction [N m] of each joint (``dof_frictionloss``), MuJoCo's dry friction.

        n values, or one for all.
        """
        self.model.dof_frictionloss[:] = _per_joint("coulomb_friction", values, self.n)

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings raised so far, by name (empty when none)."""
        return {mujoco.mjtWarning(i).name: int(w.number) for i, w in enumerate(self.data.warning) if int(w.number) > 0}
