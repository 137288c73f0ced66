r"""A serial arm from a robot description file: URDF (parsed here) or MJCF (compiled by MuJoCo).

A URDF is a tree of links joined by joints. This module turns one whose moving joints form a single
chain of revolute joints into a :class:`~detector.robot.description.SerialArm`:

- **Frames.** A URDF joint's ``<origin xyz rpy>`` places the child link's frame in the parent link's,
  ``T = Trans(xyz) R_z(yaw) R_y(pitch) R_x(roll)``; the child then turns by ``q`` about ``<axis>`` (a unit
  vector in the child's frame, through its origin: the SerialArm's own convention, so the placement
  becomes :attr:`Joint.position` / :attr:`Joint.quat` and the axis :attr:`Joint.axis` as they are).
- **Fixed joints** (and *locked* joints, held at a given position: the Panda's finger slides) merge the
  child into the link that carries it: each part's centre of mass and inertia are moved into that body's
  frame and summed, ``m = sum m_k``, ``m c = sum m_k c_k``,
  ``I_O = sum R_k I_k R_k^T + m_k (|c_k|^2 1 - c_k c_k^T)`` (parallel axes about the body origin), and the
  merged inertia about the merged centre of mass is ``I_c = I_O - m (|c|^2 1 - c c^T)``. Links fixed to the
  root are the base: their mass is carried by the world and leaves the model.
- **Inertial parameters.** ``<inertial><origin>`` gives the centre of mass and the orientation ``R_in`` of
  the inertial frame in the link's; the tensor is given in that frame, so in the link's it is
  ``R_in I R_in^T``.
- **Limits.** ``<limit lower upper velocity effort>`` become the joint's limits (a ``continuous`` joint
  and a zero velocity or effort, which URDF uses for "unspecified", become no limit).
- **Friction is not read.** A URDF's ``<dynamics damping friction>`` are simulator tuning values (Gazebo's),
  not an identified friction model; the simulated arm's friction comes from the caller (the registry's
  per-robot table, :data:`detector.robot.registry.FRICTION`). The loaded arm has ``f_v = 0`` unless
  ``viscous_friction`` is given.
- **Meshes** are recorded (:class:`~detector.robot.description.Mesh`) with ``package://NAME/...`` resolved
  against the installed example-robot-data share directory (or any directory named NAME above the file)
  and left out of the physics.

Contact points: ``ee`` at the tool frame the caller names (a link of the URDF, fixed to the last moving
link) or, without one, the last link's origin; ``link1`` .. ``linkN`` one per link (see
:func:`link_contact_point`).

An MJCF file (``.xml``) is compiled by MuJoCo and read from the compiled model (:func:`load_mjcf`), with
bodies that have no joint merged the same way.
"""

from __future__ import annotations

import functools
import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from detector.exceptions import ModelFileError
from detector.robot.description import EE, ContactPoint, Joint, LinkInertia, Mesh, SerialArm

__all__ = [
    "LINK_RADIUS_M",
    "load_urdf",
    "load_mjcf",
    "link_contact_point",
    "resolve_mesh_path",
    "package_directories",
]

LINK_RADIUS_M = 0.05
"""How far off its own joint's axis a link's contact point is put at least [m]: the order of the radius of
the link tubes of 5 to 10 kg arms (the UR5's and the Panda's are 0.045 to 0.065 m). An assumption, not a
measured surface: the meshes are not read for it."""

_REVOLUTE = ("revolute", "continuous")


def _rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw: ``R = R_z(yaw) R_y(pitch) R_x(roll)``."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues: the rotation by ``angle`` about the unit ``axis``."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def _matrix_quat(r: np.ndarray) -> tuple[float, float, float, float]:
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
class _Part:
    """A rigid piece (a URDF link's inertial, or an MJCF body's) in the frame of the body that carries it."""

    mass: float
    com: np.ndarray
    inertia_com: np.ndarray  # about com, body axes


@dataclass
class _Body:
    """A moving body of the chain being built: its joint, and everything merged into it."""

    joint: Joint
    parts: list[_Part] = field(default_factory=list)
    urdf_links: list[str] = field(default_factory=list)
    bone_end: np.ndarray | None = None  # origin of the next joint (or the tool frame), body frame


def _merge(parts: list[_Part], where: str) -> LinkInertia:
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


