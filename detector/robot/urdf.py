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
from pathlib import Path

import numpy as np

from detector.exceptions import ModelFileError
from detector.robot.description import Joint, Mesh, SerialArm
from detector.robot.tree import Body, Part, axis_angle, matrix_quat, serial_arm

__all__ = ["load_urdf", "resolve_mesh_path", "package_directories"]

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

    bodies: list[Body] = []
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
                bodies[body].parts.append(Part(m, rot @ c + pos, r_body @ tensor @ r_body.T))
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
                        quat=matrix_quat(rot @ r_v),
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
                    r_o = r_o @ axis_angle(axis / np.linalg.norm(axis), value)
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
                quat=matrix_quat(rot @ r_o),
                axis=tuple(axis),  # type: ignore[arg-type]
                limits=(lower, upper),
                velocity_limit=velocity if velocity > 0.0 else math.inf,
                effort_limit=effort if effort > 0.0 else math.inf,
            )
            bodies.append(Body(joint))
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
    arm = serial_arm(
        name or root.get("name") or path.stem, bodies, ee, source=source or where, q_home=q_home, meshes=tuple(meshes)
    )
    return arm.with_friction(viscous_friction)
