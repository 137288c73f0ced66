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
- **Limits.** ``<limit lower upper velocity effort>`` become the joint's limits (a ``continuous`` joint,
  ``lower = upper = 0`` and a zero velocity or effort, which URDF uses for "unspecified", become no limit;
  ``lower > upper`` is refused). The effort limit clips the commanded torque.
- **Locked joints.** A prismatic joint that carries no moving joint (a finger), every joint below a branch
  of the chain (a gripper linkage) and every ``mimic`` joint whose leader is locked are locked at 0 (inside
  their range) or at ``mimic``'s ``multiplier * leader + offset``; the caller's ``locked`` add to these.
  A prismatic joint that carries the arm, or a ``mimic`` joint that would move, is refused.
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

An MJCF file is read by :mod:`detector.robot.mjcf_file`.
"""

from __future__ import annotations

import functools
import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from detector.exceptions import ModelFileError
from detector.robot.description import Joint, Mesh, ModelFile, SerialArm
from detector.robot.tree import Body, Part, axis_angle, check_locked_value, matrix_quat, serial_arm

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


def _limit(element: ET.Element | None, key: str, default: float, where: str = "") -> float:
    if element is None or element.get(key) is None:
        return default
    text = element.get(key)
    try:
        value = float(text)  # type: ignore[arg-type]
    except ValueError:
        raise ModelFileError(f"{where}: <{element.tag} {key}={text!r}> is not a number") from None
    if math.isnan(value):
        raise ModelFileError(f"{where}: <{element.tag} {key}={text!r}> is not a number")
    return value


def _axis(joint: ET.Element, where: str) -> np.ndarray:
    """The joint's unit ``<axis xyz>`` (x where absent); a zero or non-finite one is refused."""
    axis = _floats(joint.find("axis"), "xyz", "1 0 0", f"{where} <axis>")
    norm = float(np.linalg.norm(axis))
    if not (math.isfinite(norm) and norm > 0.0):
        raise ModelFileError(f"{where}: <axis xyz={' '.join(f'{v:g}' for v in axis)!r}> has no direction")
    return axis / norm