@functools.cache
def package_directories() -> tuple[Path, ...]:
    """Share directories that ``package://NAME/...`` may resolve against: example-robot-data's, if installed.

    example-robot-data has no Python module; its files are installed under ``cmeel.prefix/share`` of the
    environment, found through the distribution's file list. Looked up once a process: reading the file
    list of the distribution costs about 10 ms, and every mesh of every description asks.
    """
    import importlib.metadata

    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return ()
    for f in dist.files or ():
        parts = Path(str(f)).parts
        if "share" in parts and "example-robot-data" in parts:
            share = Path(str(dist.locate_file(Path(*parts[: parts.index("share") + 1]))))
            return (share,)
    return ()


def resolve_mesh_path(uri: str, urdf_dir: Path) -> str:
    """A mesh filename of a description, as an absolute path when the file is found (else as written).

    ``package://NAME/rest`` is looked up as ``SHARE/NAME/rest`` in :func:`package_directories` and in every
    directory above the description that is called NAME (ROS's layout); ``file://`` and relative names
    against the description's directory.
    """
    if uri.startswith("package://"):
        package, _, rest = uri[len("package://") :].partition("/")
        candidates = [d / package / rest for d in package_directories()]
        candidates += [parent / rest for parent in (urdf_dir, *urdf_dir.parents) if parent.name == package]
    else:
        name = uri[len("file://") :] if uri.startswith("file://") else uri
        candidates = [Path(name) if Path(name).is_absolute() else urdf_dir / name]
    for c in candidates:
        if c.is_file():
            return str(c.resolve())
    return uri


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


def _floats(element: ET.Element | None, key: str, default: str, where: str, n: int = 3) -> np.ndarray:
    text = default if element is None else element.get(key, default)
    try:
        values = np.array([float(v) for v in text.split()])
    except ValueError:
        raise ModelFileError(f"{where}: {key}={text!r} is not {n} numbers") from None
    if values.shape != (n,) or not np.all(np.isfinite(values)):
        raise ModelFileError(f"{where}: {key}={text!r} is not {n} finite numbers")
    return values


def _origin(element: ET.Element | None, where: str) -> tuple[np.ndarray, np.ndarray]:
    """(R, p) of an ``<origin xyz rpy>`` (identity when absent)."""
    o = None if element is None else element.find("origin")
    return _rpy_matrix(_floats(o, "rpy", "0 0 0", where)), _floats(o, "xyz", "0 0 0", where)


def _limit(element: ET.Element | None, key: str, default: float) -> float:
    if element is None or element.get(key) is None:
        return default
    return float(element.get(key))  # type: ignore[arg-type]


