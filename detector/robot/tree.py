"""A chain of rigid bodies, as a robot file describes it, merged into a :class:`SerialArm`.

The URDF reader (:mod:`detector.robot.urdf`) and the MJCF reader (:mod:`detector.robot.mjcf_file`) both
walk their file's tree from the base out and collect, for every moving joint, the rigid parts that move
with it (its link's inertial, and those of links fixed or locked to it) in the frame of the joint's body.
This module merges each body's parts into one :class:`LinkInertia`:
``m = sum m_k``, ``m c = sum m_k c_k``, ``I_O = sum R_k I_k R_k^T + m_k (|c_k|^2 1 - c_k c_k^T)`` (parallel
axes about the body origin), ``I_c = I_O - m (|c|^2 1 - c c^T)``, and places each link's contact point
(:func:`link_contact_point`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from detector.exceptions import ModelFileError
from detector.robot.description import EE, ContactPoint, Joint, LinkInertia, Mesh, ModelFile, SerialArm

__all__ = [
    "LINK_RADIUS_M",
    "Part",
    "Body",
    "axis_angle",
    "matrix_quat",
    "merge_parts",
    "link_contact_point",
    "serial_arm",
    "check_locked_value",
]

LINK_RADIUS_M = 0.05
"""How far off its own joint's axis a link's contact point is put at least [m]: the order of the radius of
the link tubes of 5 to 10 kg arms (the UR5's and the Panda's are 0.045 to 0.065 m). An assumption, not a
measured surface: the meshes are not read for it."""


def check_locked_value(where: str, joint: str, value: float, lower: float, upper: float) -> None:
    """Refuse a locked joint's value that is not a number or lies outside ``[lower, upper]`` (either end may
    be infinite: no limit) by more than 1e-9, in one line naming the joint."""
    if not math.isfinite(value):
        raise ModelFileError(f"{where}: joint {joint!r} is locked at {value!r}, not a number")
    if not lower - 1e-9 <= value <= upper + 1e-9:
        raise ModelFileError(
            f"{where}: joint {joint!r} is locked at {value:g}, outside its range [{lower:g}, {upper:g}]"
        )


def axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues: the rotation by ``angle`` about the unit ``axis``."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def matrix_quat(r: np.ndarray) -> tuple[float, float, float, float]:
    """The unit quaternion ``(w, x, y, z)`` of a rotation matrix (Shepperd's method, w >= 0)."""
    t = np.trace(r)
    if t > 0.0:
        s = 2.0 * math.sqrt(1.0 + t)
        q = (0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s)
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
        v = [0.0, 0.0, 0.0]
        v[i] = 0.25 * s
        v[j] = (r[j, i] + r[i, j]) / s
        v[k] = (r[k, i] + r[i, k]) / s
        q = ((r[k, j] - r[j, k]) / s, *v)
    out = np.array(q) / np.linalg.norm(q)
    if out[0] < 0.0:
        out = -out
    return tuple(float(v) for v in out)  # type: ignore[return-value]


@dataclass
class Part:
    """A rigid piece (a URDF link's inertial, or an MJCF body's) in the frame of the body that carries it."""

    mass: float
    com: np.ndarray
    inertia_com: np.ndarray  # about com, body axes


@dataclass
class Body:
    """A moving body of the chain being built: its joint, and everything merged into it."""

    joint: Joint
    parts: list[Part] = field(default_factory=list)
    urdf_links: list[str] = field(default_factory=list)
    bone_end: np.ndarray | None = None  # origin of the next joint (or the tool frame), body frame


def merge_parts(parts: list[Part], where: str) -> LinkInertia:
    """The parts as one rigid body: summed mass, first moment and inertia about the origin (parallel axes)."""
    mass = sum(p.mass for p in parts)
    if not mass > 0.0:
        raise ModelFileError(f"{where} has no mass (no <inertial> with mass > 0 in it or in links fixed to it)")
    com = sum(p.mass * p.com for p in parts) / mass
    i_origin = sum(p.inertia_com + p.mass * (p.com @ p.com * np.eye(3) - np.outer(p.com, p.com)) for p in parts)
    i_com = i_origin - mass * (com @ com * np.eye(3) - np.outer(com, com))
    i_com = 0.5 * (i_com + i_com.T)  # symmetric to the last bit, as MuJoCo's fullinertia expects
    return LinkInertia(
        mass=float(mass),
        com=tuple(float(v) for v in com),  # type: ignore[arg-type]
        inertia_com=tuple(tuple(float(v) for v in row) for row in i_com),  # type: ignore[arg-type]
    )


def link_contact_point(com: np.ndarray, bone_end: np.ndarray | None, axis: np.ndarray) -> np.ndarray:
    """The contact point ``linkK`` of a link, in its body frame [m].

    A push on a link's own joint axis cannot turn that joint (its moment about the axis is zero), so no
    residual could name the link: the point must be off the axis. It is the middle of the link's "bone",
    the segment from its joint to the next joint's origin (or the tool frame), which lies inside the link
    of a real arm; where the bone is shorter than 2 cm (two joints at one point, as on the Panda's
    shoulder) the centre of mass stands in for it. If that point is closer than :data:`LINK_RADIUS_M` to
    the axis it is moved radially out to that distance, towards the centre of mass (or the bone, or any
    direction normal to the axis): roughly onto the link's surface.
    """
    a = axis / np.linalg.norm(axis)
    base = 0.5 * bone_end if bone_end is not None and np.linalg.norm(bone_end) >= 0.02 else com
    radial = base - (base @ a) * a
    if np.linalg.norm(radial) >= LINK_RADIUS_M:
        return base
    for d in (com - (com @ a) * a, (bone_end if bone_end is not None else com) - (base @ a) * a):
        d = d - (d @ a) * a
        if np.linalg.norm(d) > 1e-6:
            return (base @ a) * a + LINK_RADIUS_M * d / np.linalg.norm(d)
    helper = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    d = np.cross(a, helper)
    return (base @ a) * a + LINK_RADIUS_M * d / np.linalg.norm(d)


def serial_arm(
    name: str,
    bodies: list[Body],
    ee: np.ndarray,
    *,
    source: str,
    q_home: tuple[float, ...] | None = None,
    meshes: tuple[Mesh, ...] = (),
    model_file: ModelFile | None = None,
    notes: tuple[str, ...] = (),
) -> SerialArm:
    """The :class:`SerialArm` of a chain of bodies: each body's parts merged, the ``ee`` point [m] on the
    last body, a contact point ``linkK`` on every link (:func:`link_contact_point`), and the home pose
    (default: 0 clipped into each joint's limits)."""
    n = len(bodies)
    links = tuple(merge_parts(b.parts, f"moving link {b.joint.name} ({', '.join(b.urdf_links)})") for b in bodies)
    points = [ContactPoint(EE, n - 1, tuple(float(v) for v in ee))]  # type: ignore[arg-type]
    for k, (b, li) in enumerate(zip(bodies, links, strict=True)):
        p = link_contact_point(np.asarray(li.com), b.bone_end, np.asarray(b.joint.axis))
        points.append(ContactPoint(f"link{k + 1}", k, tuple(float(v) for v in p)))  # type: ignore[arg-type]
    if q_home is None:
        q_home = tuple(float(np.clip(0.0, *b.joint.limits)) for b in bodies)
    return SerialArm(
        name=name,
        joints=tuple(b.joint for b in bodies),
        links=links,
        points=tuple(points),
        q_home=q_home,
        source=source,
        meshes=tuple(meshes),
        model_file=model_file,
        notes=tuple(notes),
    )
