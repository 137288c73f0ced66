"""A serial arm of n revolute joints, described once: the MJCF and the analytic model both come from it.

Frames. Body ``i`` (0-based; the MuJoCo body ``link{i+1}``) hangs from body ``i-1`` (the world for body 0):
its frame is placed in the parent's by :attr:`Joint.position` and :attr:`Joint.quat`, and then turned by
``q_i`` about :attr:`Joint.axis` (a unit vector in the body's own frame, through its origin). So

.. math:: R_i = R_{i-1}\\,R(\\text{quat}_i)\\,\\mathrm{Rot}(a_i, q_i), \\qquad o_i = o_{i-1} + R_{i-1}\\,p_i .

Each link carries its 10 inertial parameters (:class:`LinkInertia`, about its body frame), each joint its
viscous friction ``f_v`` (eq. 2.2), its Coulomb level, its armature (the reflected rotor inertia, added to
the diagonal of M) and its limits, and the arm its end-effector and named contact points
(:class:`ContactPoint`), where pushes act.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from detector._validate import fail, finite, non_negative, show, vector
from detector.exceptions import InvalidParameterError

__all__ = [
    "LinkInertia",
    "Joint",
    "ContactPoint",
    "Cylinder",
    "Mesh",
    "ModelFile",
    "SerialArm",
    "quat_to_matrix",
    "EE",
]

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

EE = "ee"
"""The name of the end-effector point, on the last link; pushes act there by default."""


def quat_to_matrix(quat: Quat) -> np.ndarray:
    """Rotation matrix of a unit quaternion ``(w, x, y, z)`` (MuJoCo's order; it is normalized first)."""
    w, x, y, z = np.asarray(quat, dtype=float) / np.linalg.norm(quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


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
        """The 10 standard parameters, in Pinocchio's order.

        ``[m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]`` with I about the body origin,
        the same vector as ``pinocchio.Inertia.toDynamicParameters()``.
        """
        c = np.asarray(self.com)
        i_o = self.inertia_origin()
        return np.array([self.mass, *(self.mass * c), i_o[0, 0], i_o[0, 1], i_o[1, 1], i_o[0, 2], i_o[1, 2], i_o[2, 2]])

    def scaled(self, mass: float = 1.0, com: float = 1.0, inertia: float = 1.0) -> LinkInertia:
        """This link with its mass, centre-of-mass offset and rotational inertia multiplied (a model error)."""
        return LinkInertia(
            mass=self.mass * mass,
            com=tuple(float(v) * com for v in self.com),  # type: ignore[arg-type]
            inertia_com=tuple(tuple(float(v) * inertia for v in row) for row in self.inertia_com),  # type: ignore[arg-type]
        )

    def with_point_mass(self, mass_kg: float, point: np.ndarray) -> LinkInertia:
        """This link with a point mass rigidly attached at ``point`` [m] (body frame): a payload."""
        if mass_kg <= 0.0:
            return self
        com, p = np.asarray(self.com), np.asarray(point, dtype=float)
        total = self.mass + mass_kg
        new_com = (self.mass * com + mass_kg * p) / total
        dc, dp = com - new_com, p - new_com
        # Parallel axes: both bodies' inertia moved to the merged centre of mass.
        inertia = (
            np.asarray(self.inertia_com)
            + self.mass * (dc @ dc * np.eye(3) - np.outer(dc, dc))
            + mass_kg * (dp @ dp * np.eye(3) - np.outer(dp, dp))
        )
        return LinkInertia(
            mass=float(total),
            com=tuple(float(v) for v in new_com),  # type: ignore[arg-type]
            inertia_com=tuple(tuple(float(v) for v in row) for row in inertia),  # type: ignore[arg-type]
        )


@dataclass(frozen=True)
class Joint:
    """A revolute joint and the placement of the body it turns.

    Attributes:
        name: its name (``joint1`` ...).
        position: origin of the body frame in the parent body's frame [m], before the joint turns.
        quat: orientation ``(w, x, y, z)`` of the body frame in the parent's, before the joint turns.
        axis: the hinge axis, a unit vector in the body frame, through its origin.
        viscous_friction: f_v [N m s/rad], tau_f = f_v qd (eq. 2.2).
        coulomb_friction: f_c [N m], the Coulomb level: ``f_c tanh(qd / w)`` in the model
            (:data:`detector.model.kernels.COULOMB_WIDTH_RAD_S`), MuJoCo's ``frictionloss`` in the MJCF.
            0 by default: the paper's eq. 2.2 is viscous only.
        limits: joint position range [rad]; ``(-inf, inf)`` for none.
        velocity_limit: |qd| bound [rad/s] (inf for none); trajectories stay inside it.
        effort_limit: |tau| bound [N m] (inf for none), as the arm's description states it; the commanded
            torque is clipped to it.
        armature: the reflected rotor inertia I_a [kg m^2] of the joint's drive (MuJoCo's ``armature``):
            ``M(q) + diag(I_a)`` is the arm's inertia matrix, ``I_a qdd`` its torque. 0 by default.
    """

    name: str
    position: Vec3 = (0.0, 0.0, 0.0)
    quat: Quat = (1.0, 0.0, 0.0, 0.0)
    axis: Vec3 = (0.0, 0.0, 1.0)
    viscous_friction: float = 0.0
    coulomb_friction: float = 0.0
    limits: tuple[float, float] = (-math.inf, math.inf)
    velocity_limit: float = math.inf
    effort_limit: float = math.inf
    armature: float = 0.0

    def __post_init__(self) -> None:
        owner = f"Joint({self.name})"
        object.__setattr__(self, "position", vector(owner, "position", self.position))
        object.__setattr__(self, "quat", vector(owner, "quat", self.quat, n=4))
        if np.linalg.norm(self.quat) == 0.0:
            raise fail(owner, "quat", f"must not be zero, got {show(self.quat)}")
        axis = np.array(vector(owner, "axis", self.axis))
        if np.linalg.norm(axis) == 0.0:
            raise fail(owner, "axis", f"must not be zero, got {show(self.axis)}")
        object.__setattr__(self, "axis", tuple(float(v) for v in axis / np.linalg.norm(axis)))
        object.__setattr__(self, "viscous_friction", non_negative(owner, "viscous_friction", self.viscous_friction))
        object.__setattr__(self, "coulomb_friction", non_negative(owner, "coulomb_friction", self.coulomb_friction))
        object.__setattr__(self, "armature", non_negative(owner, "armature", self.armature))
        lo, hi = (float(v) for v in self.limits)
        if math.isnan(lo) or math.isnan(hi) or lo >= hi:
            raise fail(owner, "limits", f"must be (low, high) with low < high, got {show(self.limits)}")
        object.__setattr__(self, "limits", (lo, hi))
        for name in ("velocity_limit", "effort_limit"):
            v = float(getattr(self, name))
            if not v > 0.0:
                raise fail(owner, name, f"must be > 0, got {show(getattr(self, name))}")
            object.__setattr__(self, name, v)


@dataclass(frozen=True)
class ContactPoint:
    """A named point of a link where a push can act (and whose Jacobian identification uses).

    Attributes:
        name: its name (``ee``, ``link2`` ...).
        link: the link it is on, 0-based.
        position: the point in the link's body frame [m].
    """

    name: str
    link: int
    position: Vec3

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", vector(f"ContactPoint({self.name})", "position", self.position))


@dataclass(frozen=True)
class Cylinder:
    """A visual solid cylinder of a link (the recording and MuJoCo's viewer draw it; it never collides).

    Attributes:
        link: the link, 0-based.
        radius: [m].
        start, end: the ends of its axis, body frame [m].
    """

    link: int
    radius: float
    start: Vec3
    end: Vec3


@dataclass(frozen=True)
class Mesh:
    """A mesh of a link as its description names it, for the recording to draw; never in the physics.

    Attributes:
        link: the link it moves with, 0-based; -1 for the fixed base (it moves with the world).
        path: the mesh file, resolved (``package://`` URIs against the installed data) to an absolute path
            when the file was found, else as the description wrote it.
        position: origin of the mesh in the link's body frame [m].
        quat: its orientation ``(w, x, y, z)`` in the body frame.
        scale: per-axis scale of the mesh file's coordinates (1: the file is in metres).
        kind: ``"visual"`` or ``"collision"`` (a recorder that cannot read a visual format, COLLADA say, can
            draw the collision mesh instead).
    """

    link: int
    path: str
    position: Vec3 = (0.0, 0.0, 0.0)
    quat: Quat = (1.0, 0.0, 0.0, 0.0)
    scale: Vec3 = (1.0, 1.0, 1.0)
    kind: str = "visual"

    def __post_init__(self) -> None:
        owner = f"Mesh({self.path})"
        object.__setattr__(self, "position", vector(owner, "position", self.position))
        object.__setattr__(self, "quat", vector(owner, "quat", self.quat, n=4))
        object.__setattr__(self, "scale", vector(owner, "scale", self.scale))
        if self.kind not in ("visual", "collision"):
            raise fail(owner, "kind", f"must be 'visual' or 'collision', got {self.kind!r}")


@dataclass(frozen=True)
class ModelFile:
    """The robot file an arm was read from, and the testbed's choices for it.

    An MJCF file is simulated as it is: its bodies, inertias, joints (armature, damping, friction loss,
    limits), collision geometry, meshes and options stay; :func:`detector.robot.mjcf_file.simulation_spec`
    holds the ``locked`` joints fixed, replaces the actuators by torque motors clipped at the file's effort
    limits, and adds the testbed's sensors and contact-point sites. A URDF is simulated through the MJCF
    generated from its description (:func:`detector.to_mjcf`); the check reads the URDF itself.

    Attributes:
        path: the file, absolute.
        locked: joints held fixed, ``(name, position [rad or m])``: a gripper's by default, and the user's.
        tool_site: the site whose position is the ``ee`` point (None: the last moving body's joint).
        timestep_s: the physics step [s] the scenario asks for; None: the file's.
        integrator: MuJoCo's integrator (``Euler``, ``implicitfast``, ``implicit``, ``RK4``) the scenario
            asks for; None: the file's.
        kind: ``"mjcf"`` or ``"urdf"``.
    """

    path: str
    locked: tuple[tuple[str, float], ...] = ()
    tool_site: str | None = None
    timestep_s: float | None = None
    integrator: str | None = None
    kind: str = "mjcf"

    @property
    def simulated(self) -> bool:
        """Whether the file itself is simulated (an MJCF), not an MJCF generated from its description."""
        return self.kind == "mjcf"


@dataclass(frozen=True)
class SerialArm:
    """A serial arm of n revolute joints: kinematic tree, inertias, friction, limits and contact points.

    Attributes:
        name: the arm's name (the MJCF model name).
        joints: n joints, from the base out.
        links: n link inertias, link i turned by joint i.
        points: named contact points; one must be :data:`EE` (the end-effector, on the last link).
        gravity: magnitude of gravity [m/s^2], along world -z.
        q_home: the initial configuration [rad] (the MJCF ``home`` key).
        visuals: cylinders to draw (none: the recording draws the links as lines).
        source: where the description comes from, for the user (a table of a paper, a file).
        meshes: the description's mesh files (:class:`Mesh`), for the recording; not in the physics.
        model_file: the robot file the description was read from (:class:`ModelFile`); an MJCF is simulated
            itself, anything else (None, a URDF) through the MJCF generated from this description
            (:func:`detector.to_mjcf`).
        notes: what the testbed did to the robot's file to simulate it (joints locked, actuators replaced,
            effort limits found), one line each, for the user.
    """

    name: str
    joints: tuple[Joint, ...]
    links: tuple[LinkInertia, ...]
    points: tuple[ContactPoint, ...]
    gravity: float = 9.81
    q_home: tuple[float, ...] = ()
    visuals: tuple[Cylinder, ...] = field(default=())
    source: str = ""
    meshes: tuple[Mesh, ...] = field(default=())
    model_file: ModelFile | None = None
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        n = len(self.joints)
        if n < 1:
            raise InvalidParameterError(f"SerialArm {self.name!r} has no joints")
        if len(self.links) != n:
            raise InvalidParameterError(f"SerialArm {self.name!r} has {n} joints but {len(self.links)} links")
        object.__setattr__(self, "gravity", non_negative("SerialArm", "gravity", self.gravity))
        q_home = self.q_home if len(self.q_home) else (0.0,) * n
        object.__setattr__(self, "q_home", vector("SerialArm", "q_home", q_home, n=n))
        names = [p.name for p in self.points]
        if EE not in names:
            raise InvalidParameterError(f"SerialArm {self.name!r} has no contact point named {EE!r}")
        if len(set(names)) != len(names):
            raise InvalidParameterError(f"SerialArm {self.name!r}: contact point names repeat: {names}")
        for p in self.points:
            if not 0 <= p.link < n:
                raise InvalidParameterError(f"contact point {p.name!r} is on link {p.link}, not one of 0..{n - 1}")
        for i, link in enumerate(self.links):
            if not (math.isfinite(link.mass) and link.mass > 0.0):
                raise fail("SerialArm", f"links[{i}].mass", f"must be > 0, got {show(link.mass)}")
            for v in (*link.com, *np.ravel(link.inertia_com)):
                finite("SerialArm", f"links[{i}]", v)
        for m in self.meshes:
            if not -1 <= m.link < n:
                raise InvalidParameterError(f"mesh {m.path!r} is on link {m.link}, not one of -1..{n - 1}")
        if len({j.name for j in self.joints}) != n:
            raise InvalidParameterError(f"SerialArm {self.name!r}: joint names repeat")

    @property
    def n(self) -> int:
        """The number of joints."""
        return len(self.joints)

    @property
    def simulates_file(self) -> bool:
        """Whether the simulated arm is the robot's own MJCF file (:attr:`ModelFile.simulated`)."""
        return self.model_file is not None and self.model_file.simulated

    def point(self, name: str) -> ContactPoint:
        """The contact point called ``name``."""
        for p in self.points:
            if p.name == name:
                return p
        raise InvalidParameterError(
            f"the arm {self.name!r} has no contact point {name!r}; it has {', '.join(p.name for p in self.points)}"
        )

    @property
    def ee(self) -> ContactPoint:
        return self.point(EE)

    def last_link_point(self) -> str:
        """The contact point a push on the last link acts at, and identification assumes there.

        The end-effector (:data:`EE`, the paper's contact), unless it lies on the last joint's axis (a
        flange or a tool centre point, within 1 mm): a force there cannot turn that joint, so no residual
        could name the last link, and ``linkN`` (off the axis) stands for the link instead.
        """
        ee = self.ee
        axis = np.asarray(self.joints[-1].axis)
        p = np.asarray(ee.position)
        radial = p - (p @ axis) * axis
        name = f"link{self.n}"
        on_axis = np.linalg.norm(radial) < 1e-3
        if on_axis and name in {c.name for c in self.points} and self.point(name).link == self.n - 1:
            return name
        return EE

    @property
    def viscous_friction(self) -> tuple[float, ...]:
        return tuple(j.viscous_friction for j in self.joints)

    @property
    def coulomb_friction(self) -> tuple[float, ...]:
        return tuple(j.coulomb_friction for j in self.joints)

    @property
    def armature(self) -> tuple[float, ...]:
        """Each joint's armature I_a [kg m^2]."""
        return tuple(j.armature for j in self.joints)

    @property
    def effort_limits(self) -> tuple[float, ...]:
        """Each joint's effort limit [N m] (inf: none)."""
        return tuple(j.effort_limit for j in self.joints)

    def standard_parameters(self) -> np.ndarray:
        """Per link ``[m, mc (3), I_O (6)]`` in Pinocchio's order, then each joint's f_v, then each joint's
        f_c, then each joint's armature I_a: 13 n numbers."""
        return np.concatenate(
            [
                *(li.standard_parameters() for li in self.links),
                self.viscous_friction,
                self.coulomb_friction,
                self.armature,
            ]
        )

    def kinematic_key(self) -> tuple:
        """What the kinematics and the base parameters depend on: placements, axes and gravity."""
        return (tuple((j.position, j.quat, j.axis) for j in self.joints), self.gravity)

    def with_gravity(self, gravity: float) -> SerialArm:
        """This arm under gravity of another magnitude [m/s^2] (along world -z)."""
        return replace(self, gravity=gravity)

    def with_links(self, links: tuple[LinkInertia, ...]) -> SerialArm:
        return replace(self, links=tuple(links))

    def with_friction(
        self, viscous: tuple[float, ...] | float | None = None, coulomb: tuple[float, ...] | float | None = None
    ) -> SerialArm:
        """This arm with each joint's viscous friction f_v [N m s/rad] and/or Coulomb level f_c [N m]
        replaced (None: kept)."""
        fv = self.viscous_friction if viscous is None else viscous
        fc = self.coulomb_friction if coulomb is None else coulomb
        fv = vector("SerialArm", "viscous_friction", fv, n=self.n, broadcast=True)
        fc = vector("SerialArm", "coulomb_friction", fc, n=self.n, broadcast=True)
        return replace(
            self,
            joints=tuple(
                replace(j, viscous_friction=v, coulomb_friction=c) for j, v, c in zip(self.joints, fv, fc, strict=True)
            ),
        )

    def with_armature(self, values: tuple[float, ...] | float) -> SerialArm:
        """This arm with each joint's armature I_a [kg m^2] replaced (n values, or one for all)."""
        armature = vector("SerialArm", "armature", values, n=self.n, broadcast=True)
        return replace(self, joints=tuple(replace(j, armature=a) for j, a in zip(self.joints, armature, strict=True)))

    def with_payload(self, mass_kg: float, point: str = EE) -> SerialArm:
        """This arm with a point mass [kg] rigidly attached at a contact point (the end-effector)."""
        p = self.point(point)
        links = list(self.links)
        links[p.link] = links[p.link].with_point_mass(mass_kg, np.asarray(p.position))
        return self.with_links(tuple(links))

    def scaled(
        self,
        mass: tuple[float, ...] | float = 1.0,
        com: tuple[float, ...] | float = 1.0,
        inertia: tuple[float, ...] | float = 1.0,
    ) -> SerialArm:
        """This arm with per-link factors on mass, centre-of-mass offset and rotational inertia (a model error)."""
        m = vector("SerialArm", "mass_scale", mass, n=self.n, broadcast=True)
        c = vector("SerialArm", "com_scale", com, n=self.n, broadcast=True)
        i = vector("SerialArm", "inertia_scale", inertia, n=self.n, broadcast=True)
        return self.with_links(tuple(li.scaled(a, b, d) for li, a, b, d in zip(self.links, m, c, i, strict=True)))