def _has_inertia(inertial: ET.Element, where: str) -> bool:
    t = inertial.find("inertia")
    return any(_limit(t, key, 0.0, where) != 0.0 for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"))


def _unique(elements: list[ET.Element], tag: str, where: str) -> dict[str, ET.Element]:
    """The elements by name; a missing or repeated name is refused."""
    out: dict[str, ET.Element] = {}
    for element in elements:
        name = element.get("name")
        if not name:
            raise ModelFileError(f"{where}: a <{tag}> has no name")
        if name in out:
            raise ModelFileError(f"{where}: two <{tag}> elements are named {name!r}")
        out[name] = element
    return out


class _Tree:
    """A URDF's links and joints, and which joints lie below which link."""

    def __init__(self, root: ET.Element, where: str) -> None:
        self.where = where
        self.links = _unique(root.findall("link"), "link", where)
        self.joints = _unique(root.findall("joint"), "joint", where)
        self.children: dict[str, list[ET.Element]] = {}
        child_links: set[str] = set()
        for name, j in self.joints.items():
            parent, child = j.find("parent"), j.find("child")
            if parent is None or child is None:
                raise ModelFileError(f"{where}: joint {name!r} lacks a <parent> or <child>")
            for end in (parent, child):
                if end.get("link") not in self.links:
                    raise ModelFileError(f"{where}: joint {name!r} names <{end.tag} link={end.get('link')!r}>, no link")
            if child.get("link") in child_links:
                raise ModelFileError(f"{where}: link {child.get('link')!r} is the child of two joints")
            self.children.setdefault(parent.get("link"), []).append(j)  # type: ignore[arg-type]
            child_links.add(child.get("link"))  # type: ignore[arg-type]
        roots = [n for n in self.links if n not in child_links]
        if len(roots) != 1:
            raise ModelFileError(f"{where}: a URDF tree has one root link, this one has {roots}")
        self.root = roots[0]
        below, stack = {self.root}, [self.root]
        while stack:  # one parent per link and one root: a link the root does not reach lies on a cycle
            for j in self.children.get(stack.pop(), []):
                below.add(self.child(j))
                stack.append(self.child(j))
        if len(below) != len(self.links):
            raise ModelFileError(f"{where}: links {sorted(set(self.links) - below)} form a cycle of joints")

    @staticmethod
    def child(joint: ET.Element) -> str:
        return joint.find("child").get("link")  # type: ignore[union-attr]

    def moving_below(self, link: str) -> list[ET.Element]:
        """Every joint that is not fixed in the subtree of ``link``."""
        out, stack = [], [link]
        while stack:
            for j in self.children.get(stack.pop(), []):
                if j.get("type") != "fixed":
                    out.append(j)
                stack.append(self.child(j))
        return out

    def range_of(self, joint: ET.Element) -> tuple[float, float]:
        """The joint's (lower, upper) [rad or m]; (-inf, inf) where none is given."""
        where = f"{self.where} joint {joint.get('name')}"
        lim = joint.find("limit")
        lower, upper = _limit(lim, "lower", -math.inf, where), _limit(lim, "upper", math.inf, where)
        if joint.get("type") == "continuous" or (lower == 0.0 and upper == 0.0):
            return -math.inf, math.inf  # URDF: no range given
        if lower > upper:
            raise ModelFileError(f"{where}: <limit lower={lower:g} upper={upper:g}> has its lower above its upper")
        if lower == upper:
            raise ModelFileError(
                f"{where}: <limit lower=upper={lower:g}> cannot move; lock it ([robot] locked) or give it a range"
            )
        return lower, upper


def _locks(tree: _Tree, user: Mapping[str, float]) -> tuple[dict[str, float], list[str]]:
    """The joints held fixed and at what: the user's, a finger's slide, a gripper below a branch, a mimic
    of a locked joint (module docstring), and notes on what was locked by default."""
    unknown = set(user) - set(tree.joints)
    if unknown:
        raise ModelFileError(f"{tree.where}: locked joints {sorted(unknown)} are not joints of the URDF")
    locked: dict[str, float] = {}
    link, chain, gripper = tree.root, 0, []
    while True:
        kids = [j for j in tree.children.get(link, []) if j.get("type") != "fixed" or tree.moving_below(tree.child(j))]
        if len(kids) > 1:
            if not chain:
                names = [j.get("name") for j in kids]
                raise ModelFileError(f"{tree.where} is not a serial arm: link {link!r} carries the joints {names}")
            gripper = [k for j in kids for k in [j, *tree.moving_below(tree.child(j))] if k.get("type") != "fixed"]
            break
        if not kids:
            break
        j = kids[0]
        name, kind, link = j.get("name"), j.get("type"), tree.child(j)
        if kind == "fixed" or name in user or j.find("mimic") is not None:
            continue
        if kind in _REVOLUTE:
            chain += 1
        elif kind == "prismatic" and not tree.moving_below(link):
            locked[name] = float(np.clip(0.0, *tree.range_of(j)))  # type: ignore[index]
        elif kind == "prismatic":
            below = [k.get("name") for k in tree.moving_below(link)]
            raise ModelFileError(
                f"{tree.where}: joint {name!r} is prismatic and carries the joints {below}; only revolute joints move "
                "the arm here: lock it ([robot] locked)"
            )
        elif kind is None:
            raise ModelFileError(f"{tree.where}: joint {name!r} has no type")
        else:
            raise ModelFileError(f"{tree.where}: joint {name!r} is {kind}; only revolute joints move the arm here")
    for j in gripper:
        if j.get("name") not in user and j.find("mimic") is None:
            locked[j.get("name")] = float(np.clip(0.0, *tree.range_of(j)))  # type: ignore[index]
    locked.update(user)
    _lock_mimics(tree, locked)
    _check_locked(tree, locked)
    notes = []
    if locked:
        held = ", ".join(f"{k} = {v:g}" for k, v in locked.items())
        notes.append(f"locked {len(locked)} joint(s) (fingers, a gripper, mimics and the chosen ones): {held}")
    return locked, notes


def _lock_mimics(tree: _Tree, locked: dict[str, float]) -> None:
    """A ``mimic`` joint follows its leader: locked where the leader is, refused where it would move."""
    for name, j in tree.joints.items():
        mimic = j.find("mimic")
        if mimic is None or name in locked:
            continue
        leader = mimic.get("joint")
        where = f"{tree.where} joint {name}"
        if leader not in locked:
            raise ModelFileError(
                f"{where}: <mimic joint={leader!r}> couples it to a joint that moves; the analytic model has no "
                "coupled joints: lock both ([robot] locked)"
            )
        locked[name] = _limit(mimic, "multiplier", 1.0, where) * locked[leader] + _limit(mimic, "offset", 0.0, where)


def _check_locked(tree: _Tree, locked: Mapping[str, float]) -> None:
    for name, value in locked.items():
        check_locked_value(tree.where, name, value, *tree.range_of(tree.joints[name]))


def load_urdf(
    path: str | Path,
    *,
    name: str | None = None,
    locked: Mapping[str, float] | None = None,
    tool_frame: str | None = None,
    viscous_friction: tuple[float, ...] | float = 0.0,
    armature: tuple[float, ...] | float = 0.0,
    q_home: tuple[float, ...] | None = None,
    source: str | None = None,
) -> SerialArm:
    """A :class:`SerialArm` from a serial URDF with revolute joints (the module docstring says how).

    Args:
        path: the ``.urdf`` file.
        name: the arm's name (default: the URDF's ``<robot name>``).
        locked: joints held fixed at a position [rad or m], added to those locked by default (a finger's
            slide, a gripper: module docstring).
        tool_frame: a URDF link fixed to the last moving link whose origin is the ``ee`` point (``tool0``);
            None: the last moving link's origin.
        viscous_friction: f_v per joint [N m s/rad] (eq. 2.2), or one for all; the URDF's damping is not used.
        armature: I_a per joint [kg m^2], or one for all (a URDF has none).
        q_home: the initial configuration [rad]; default: 0 clipped into each joint's limits.
        source: what the description is, for the user (default: the file's path).

    Raises:
        ModelFileError: a file that is not a URDF, or not a serial chain of revolute joints, a moving link
            with no mass, an unknown ``locked`` or ``tool_frame`` name, a malformed number; each in one line
            naming the file and the element.
    """
    path = Path(path)
    where = str(path)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ModelFileError(f"cannot read the URDF {where}: {exc}") from exc
    if root.tag != "robot":
        raise ModelFileError(f"{where} is not a URDF: its root element is <{root.tag}>, not <robot>")
    tree = _Tree(root, where)
    held, notes = _locks(tree, dict(locked or {}))
    build = _Builder(tree, held, path.parent)
    build.add_link(tree.root, -1, np.eye(3), np.zeros(3))
    if not build.bodies:
        raise ModelFileError(f"{where} has no revolute joint")
    ee = build.tool_point(tool_frame)
    missing = [m.path for m in build.meshes if not Path(m.path).is_file()]
    if missing:
        notes.append(f"{len(missing)} mesh file(s) not found (the recording draws lines there), e.g. {missing[0]}")
    mf = ModelFile(os.path.abspath(path), locked=tuple(sorted(held.items())), tool_site=tool_frame, kind="urdf")
    arm = serial_arm(
        name or root.get("name") or path.stem,
        build.bodies,
        ee,
        source=source or where,
        q_home=q_home,
        meshes=tuple(build.meshes),
        model_file=mf,
        notes=tuple(notes),
    )
    return arm.with_friction(viscous_friction).with_armature(armature)


class _Builder:
    """Walks a URDF's tree from the root and collects the moving bodies, their parts and the meshes."""

    def __init__(self, tree: _Tree, locked: Mapping[str, float], base_dir: Path) -> None:
        self.tree, self.locked, self.base_dir = tree, locked, base_dir
        self.where = tree.where
        self.bodies: list[Body] = []
        self.meshes: list[Mesh] = []
        self.frames: dict[str, tuple[int, np.ndarray, np.ndarray]] = {}  # link -> (body, R, p) in that body

    def add_link(self, link_name: str, body: int, rot: np.ndarray, pos: np.ndarray) -> None:
        """A link in the frame (R, p) of moving body ``body`` (-1: the base): its parts and meshes, then its
        fixed and locked children (into the same body), then its moving child (a body of its own)."""
        self.frames[link_name] = (body, rot, pos)
        link = self.tree.links.get(link_name)
        if link is None:
            raise ModelFileError(f"{self.where}: a joint names the link {link_name!r}, which is not defined")
        if body >= 0:
            self.bodies[body].urdf_links.append(link_name)
            part = self._part(link, link_name, rot, pos)
            if part is not None:
                self.bodies[body].parts.append(part)
        self._meshes(link, link_name, body, rot, pos)
        moving = None
        for j in self.tree.children.get(link_name, []):
            jname, jtype = j.get("name"), j.get("type")
            r_o, p_o = _origin(j, f"{self.where} joint {jname}")
            if jtype in _REVOLUTE and jname not in self.locked:
                moving = j
                continue
            if jname in self.locked:
                r_o, p_o = self._locked_offset(j, r_o, p_o)
            self.add_link(self.tree.child(j), body, rot @ r_o, rot @ p_o + pos)
        if moving is not None:
            self._moving(moving, body, rot, pos)

    def _part(self, link: ET.Element, link_name: str, rot: np.ndarray, pos: np.ndarray) -> Part | None:
        """The link's ``<inertial>`` in the body's frame, or None where it has no mass."""
        inertial = link.find("inertial")
        if inertial is None:
            return None
        where = f"{self.where} link {link_name} <inertial>"
        m = _limit(inertial.find("mass"), "value", 0.0, where)
        if not math.isfinite(m):
            raise ModelFileError(f"{where}: a mass of {m:g} kg")
        if m < 0.0 or (m == 0.0 and inertial.find("inertia") is not None and _has_inertia(inertial, where)):
            raise ModelFileError(f"{where}: a mass of {m:g} kg{' with a rotational inertia' if m == 0 else ''}")
        if m == 0.0:
            return None
        if inertial.find("inertia") is None:
            raise ModelFileError(f"{where}: a mass of {m:g} kg and no <inertia>")
        r_in, c = _origin(inertial, where)
        t = inertial.find("inertia")
        k = {key: _limit(t, key, 0.0, where) for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        tensor = np.array(
            [[k["ixx"], k["ixy"], k["ixz"]], [k["ixy"], k["iyy"], k["iyz"]], [k["ixz"], k["iyz"], k["izz"]]]
        )
        moments = np.linalg.eigvalsh(tensor)  # ascending
        tol = 1e-9 * max(float(moments[-1]), 1e-12)
        if moments[0] < -tol or moments[0] + moments[1] < moments[2] - tol:
            raise ModelFileError(
                f"{where}: principal moments {', '.join(f'{v:.3g}' for v in moments)} kg m^2 are no body's "
                "(each >= 0, any two adding up to at least the third)"
            )
        r_body = rot @ r_in  # inertial frame -> body frame
        return Part(m, rot @ c + pos, r_body @ tensor @ r_body.T)

    def _meshes(self, link: ET.Element, link_name: str, body: int, rot: np.ndarray, pos: np.ndarray) -> None:
        for kind in ("visual", "collision"):
            for element in link.findall(kind):
                mesh = element.find("geometry/mesh")
                if mesh is None or mesh.get("filename") is None:
                    continue
                r_v, p_v = _origin(element, f"{self.where} link {link_name} <{kind}>")
                self.meshes.append(
                    Mesh(
                        link=body,
                        path=resolve_mesh_path(mesh.get("filename"), self.base_dir),  # type: ignore[arg-type]
                        position=tuple(rot @ p_v + pos),  # type: ignore[arg-type]
                        quat=matrix_quat(rot @ r_v),
                        scale=tuple(_floats(mesh, "scale", "1 1 1", self.where)),  # type: ignore[arg-type]
                        kind=kind,
                    )
                )

    def _locked_offset(self, j: ET.Element, r_o: np.ndarray, p_o: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A locked joint's placement with its motion at the locked value folded in."""
        jname, jtype = j.get("name"), j.get("type")
        axis = _axis(j, f"{self.where} joint {jname}")
        value = float(self.locked[jname])  # type: ignore[index]
        if jtype in _REVOLUTE:
            return r_o @ axis_angle(axis, value), p_o
        if jtype == "prismatic":
            return r_o, p_o + r_o @ (value * axis)
        raise ModelFileError(f"{self.where}: joint {jname!r} of type {jtype!r} cannot be locked")

    def _moving(self, j: ET.Element, body: int, rot: np.ndarray, pos: np.ndarray) -> None:
        jname = j.get("name")
        where = f"{self.where} joint {jname}"
        r_o, p_o = _origin(j, where)
        axis = _axis(j, where)
        if body >= 0:
            self.bodies[body].bone_end = rot @ p_o + pos
        lim = j.find("limit")
        velocity, effort = _limit(lim, "velocity", math.inf, where), _limit(lim, "effort", math.inf, where)
        for key, value in (("velocity", velocity), ("effort", effort)):
            if value < 0.0:
                raise ModelFileError(f"{where}: <limit {key}={value:g}> is negative; a limit is a magnitude")
        joint = Joint(
            name=jname,  # type: ignore[arg-type]
            position=tuple(rot @ p_o + pos),  # type: ignore[arg-type]
            quat=matrix_quat(rot @ r_o),
            axis=tuple(axis),  # type: ignore[arg-type]
            limits=self.tree.range_of(j),
            velocity_limit=velocity if velocity > 0.0 else math.inf,
            effort_limit=effort if effort > 0.0 else math.inf,
        )
        self.bodies.append(Body(joint))
        self.add_link(self.tree.child(j), len(self.bodies) - 1, np.eye(3), np.zeros(3))

    def tool_point(self, tool_frame: str | None) -> np.ndarray:
        """The ``ee`` point in the last body's frame: the tool frame's origin, else the last joint's."""
        if tool_frame is None:
            return np.zeros(3)
        if tool_frame not in self.frames:
            raise ModelFileError(f"{self.where}: the tool frame {tool_frame!r} is not a link of the URDF")
        body, _, ee = self.frames[tool_frame]
        if body != len(self.bodies) - 1:
            raise ModelFileError(f"{self.where}: the tool frame {tool_frame!r} is not fixed to the last moving link")
        self.bodies[-1].bone_end = ee
        return ee
