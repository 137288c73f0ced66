"""The arm description: DH table, link cylinders, friction, and the inertial parameters they imply.

One source of truth: :func:`detector.to_mjcf` (the simulated arm) and :class:`detector.AnalyticModel`
(the detector's and controller's model) are both computed from an :class:`ArmParams`; a test holds the
checked-in ``models/arm3r.xml`` to ``to_mjcf(ArmParams())``.

Frames. The DH convention is the standard one (paper Table 1):
``T_{i-1,i} = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`` with ``theta_i = q_i``. The *body frame* of link
``i`` (the MuJoCo body and the Pinocchio joint frame) is DH frame ``i-1`` rotated by ``q_i`` about its z
axis, so that every hinge turns about its body's own z axis at the body origin. In that frame link ``i``
runs from the origin towards ``(a_i, 0, d_i)``, the position of DH frame ``i``; link 1 of the paper's arm
is therefore vertical (along z) and links 2 and 3 lie along their body x axes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from detector._validate import fail, non_negative, show, vector
from detector.exceptions import InvalidParameterError

__all__ = ["N_JOINTS", "ArmParams", "LinkInertia", "link_inertias"]

N_JOINTS = 3
"""The testbed's arm has three revolute joints (a spatial 3R elbow manipulator, paper section 4.1)."""

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class ArmParams:
    """Geometry and dynamics of the 3R elbow arm; the defaults are the paper's.

    Attributes:
        dh_alpha: DH link twists alpha_i [rad] (paper Table 1: pi/2, 0, 0).
        dh_a: DH link lengths a_i [m] (Table 1: 0, 0.5, 0.4).
        dh_d: DH link offsets d_i [m] (Table 1: 0.5, 0, 0).
        masses: link masses m_i [kg] (Table 2: 15, 10, 5).
        radii: radii of the solid link cylinders [m] (Table 2: 0.2, 0.1, 0.1).
        lengths: lengths of the link cylinders [m] (section 4.1: 0.5, 0.5, 0.4, i.e. d_1, a_2, a_3).
            Each cylinder starts on its joint axis and runs towards the next DH frame; its centre of mass
            is at mid-length (section 4.1).
        viscous_friction: viscous joint friction f_v [N m s/rad], tau_f = f_v * qd (eq. 2.2; section 5: 2).
        gravity: magnitude of gravity [m/s^2], acting along world -z.
        q_home: the initial joint configuration [rad] (section 4.5: pi/2, 0, pi/2), the MJCF ``home`` key.
        mass_scale: per-link factor on the mass (1 = as the cylinder says). Models *error* in a detector's
            nominal parameters; the simulated arm keeps 1.
        com_scale: per-link factor on the centre-of-mass offset from the body origin.
        inertia_scale: per-link factor on the rotational inertia about the centre of mass.
        payload_mass: a point mass [kg] rigidly attached at the end-effector (on link 3); 0 for none.
    """

    dh_alpha: Vec3 = (math.pi / 2, 0.0, 0.0)
    dh_a: Vec3 = (0.0, 0.5, 0.4)
    dh_d: Vec3 = (0.5, 0.0, 0.0)
    masses: Vec3 = (15.0, 10.0, 5.0)
    radii: Vec3 = (0.2, 0.1, 0.1)
    lengths: Vec3 = (0.5, 0.5, 0.4)
    viscous_friction: Vec3 = (2.0, 2.0, 2.0)
    gravity: float = 9.81
    q_home: Vec3 = (math.pi / 2, 0.0, math.pi / 2)
    mass_scale: Vec3 = (1.0, 1.0, 1.0)
    com_scale: Vec3 = (1.0, 1.0, 1.0)
    inertia_scale: Vec3 = (1.0, 1.0, 1.0)
    payload_mass: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("gravity", "payload_mass"):
                object.__setattr__(self, f.name, non_negative("ArmParams", f.name, value))
            else:
                object.__setattr__(self, f.name, vector("ArmParams", f.name, value, N_JOINTS))
        for name in ("masses", "radii", "lengths", "mass_scale", "inertia_scale"):
            for i, v in enumerate(getattr(self, name)):
                if v <= 0.0:
                    raise fail("ArmParams", f"{name}[{i}]", f"must be > 0, got {show(v)}")
        for i, v in enumerate(self.com_scale):
            if v < 0.0:
                raise fail("ArmParams", f"com_scale[{i}]", f"must be >= 0, got {show(v)}")
        for i, v in enumerate(self.viscous_friction):
            if v < 0.0:
                raise fail("ArmParams", f"viscous_friction[{i}]", f"must be >= 0, got {show(v)}")
        for i in range(N_JOINTS):
            if self.dh_a[i] == 0.0 and self.dh_d[i] == 0.0:
                raise InvalidParameterError(
                    f"ArmParams.dh_a[{i}] and dh_d[{i}] are both 0: link {i + 1} has no direction to lie along"
                )

    def link_axis(self, i: int) -> np.ndarray:
        """Unit vector along link ``i`` (0-based) in its body frame: ``(a_i, 0, d_i) / |.|``."""
        offset = np.array([self.dh_a[i], 0.0, self.dh_d[i]])
        return offset / np.linalg.norm(offset)

    def ee_offset(self) -> np.ndarray:
        """Position of the end-effector (DH frame 3 origin) in the body frame of link 3 [m]."""
        return np.array([self.dh_a[2], 0.0, self.dh_d[2]])