def load_urdf(
    path: str | Path,
    *,
    name: str | None = None,
    locked: Mapping[str, float] | None = None,
    tool_frame: str | None = None,
    viscous_friction: tuple[float, ...] | float = 0.0,
    q_home: tuple[float, ...] | None = None,
    source: str | None = None,
) -> SerialArm:
    """A :class:`SerialArm` from a serial URDF with revolute joints (the module docstring says how).

    Args:
        path: the ``.urdf`` file.
        name: the arm's name (default: the URDF's ``<robot name>``).
        locked: joints held fixed at a position [rad or m] (the Panda's fingers: ``{"panda_finger_joint1":
            0.0, ...}``). None locks every prismatic joint at 0 (a gripper's slides) and nothing else.
        tool_frame: a URDF link fixed to the last moving link whose origin is the ``ee`` point (``tool0``);
            None: the last moving link's origin.
        viscous_friction: f_v per joint [N m s/rad] (eq. 2.2), or one for all; the URDF's damping is not used.
        q_home: the initial configuration [rad]; default: 0 clipped into each joint's limits.
        source: what the description is, for the user (default: the file's path).

    Raises:
        ModelFileError: a file that is not a URDF, or not a serial chain of revolute joints, a moving link
            with no mass, an unknown ``locked`` or ``tool_frame`` name.
    """
    path = Path(path)
    where = str(path)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ModelFileError(f"cannot read the URDF {where}: {exc}") from exc
    if root.tag != "robot":
        raise ModelFileError(f"{where} is not a URDF: its root element is <{root.tag}>, not <robot>")
    links = {link.get("name"): link for link in root.findall("link")}
    joints = root.findall("joint")
    children: dict[str, list[ET.Element]] = {}
    child_links = set()
    for j in joints:
        parent, child = j.find("parent"), j.find("child")
        if parent is None or child is None:
            raise ModelFileError(f"{where}: joint {j.get('name')!r} lacks a <parent> or <child>")
        children.setdefault(parent.get("link"), []).append(j)  # type: ignore[arg-type]
        child_links.add(child.get("link"))
    roots = [n for n in links if n not in child_links]
    if len(roots) != 1:
        raise ModelFileError(f"{where}: a URDF tree has one root link, this one has {roots}")
    joint_names = {j.get("name") for j in joints}
    if locked is None:
        locked = {j.get("name"): 0.0 for j in joints if j.get("type") == "prismatic"}  # type: ignore[misc]
    unknown = set(locked) - joint_names
    if unknown:
        raise ModelFileError(f"{where}: locked joints {sorted(unknown)} are not joints of the URDF")

    bodies: list[_Body] = []
    meshes: list[Mesh] = []
    frames: dict[str, tuple[int, np.ndarray, np.ndarray]] = {}  # link -> (body, R, p) in that body
    base_dir = path.parent

    def add_link(link_name: str, body: int, rot: np.ndarray, pos: np.ndarray) -> None:
        frames[link_name] = (body, rot, pos)
        link = links.get(link_name)
        if link is None:
            raise ModelFileError(f"{where}: a joint names the link {link_name!r}, which is not defined")
        inertial = link.find("inertial")
        if body >= 0:
            bodies[body].urdf_links.append(link_name)
        if inertial is not None and body >= 0:
            m = _limit(inertial.find("mass"), "value", 0.0)
            if m > 0.0:
                r_in, c = _origin(inertial, f"{where} link {link_name} <inertial>")
                t = inertial.find("inertia")
                k = {key: _limit(t, key, 0.0) for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
                tensor = np.array(
                    [[k["ixx"], k["ixy"], k["ixz"]], [k["ixy"], k["iyy"], k["iyz"]], [k["ixz"], k["iyz"], k["izz"]]]
                )
                r_body = rot @ r_in  # inertial frame -> body frame
                bodies[body].parts.append(_Part(m, rot @ c + pos, r_body @ tensor @ r_body.T))
        for kind in ("visual", "collision"):
            for element in link.findall(kind):
                mesh = element.find("geometry/mesh")
                if mesh is None or mesh.get("filename") is None:
                    continue
                r_v, p_v = _origin(element, f"{where} link {link_name} <{kind}>")
                meshes.append(
                    Mesh(
                        link=body,
                        path=resolve_mesh_path(mesh.get("filename"), base_dir),  # type: ignore[arg-type]
                        position=tuple(rot @ p_v + pos),  # type: ignore[arg-type]
                        quat=_matrix_quat(rot @ r_v),
                        scale=tuple(_floats(mesh, "scale", "1 1 1", where)),  # type: ignore[arg-type]
                        kind=kind,
                    )
                )
        # Fixed and locked children first: a revolute child is checked against the body's other moving ones.
        moving = [j for j in children.get(link_name, []) if j.get("type") in _REVOLUTE and j.get("name") not in locked]
        if len(moving) > 1:
            names = [j.get("name") for j in moving]
            raise ModelFileError(f"{where} is not a serial arm: link {link_name!r} carries the joints {names}")
        for j in children.get(link_name, []):
            jname, jtype = j.get("name"), j.get("type")
            child = j.find("child").get("link")  # type: ignore[union-attr]
            r_o, p_o = _origin(j, f"{where} joint {jname}")
            axis = _floats(j.find("axis"), "xyz", "1 0 0", f"{where} joint {jname} <axis>")
            if jtype in _REVOLUTE and jname not in locked:
                continue
            if jname in locked:
                value = float(locked[jname])
                if jtype in _REVOLUTE:
                    r_o = r_o @ _axis_angle(axis / np.linalg.norm(axis), value)
                elif jtype == "prismatic":
                    p_o = p_o + r_o @ (value * axis / np.linalg.norm(axis))
                else:
                    raise ModelFileError(f"{where}: joint {jname!r} of type {jtype!r} cannot be locked")
            elif jtype != "fixed":
                raise ModelFileError(
                    f"{where}: joint {jname!r} is {jtype}; only revolute joints move here (lock it: locked={{...}})"
                )
            add_link(child, body, rot @ r_o, rot @ p_o + pos)  # type: ignore[arg-type]
        for j in moving:
            jname = j.get("name")
            child = j.find("child").get("link")  # type: ignore[union-attr]
            r_o, p_o = _origin(j, f"{where} joint {jname}")
            axis = _floats(j.find("axis"), "xyz", "1 0 0", f"{where} joint {jname} <axis>")
            if body >= 0:
                bodies[body].bone_end = rot @ p_o + pos
            lim = j.find("limit")
            continuous = j.get("type") == "continuous"
            lower, upper = _limit(lim, "lower", -math.inf), _limit(lim, "upper", math.inf)
            if continuous or lower >= upper:  # URDF: a revolute joint with lower = upper = 0 has no range given
                lower, upper = -math.inf, math.inf
            velocity, effort = _limit(lim, "velocity", math.inf), _limit(lim, "effort", math.inf)
            joint = Joint(
                name=jname,  # type: ignore[arg-type]
                position=tuple(rot @ p_o + pos),  # type: ignore[arg-type]
                quat=_matrix_quat(rot @ r_o),
                axis=tuple(axis),  # type: ignore[arg-type]
                limits=(lower, upper),
                velocity_limit=velocity if velocity > 0.0 else math.inf,
                effort_limit=effort if effort > 0.0 else math.inf,
            )
            bodies.append(_Body(joint))
            add_link(child, len(bodies) - 1, np.eye(3), np.zeros(3))  # type: ignore[arg-type]

    add_link(roots[0], -1, np.eye(3), np.zeros(3))
    if not bodies:
        raise ModelFileError(f"{where} has no revolute joint")
    n = len(bodies)
    last = n - 1
    if tool_frame is not None:
        if tool_frame not in frames:
            raise ModelFileError(f"{where}: the tool frame {tool_frame!r} is not a link of the URDF")
        body, _, ee = frames[tool_frame]
        if body != last:
            raise ModelFileError(f"{where}: the tool frame {tool_frame!r} is not fixed to the last moving link")
        bodies[last].bone_end = ee
    else:
        ee = np.zeros(3)
    return _serial_arm(
        name or root.get("name") or path.stem,
        bodies,
        meshes,
        ee,
        viscous_friction,
        q_home,
        source or where,
    )


def _serial_arm(
    name: str,
    bodies: list[_Body],
    meshes: list[Mesh],
    ee: np.ndarray,
    viscous_friction: tuple[float, ...] | float,
    q_home: tuple[float, ...] | None,
    source: str,
) -> SerialArm:
    n = len(bodies)
    links = tuple(_merge(b.parts, f"moving link {b.joint.name} ({', '.join(b.urdf_links)})") for b in bodies)
    points = [ContactPoint(EE, n - 1, tuple(float(v) for v in ee))]  # type: ignore[arg-type]
    for k, (b, li) in enumerate(zip(bodies, links, strict=True)):
        p = link_contact_point(np.asarray(li.com), b.bone_end, np.asarray(b.joint.axis))
        points.append(ContactPoint(f"link{k + 1}", k, tuple(float(v) for v in p)))  # type: ignore[arg-type]
    if q_home is None:
        q_home = tuple(float(np.clip(0.0, *b.joint.limits)) for b in bodies)
    arm = SerialArm(
        name=name,
        joints=tuple(b.joint for b in bodies),
        links=links,
        points=tuple(points),
        q_home=q_home,
        source=source,
        meshes=tuple(meshes),
    )
    return arm.with_friction(viscous_friction)  # type: ignore[arg-type]


def load_mjcf(
    path: str | Path,
    *,
    name: str | None = None,
    tool_site: str | None = None,
    viscous_friction: tuple[float, ...] | float | None = None,
    q_home: tuple[float, ...] | None = None,
    source: str | None = None,
) -> SerialArm:
    """A :class:`SerialArm` from an MJCF file of a serial arm of hinge joints, through MuJoCo's compiler.

    MuJoCo compiles the file (its defaults, ``<include>``, angle units and inertia frames are then its own
    business) and the arm is read from the compiled model: each body's placement (``body_pos``,
    ``body_quat``), its hinge (``jnt_axis`` through ``jnt_pos``: the body frame is moved to the joint's
    position so that the axis passes through its origin), its inertia (``body_ipos``, ``body_iquat``,
    ``body_inertia``) and the joint ranges; bodies without a joint are merged into their parent.
    Friction: the file's ``damping`` unless ``viscous_friction`` is given, and its ``frictionloss`` as the
    Coulomb level f_c.

    Args:
        path: the ``.xml`` file.
        name: the arm's name (default: the model's).
        tool_site: a site on the last moving body whose position is the ``ee`` point; None: that body's origin.
        viscous_friction: f_v per joint [N m s/rad]; None: the file's joint damping.
        q_home: the initial configuration [rad]; default: the ``home`` keyframe, else 0 clipped into the limits.
        source: what the description is (default: the file's path).

    Raises:
        ModelFileError: a file MuJoCo cannot compile, a joint that is not a hinge, a body with two joints,
            a branching tree.
    """
    import mujoco

    path = Path(path)
    where = str(path)
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except (ValueError, OSError) as exc:
        raise ModelFileError(f"MuJoCo cannot compile {where}: {exc}") from exc
    if any(t != mujoco.mjtJoint.mjJNT_HINGE for t in model.jnt_type):
        raise ModelFileError(f"{where}: only hinge joints move here; the file has other joint types")

    def quat_rot(q: np.ndarray) -> np.ndarray:
        out = np.zeros(9)
        mujoco.mju_quat2Mat(out, np.asarray(q, dtype=float))
        return out.reshape(3, 3)

    bodies: list[_Body] = []
    owner = {0: (-1, np.eye(3), np.zeros(3))}  # mj body -> (our body, R, p of the mj body frame in it)
    shift: dict[int, np.ndarray] = {}  # our body -> joint position in the mj body's frame
    home = None
    if model.nkey:
        key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
        home = model.key_qpos[key if key >= 0 else 0].copy()
    damping, dry = [], []
    for b in range(1, model.nbody):
        parent = int(model.body_parentid[b])
        pb, pr, pp = owner[parent]
        r_local, p_local = quat_rot(model.body_quat[b]), model.body_pos[b].copy()
        nj = int(model.body_jntnum[b])
        if nj > 1:
            raise ModelFileError(f"{where}: body {model.body(b).name!r} has {nj} joints; one hinge per body here")
        if nj == 0:
            owner[b] = (pb, pr @ r_local, pr @ p_local + pp)
        else:
            if pb != len(bodies) - 1:
                raise ModelFileError(f"{where} is not a serial arm: body {model.body(b).name!r} branches off")
            j = int(model.body_jntadr[b])
            jpos = model.jnt_pos[j].copy()
            r_body = pr @ r_local
            lo, hi = (float(v) for v in model.jnt_range[j]) if model.jnt_limited[j] else (-math.inf, math.inf)
            joint = Joint(
                name=model.joint(j).name or f"joint{len(bodies) + 1}",
                position=tuple(pr @ p_local + pp + r_body @ jpos),  # type: ignore[arg-type]
                quat=_matrix_quat(r_body),
                axis=tuple(model.jnt_axis[j]),  # type: ignore[arg-type]
                limits=(lo, hi),
            )
            if pb >= 0:
                bodies[pb].bone_end = np.asarray(joint.position)
            bodies.append(_Body(joint))
            damping.append(float(model.dof_damping[model.jnt_dofadr[j]]))
            dry.append(float(model.dof_frictionloss[model.jnt_dofadr[j]]))
            owner[b] = (len(bodies) - 1, np.eye(3), -jpos)
            shift[len(bodies) - 1] = jpos
        ob, r, p = owner[b]
        if ob >= 0 and model.body_mass[b] > 0.0:
            r_in = r @ quat_rot(model.body_iquat[b])
            bodies[ob].parts.append(
                _Part(
                    float(model.body_mass[b]),
                    r @ model.body_ipos[b] + p,
                    r_in @ np.diag(model.body_inertia[b]) @ r_in.T,
                )
            )
    if not bodies:
        raise ModelFileError(f"{where} has no hinge joint")
    last = len(bodies) - 1
    ee = np.zeros(3)
    if tool_site is not None:
        s = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, tool_site)
        if s < 0:
            raise ModelFileError(f"{where}: no site named {tool_site!r}")
        ob, r, p = owner[int(model.site_bodyid[s])]
        if ob != last:
            raise ModelFileError(f"{where}: the site {tool_site!r} is not on the last moving body")
        ee = r @ model.site_pos[s] + p
        bodies[last].bone_end = ee
    if q_home is None and home is not None:
        q_home = tuple(float(v) for v in home)
    fv = tuple(damping) if viscous_friction is None else viscous_friction
    # frictionloss is MuJoCo's dry friction: the Coulomb level f_c (to_mjcf writes it from f_c).
    arm = _serial_arm(name or path.stem, bodies, [], ee, fv, q_home, source or where)
    return arm.with_friction(coulomb=tuple(dry))
