"""The arm description: DH table, link cylinders, friction, and the inertial parameters they imply.

One source of truth: :func:`detector.to_mjcf` (the simulated arm) and :class:`detector.AnalyticModel`
(the detector's and controller's model) are both computed from an :class:`ArmParams` through its
:meth:`ArmParams.description`; a test holds the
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
from detector.robot.description import EE, ContactPoint, Cylinder, Joint, LinkInertia, SerialArm

__all__ = ["N_JOINTS", "ArmParams", "LinkInertia", "as_serial_arm", "link_inertias", "random_chain"]

N_JOINTS = 3
"""The paper's arm has three revolute joints (a spatial 3R elbow manipulator, paper section 4.1); other arms
have ``ArmParams.n`` or ``SerialArm.n``."""

_PER_JOINT = (
    "dh_alpha",
    "dh_a",
    "dh_d",
    "masses",
    "radii",
    "lengths",
    "viscous_friction",
    "q_home",
    "mass_scale",
    "com_scale",
    "inertia_scale",
)
_BROADCAST = ("mass_scale", "com_scale", "inertia_scale", "viscous_friction", "radii")


@dataclass(frozen=True)
class ArmParams:
    """A serial arm given by a DH table with solid cylinder links (any n); the defaults are the paper's 3R.

    Every per-joint field has n entries, n = ``len(dh_a)``; the error factors, the friction and the radii
    may be one number for all joints.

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
        payload_mass: a point mass [kg] rigidly attached at the end-effector (on the last link); 0 for none.
        name: the model's name.
    """

    dh_alpha: tuple[float, ...] = (math.pi / 2, 0.0, 0.0)
    dh_a: tuple[float, ...] = (0.0, 0.5, 0.4)
    dh_d: tuple[float, ...] = (0.5, 0.0, 0.0)
    masses: tuple[float, ...] = (15.0, 10.0, 5.0)
    radii: tuple[float, ...] = (0.2, 0.1, 0.1)
    lengths: tuple[float, ...] = (0.5, 0.5, 0.4)
    viscous_friction: tuple[float, ...] = (2.0, 2.0, 2.0)
    gravity: float = 9.81
    q_home: tuple[float, ...] = (math.pi / 2, 0.0, math.pi / 2)
    mass_scale: tuple[float, ...] = (1.0, 1.0, 1.0)
    com_scale: tuple[float, ...] = (1.0, 1.0, 1.0)
    inertia_scale: tuple[float, ...] = (1.0, 1.0, 1.0)
    payload_mass: float = 0.0
    name: str = "arm3r"

    def __post_init__(self) -> None:
        try:
            n = len(self.dh_a)  # type: ignore[arg-type]
        except TypeError:
            raise fail("ArmParams", "dh_a", f"must be a list of numbers, got {show(self.dh_a)}") from None
        if n < 1:
            raise fail("ArmParams", "dh_a", "must have at least one entry")
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("gravity", "payload_mass"):
                object.__setattr__(self, f.name, non_negative("ArmParams", f.name, value))
            elif f.name in _PER_JOINT:
                broadcast = f.name in _BROADCAST
                if broadcast and isinstance(value, tuple) and len(value) == 3 and n != 3 and len(set(value)) == 1:
                    value = value[0]  # the paper's uniform default, for an arm of another size
                object.__setattr__(self, f.name, vector("ArmParams", f.name, value, n, broadcast=broadcast))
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
        for i in range(n):
            if self.dh_a[i] == 0.0 and self.dh_d[i] == 0.0:
                raise InvalidParameterError(
                    f"ArmParams.dh_a[{i}] and dh_d[{i}] are both 0: link {i + 1} has no direction to lie along"
                )

    @property
    def n(self) -> int:
        """The number of joints."""
        return len(self.dh_a)

    def link_axis(self, i: int) -> np.ndarray:
        """Unit vector along link ``i`` (0-based) in its body frame: ``(a_i, 0, d_i) / |.|``."""
        offset = np.array([self.dh_a[i], 0.0, self.dh_d[i]])
        return offset / np.linalg.norm(offset)

    def ee_offset(self) -> np.ndarray:
        """Position of the end-effector (DH frame n origin) in the body frame of the last link [m]."""
        return np.array([self.dh_a[-1], 0.0, self.dh_d[-1]])

    def contact_point(self, i: int) -> np.ndarray:
        """The contact point of link ``i`` (0-based), body frame [m]: on the cylinder's surface at mid-length.

        Not on the link's axis, so that a push there turns the joints before it (a point on a joint's own
        axis would give that joint no torque whatever the force).
        """
        axis = self.link_axis(i)
        for u in np.eye(3):
            if abs(u @ axis) < 0.9:
                side = u - (u @ axis) * axis
                break
        return axis * self.lengths[i] / 2.0 + self.radii[i] * side / np.linalg.norm(side)

    def description(self) -> SerialArm:
        """This arm as a :class:`SerialArm` (the error factors and payload applied to the links).

        Body i is DH frame i-1 turned by q_i about its z axis; the fixed part ``Tz(d) Tx(a) Rx(alpha)`` of
        joint i-1's DH transform places it in body i-1.
        """
        joints = []
        for i in range(self.n):
            if i == 0:
                pos, quat = (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)
            else:
                pos = (self.dh_a[i - 1], 0.0, self.dh_d[i - 1])
                quat = _quat_x(self.dh_alpha[i - 1])
            joints.append(
                Joint(name=f"joint{i + 1}", position=pos, quat=quat, viscous_friction=self.viscous_friction[i])
            )
        points = [ContactPoint(f"link{i + 1}", i, tuple(self.contact_point(i))) for i in range(self.n)]  # type: ignore[arg-type]
        points.append(ContactPoint(EE, self.n - 1, tuple(self.ee_offset())))  # type: ignore[arg-type]
        visuals = tuple(
            Cylinder(i, self.radii[i], (0.0, 0.0, 0.0), tuple(self.link_axis(i) * self.lengths[i]))  # type: ignore[arg-type]
            for i in range(self.n)
        )
        return SerialArm(
            name=self.name,
            joints=tuple(joints),
            links=link_inertias(self),
            points=tuple(points),
            gravity=self.gravity,
            q_home=self.q_home,
            visuals=visuals,
            source="DH table with solid cylinder links",
        )


def _quat_x(angle: float) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z) of a rotation by ``angle`` about x, MuJoCo's order."""
    return (math.cos(angle / 2.0), math.sin(angle / 2.0), 0.0, 0.0)