@dataclass(frozen=True)
class LinkInertia:
    """Inertial parameters of one link, in its body frame.

    Attributes:
        mass: m [kg].
        com: centre of mass c [m], body frame.
        inertia_com: rotational inertia about the centre of mass [kg m^2], body axes, row-major 3x3.
    """

    mass: float
    com: Vec3
    inertia_com: tuple[Vec3, Vec3, Vec3]

    def inertia_origin(self) -> np.ndarray:
        """Rotational inertia about the body origin: I_O = I_c + m (|c|^2 1 - c c^T) (parallel axes)."""
        c = np.asarray(self.com)
        return np.asarray(self.inertia_com) + self.mass * (c @ c * np.eye(3) - np.outer(c, c))

    def standard_parameters(self) -> np.ndarray:
        """The 10 standard (barycentric-free) parameters, in Pinocchio's order.

        ``[m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]`` with I about the body origin,
        the same vector as ``pinocchio.Inertia.toDynamicParameters()``.
        """
        c = np.asarray(self.com)
        i_o = self.inertia_origin()
        return np.array([self.mass, *(self.mass * c), i_o[0, 0], i_o[0, 1], i_o[1, 1], i_o[0, 2], i_o[1, 2], i_o[2, 2]])


def _cylinder(mass: float, radius: float, length: float, axis: np.ndarray) -> np.ndarray:
    """Inertia about the centre of a uniform solid cylinder: m r^2/2 along its axis, m(3r^2+L^2)/12 across."""
    along = mass * radius**2 / 2.0
    across = mass * (3.0 * radius**2 + length**2) / 12.0
    u = np.outer(axis, axis)
    return along * u + across * (np.eye(3) - u)


def link_inertias(params: ArmParams) -> tuple[LinkInertia, LinkInertia, LinkInertia]:
    """Inertial parameters of the three links implied by ``params``.

    Each link is a uniform solid cylinder from its joint axis along :meth:`ArmParams.link_axis`, centre of
    mass at mid-length (paper section 4.1), then scaled by the per-link error factors. A payload is a point
    mass at the end-effector, merged into link 3 (centre of mass and parallel-axis inertia).
    """
    links = []
    for i in range(N_JOINTS):
        axis = params.link_axis(i)
        mass = params.masses[i] * params.mass_scale[i]
        com = axis * params.lengths[i] / 2.0 * params.com_scale[i]
        inertia = _cylinder(params.masses[i], params.radii[i], params.lengths[i], axis) * params.inertia_scale[i]
        if i == N_JOINTS - 1 and params.payload_mass > 0.0:
            p = params.ee_offset()
            m_p = params.payload_mass
            total = mass + m_p
            new_com = (mass * com + m_p * p) / total
            # Parallel axes: both bodies' inertia moved to the merged centre of mass.
            dc, dp = com - new_com, p - new_com
            inertia = (
                inertia
                + mass * (dc @ dc * np.eye(3) - np.outer(dc, dc))
                + m_p * (dp @ dp * np.eye(3) - np.outer(dp, dp))
            )
            mass, com = total, new_com
        links.append(
            LinkInertia(
                mass=float(mass),
                com=tuple(float(v) for v in com),  # type: ignore[arg-type]
                inertia_com=tuple(tuple(float(v) for v in row) for row in inertia),  # type: ignore[arg-type]
            )
        )
    return links[0], links[1], links[2]