def _cylinder(mass: float, radius: float, length: float, axis: np.ndarray) -> np.ndarray:
    """Inertia about the centre of a uniform solid cylinder: m r^2/2 along its axis, m(3r^2+L^2)/12 across."""
    along = mass * radius**2 / 2.0
    across = mass * (3.0 * radius**2 + length**2) / 12.0
    u = np.outer(axis, axis)
    return along * u + across * (np.eye(3) - u)


def link_inertias(params: ArmParams) -> tuple[LinkInertia, ...]:
    """Inertial parameters of the n links implied by ``params``.

    Each link is a uniform solid cylinder from its joint axis along :meth:`ArmParams.link_axis`, centre of
    mass at mid-length (paper section 4.1), then scaled by the per-link error factors. A payload is a point
    mass at the end-effector, merged into the last link (centre of mass and parallel-axis inertia).
    """
    links = []
    for i in range(params.n):
        axis = params.link_axis(i)
        mass = params.masses[i] * params.mass_scale[i]
        com = axis * params.lengths[i] / 2.0 * params.com_scale[i]
        inertia = _cylinder(params.masses[i], params.radii[i], params.lengths[i], axis) * params.inertia_scale[i]
        link = LinkInertia(
            mass=float(mass),
            com=tuple(float(v) for v in com),  # type: ignore[arg-type]
            inertia_com=tuple(tuple(float(v) for v in row) for row in inertia),  # type: ignore[arg-type]
        )
        if i == params.n - 1:
            link = link.with_point_mass(params.payload_mass, params.ee_offset())
        links.append(link)
    return tuple(links)


def random_chain(n: int, seed: int = 0) -> ArmParams:
    """A generic n-joint DH chain with cylinder links, seeded: random twists, lengths, offsets and masses.

    Twists are drawn from {0, +-pi/2} and a random angle, lengths and offsets from 0.1-0.5 m (never both
    zero), masses from 1-10 kg, radii from 0.03-0.08 m and friction from 0.5-3 N m s/rad: an arm that is
    neither the paper's nor degenerate, for the dynamics checks at any n.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InvalidParameterError(f"random_chain needs a whole number of joints >= 1, got {n!r}")
    rng = np.random.default_rng(seed)
    alpha = rng.choice([0.0, math.pi / 2, -math.pi / 2, float(rng.uniform(-math.pi, math.pi))], size=n)
    a = rng.uniform(0.1, 0.5, n) * rng.integers(0, 2, n)
    d = rng.uniform(0.1, 0.5, n)
    d[a > 0] *= rng.integers(0, 2, int((a > 0).sum()))
    lengths = np.hypot(a, d)
    return ArmParams(
        dh_alpha=tuple(float(v) for v in alpha),
        dh_a=tuple(float(v) for v in a),
        dh_d=tuple(float(v) for v in d),
        masses=tuple(float(v) for v in rng.uniform(1.0, 10.0, n)),
        radii=tuple(float(v) for v in rng.uniform(0.03, 0.08, n)),
        lengths=tuple(float(v) for v in lengths),
        viscous_friction=tuple(float(v) for v in rng.uniform(0.5, 3.0, n)),
        q_home=tuple(float(v) for v in rng.uniform(-1.0, 1.0, n)),
        mass_scale=(1.0,) * n,
        com_scale=(1.0,) * n,
        inertia_scale=(1.0,) * n,
        name=f"chain{n}",
    )


def as_serial_arm(arm: ArmParams | SerialArm | None) -> SerialArm:
    """The :class:`SerialArm` of an arm given either way (None: the paper's)."""
    if arm is None:
        arm = ArmParams()
    if isinstance(arm, ArmParams):
        return arm.description()
    if isinstance(arm, SerialArm):
        return arm
    raise TypeError(f"an arm must be an ArmParams or a SerialArm, got {type(arm).__name__}")
