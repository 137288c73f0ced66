r"""A user's MJCF file as the simulated arm: the file itself, and what the testbed must change, said.

MuJoCo's ``MjSpec`` reads the file (its defaults, ``<include>``, meshes, angle units and frames are
MuJoCo's own business) and the testbed edits that spec, never the file:

- **The chain.** From the world down, the bodies whose subtree holds a joint form one chain of hinges.
  Where the chain branches (a gripper linkage off the last link, as in Menagerie's ``xarm7.xml``), every
  joint below the branch is *locked*; so is a slide joint that carries no other joint (a finger), and any
  joint the user locks (``[robot] locked``). A locked joint is removed and its body fixed where the joint
  held it: a hinge at ``p`` about the unit axis ``a`` by ``theta = value - ref`` turns the body's frame into
  ``T Trans(p) Rot(a, theta) Trans(-p)``, a slide moves it by ``a (value - ref)``. The locked bodies join
  the link that carries them (:mod:`detector.robot.tree` merges their inertia). Values: the user's, else
  the file's ``home`` keyframe, else the joint's reference.
- **Couplings of locked joints** (a gripper's tendons and equality constraints, the actuators that drive
  them) are deleted: with every joint they couple locked, they can exert nothing. Any coupling that
  reaches a moving joint of the chain is refused.
- **Actuators** of the chain's joints give way to torque motors (``gear = 1``): the computed-torque
  controller commands joint torques. Each joint's effort limit is the file's, ``forcerange`` times
  ``|gear|`` of its actuator, or its ``actuatorfrcrange``, the smaller where both are given; the motor's
  ``ctrlrange`` clips the command there. An actuator's own ``armature`` and ``damping`` (MuJoCo 4) belong to
  the drive and move to its joint, times ``gear^2``.
- **Sensors** are replaced by the testbed's (joint position, velocity and the motor's force of each
  joint: the readings a torque-controlled arm gives); keyframes by the ``home`` pose of the chain; sites
  ``testbed/<point>`` mark the contact points. Everything else stays: inertias, armature, damping,
  friction loss, joint ranges (acting), collision geometry and contacts, meshes, the timestep and the
  integrator (unless the scenario sets them, :class:`~detector.robot.description.ModelFile`).

What the testbed cannot honour is refused in one line naming the element: a free or ball joint, a slide
joint that carries the arm, a body with two joints, a tendon, equality or actuator reaching the moving
chain other than a joint actuator, a spring on a moving joint (``stiffness``), a hinge with a ``ref``, gravity
compensation (``gravcomp``), gravity not along -z, flexes and plugins.

The arm's description (:func:`read_mjcf`) is read from the compiled simulation model, so that the
analytic model and the simulated arm come from one compiled model: each joint's body frame is the MuJoCo
body's moved to the joint's position (its axis then passes through the origin).
"""

from __future__ import annotations

import copy
import functools
import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import mujoco
import numpy as np

from detector.exceptions import ModelFileError
from detector.robot.description import ContactPoint, Joint, ModelFile, SerialArm
from detector.robot.tree import Body, Part, axis_angle, check_locked_value, matrix_quat, serial_arm

__all__ = [
    "SITE_PREFIX",
    "INTEGRATORS",
    "load_mjcf",
    "read_mjcf",
    "simulation_spec",
    "simulation_model",
    "site_name",
]

SITE_PREFIX = "testbed/"
"""Prefix of the names of every element the testbed adds to a user's file (sites, sensors, motors)."""

INTEGRATORS = {
    "Euler": mujoco.mjtIntegrator.mjINT_EULER,
    "RK4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}
"""MuJoCo's integrators by their MJCF names."""

_HINGE, _SLIDE = mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE
_JOINT_KIND = {
    mujoco.mjtJoint.mjJNT_FREE: "a free joint",
    mujoco.mjtJoint.mjJNT_BALL: "a ball joint",
}


def site_name(point: str) -> str:
    """The name of the site the testbed adds to a user's file for the contact point ``point``."""
    return SITE_PREFIX + point


@dataclass
class _Chain:
    """What the testbed makes of a file's tree (ids of the file as compiled)."""

    joints: list[int]  # the moving hinges, base out
    locked: dict[int, float]  # locked joint -> its position [rad or m]
    link: np.ndarray  # per body: the chain link it moves with (-1: fixed to the world)
    notes: list[str] = field(default_factory=list)


# ---------------------------------------------------------------- reading and compiling
def _spec_of(path: Path) -> mujoco.MjSpec:
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except (ValueError, OSError) as exc:  # a parse error, a missing include or mesh, an unknown attribute
        raise ModelFileError(f"MuJoCo cannot read {path}: {_one_line(exc)}") from exc
    _name_everything(spec)
    return spec


def _compile(spec: mujoco.MjSpec, where: str) -> mujoco.MjModel:
    try:
        return spec.compile()
    except ValueError as exc:
        raise ModelFileError(f"MuJoCo cannot compile {where}: {_one_line(exc)}") from exc


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def _name_everything(spec: mujoco.MjSpec) -> None:
    """Give the unnamed bodies, joints, tendons, equalities and actuators a name, so that the compiled
    model and the spec can be matched by name (and the errors can name them)."""
    for kind, items in (
        ("body", spec.bodies),
        ("joint", spec.joints),
        ("tendon", spec.tendons),
        ("equality", spec.equalities),
    ):
        for i, item in enumerate(items):
            if not item.name:
                item.name = f"{SITE_PREFIX}{kind}{i}"


def _name(model: mujoco.MjModel, obj: mujoco.mjtObj, i: int) -> str:
    return mujoco.mj_id2name(model, obj, i) or f"#{i}"


def _joint(model: mujoco.MjModel, j: int) -> str:
    return _name(model, mujoco.mjtObj.mjOBJ_JOINT, j)


def _body(model: mujoco.MjModel, b: int) -> str:
    return _name(model, mujoco.mjtObj.mjOBJ_BODY, b)


# ---------------------------------------------------------------- what cannot be honoured
def _refuse_unsupported(model: mujoco.MjModel, where: str) -> None:
    """One line for the first element of the file the testbed cannot simulate faithfully."""
    for j in range(model.njnt):
        kind = _JOINT_KIND.get(int(model.jnt_type[j]))
        if kind:
            raise ModelFileError(
                f"{where}: joint {_joint(model, j)!r} of body {_body(model, int(model.jnt_bodyid[j]))!r} is {kind}; "
                "the testbed simulates a fixed-base arm of hinge joints"
            )
    for b in range(1, model.nbody):
        if model.body_gravcomp[b] != 0.0 and model.body_weldid[b] != 0:  # on a body that moves
            raise ModelFileError(
                f"{where}: body {_body(model, b)!r} has gravcomp={model.body_gravcomp[b]:g}, a gravity compensation "
                "no analytic model of the testbed has: remove it from the file"
            )
    g = np.asarray(model.opt.gravity, dtype=float)
    if abs(g[0]) > 0.0 or abs(g[1]) > 0.0 or g[2] > 0.0:
        raise ModelFileError(f"{where}: <option gravity> = {g.tolist()} does not point along -z, as the testbed's does")
    flags = int(model.opt.disableflags)
    for bit, what in (
        (mujoco.mjtDisableBit.mjDSBL_ACTUATION, "actuation"),
        (mujoco.mjtDisableBit.mjDSBL_CONSTRAINT, "constraint"),
        (mujoco.mjtDisableBit.mjDSBL_DAMPER, "damper"),
        (mujoco.mjtDisableBit.mjDSBL_GRAVITY, "gravity"),
        (mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS, "frictionloss"),
        (mujoco.mjtDisableBit.mjDSBL_CLAMPCTRL, "clampctrl"),
        (getattr(mujoco.mjtDisableBit, "mjDSBL_SENSOR", 0), "sensor"),
    ):
        if int(bit) and flags & int(bit):
            raise ModelFileError(
                f'{where}: <option><flag {what}="disable"/> switches off part of what the testbed '
                "simulates or reads: remove the flag"
            )
    fluid = {"density": float(model.opt.density), "viscosity": float(model.opt.viscosity)}
    fluid["wind"] = float(np.linalg.norm(model.opt.wind))
    for key, value in fluid.items():
        if value != 0.0:
            raise ModelFileError(
                f"{where}: <option {key}> = {value:g} gives the arm fluid forces no analytic model of the testbed "
                "has: remove it from the file"
            )
    if getattr(model.opt, "disableactuator", 0):
        raise ModelFileError(f"{where}: <option actuatorgroupdisable> switches actuators off; remove it")
    if getattr(model, "nflex", 0):
        raise ModelFileError(f"{where}: the file has a flex (a deformable body), which the testbed cannot simulate")
    if getattr(model, "nplugin", 0):
        raise ModelFileError(f"{where}: the file uses an engine plugin, which the testbed cannot simulate")


# ---------------------------------------------------------------- the chain
def _children(model: mujoco.MjModel) -> list[list[int]]:
    kids: list[list[int]] = [[] for _ in range(model.nbody)]
    for b in range(1, model.nbody):
        kids[int(model.body_parentid[b])].append(b)
    return kids


def _subtree_joints(model: mujoco.MjModel, kids: list[list[int]], b: int) -> list[int]:
    out, stack = [], [b]
    while stack:
        c = stack.pop()
        adr, num = int(model.body_jntadr[c]), int(model.body_jntnum[c])
        out.extend(range(adr, adr + num))
        stack.extend(kids[c])
    return sorted(out)


def _find_chain(model: mujoco.MjModel, where: str, user_locked: dict[str, float], home: np.ndarray) -> _Chain:
    """Walk the tree from the world: one moving subtree at each step is the chain; a branch below the first
    joint is a gripper (locked whole); a slide carrying no joint is a finger (locked)."""
    kids = _children(model)
    chain: list[int] = []
    locked: dict[int, float] = {}
    gripper: list[int] = []
    current = 0
    while True:
        moving = [c for c in kids[current] if _subtree_joints(model, kids, c)]
        if not moving:
            break
        if len(moving) > 1:
            if not chain:
                names = ", ".join(repr(_body(model, c)) for c in moving)
                raise ModelFileError(
                    f"{where} is not one serial arm: bodies {names} each carry joints; the testbed simulates one arm"
                )
            gripper = [j for c in moving for j in _subtree_joints(model, kids, c)]
            break
        current = moving[0]
        num = int(model.body_jntnum[current])
        if num == 0:
            continue
        if num > 1:
            raise ModelFileError(
                f"{where}: body {_body(model, current)!r} has {num} joints; the testbed needs one hinge per body"
            )
        j = int(model.body_jntadr[current])
        name = _joint(model, j)
        below = [k for k in _subtree_joints(model, kids, current) if k != j]
        if name in user_locked:
            locked[j] = user_locked[name]
        elif model.jnt_type[j] == _HINGE:
            chain.append(j)
        elif below:
            raise ModelFileError(
                f"{where}: joint {name!r} is a slide and carries the joints {[_joint(model, k) for k in below]}; only "
                "hinges move the arm here: lock it ([robot] locked) or make it a hinge"
            )
        else:
            locked[j] = _rest(model, home, j)
    if not chain:
        raise ModelFileError(f"{where} has no hinge joint left to move the arm")
    for j in gripper:
        name = _joint(model, j)
        locked[j] = user_locked[name] if name in user_locked else _rest(model, home, j)
    for name in user_locked:
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) < 0:
            raise ModelFileError(f"{where}: the locked joint {name!r} is not a joint of the file")
    _check_locked_values(model, where, locked)
    return _Chain(chain, locked, _links_of_bodies(model, kids, chain), _lock_notes(model, chain, locked, gripper))


def _rest(model: mujoco.MjModel, home: np.ndarray, j: int) -> float:
    """Where a joint is locked unless the user says: its home value, inside its range."""
    value = float(home[int(model.jnt_qposadr[j])])
    return float(np.clip(value, *model.jnt_range[j])) if model.jnt_limited[j] else value


def _check_locked_values(model: mujoco.MjModel, where: str, locked: dict[int, float]) -> None:
    for j, value in locked.items():
        lo, hi = (float(v) for v in model.jnt_range[j]) if model.jnt_limited[j] else (-math.inf, math.inf)
        check_locked_value(where, _joint(model, j), value, lo, hi)


def _links_of_bodies(model: mujoco.MjModel, kids: list[list[int]], chain: list[int]) -> np.ndarray:
    """For every body, the chain link it moves with: the last chain joint on its path from the world."""
    of_joint = {j: k for k, j in enumerate(chain)}
    link = np.full(model.nbody, -1, dtype=int)
    for b in range(1, model.nbody):  # parents come before their children
        own = int(model.body_jntadr[b]) if model.body_jntnum[b] else -1
        link[b] = of_joint[own] if own in of_joint else link[int(model.body_parentid[b])]
    return link


def _lock_notes(model: mujoco.MjModel, chain: list[int], locked: dict[int, float], gripper: list[int]) -> list[str]:
    if not locked:
        return []
    names = ", ".join(f"{_joint(model, j)} = {v:g}" for j, v in sorted(locked.items()))
    what = f" ({len(gripper)} of them a gripper's, branching off {_body(model, int(model.jnt_bodyid[chain[-1]]))!r})"
    return [f"locked {len(locked)} joint(s){what if gripper else ''}: {names}"]


# ---------------------------------------------------------------- couplings of locked joints
@dataclass
class _Couplings:
    """What to delete with the locked joints, and each chain joint's actuator (file ids)."""

    tendons: list[int] = field(default_factory=list)
    equalities: list[int] = field(default_factory=list)
    actuators: list[int] = field(default_factory=list)  # of locked joints or moot tendons: deleted
    drive: dict[int, int] = field(default_factory=dict)  # chain joint -> its actuator: replaced


def _tendon_moot(model: mujoco.MjModel, chain: _Chain, t: int) -> bool:
    """Whether tendon t can pull on nothing: every joint it wraps is locked and every site or geom it passes
    lies on bodies that move as one link."""
    links = set()
    for w in range(int(model.tendon_adr[t]), int(model.tendon_adr[t] + model.tendon_num[t])):
        kind, obj = int(model.wrap_type[w]), int(model.wrap_objid[w])
        if kind == mujoco.mjtWrap.mjWRAP_JOINT:
            if obj not in chain.locked:
                return False
        elif kind == mujoco.mjtWrap.mjWRAP_SITE:
            links.add(int(chain.link[model.site_bodyid[obj]]))
        elif kind in (mujoco.mjtWrap.mjWRAP_SPHERE, mujoco.mjtWrap.mjWRAP_CYLINDER):
            links.add(int(chain.link[model.geom_bodyid[obj]]))
    return len(links) <= 1


def _body_of(model: mujoco.MjModel, objtype: int, obj: int) -> int:
    if obj < 0:
        return 0
    return int(model.site_bodyid[obj]) if objtype == mujoco.mjtObj.mjOBJ_SITE else obj


def _equality_moot(model: mujoco.MjModel, chain: _Chain, moot_tendons: set[int], e: int) -> bool:
    kind, a, b = int(model.eq_type[e]), int(model.eq_obj1id[e]), int(model.eq_obj2id[e])
    if kind == mujoco.mjtEq.mjEQ_JOINT:
        return all(j < 0 or j in chain.locked for j in (a, b))
    if kind == mujoco.mjtEq.mjEQ_TENDON:
        return all(t < 0 or t in moot_tendons for t in (a, b))
    if kind in (mujoco.mjtEq.mjEQ_CONNECT, mujoco.mjtEq.mjEQ_WELD):
        objtypes = getattr(model, "eq_objtype", None)  # sites as well as bodies since MuJoCo 3.2
        objtype = int(objtypes[e]) if objtypes is not None else int(mujoco.mjtObj.mjOBJ_BODY)
        return chain.link[_body_of(model, objtype, a)] == chain.link[_body_of(model, objtype, b)]
    return False


def _couplings(model: mujoco.MjModel, where: str, chain: _Chain) -> _Couplings:
    """Sort the file's tendons, equalities and actuators: moot with the locked joints (deleted), a chain
    joint's drive (replaced), or refused."""
    out = _Couplings()
    for t in range(model.ntendon):
        if not _tendon_moot(model, chain, t):
            raise ModelFileError(
                f"{where}: tendon {_name(model, mujoco.mjtObj.mjOBJ_TENDON, t)!r} couples moving joints of the "
                "arm, which the analytic model has no term for"
            )
        out.tendons.append(t)
    moot_tendons = set(out.tendons)
    for e in range(model.neq):
        if not _equality_moot(model, chain, moot_tendons, e):
            raise ModelFileError(
                f"{where}: equality {_name(model, mujoco.mjtObj.mjOBJ_EQUALITY, e)!r} constrains the moving arm, "
                "which the analytic model has no term for"
            )
        out.equalities.append(e)
    chain_joints = set(chain.joints)
    for a in range(model.nu):
        kind, target = int(model.actuator_trntype[a]), int(model.actuator_trnid[a, 0])
        name = _name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a)
        on_joint = kind in (mujoco.mjtTrn.mjTRN_JOINT, mujoco.mjtTrn.mjTRN_JOINTINPARENT)
        if on_joint and target in chain_joints:
            if target in out.drive:
                other = _name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, out.drive[target])
                raise ModelFileError(
                    f"{where}: joint {_joint(model, target)!r} has two actuators ({other!r} "
                    f"and {name!r}); the testbed replaces one drive per joint"
                )
            out.drive[target] = a
        elif (on_joint and target in chain.locked) or (kind == mujoco.mjtTrn.mjTRN_TENDON and target in moot_tendons):
            out.actuators.append(a)
        else:
            how = mujoco.mjtTrn(kind).name.removeprefix("mjTRN_").lower()
            raise ModelFileError(
                f"{where}: actuator {name!r} acts on the moving arm through a {how} "
                "transmission; the testbed drives each joint with its own torque"
            )
    return out


def _refuse_joint_terms(model: mujoco.MjModel, where: str, chain: _Chain) -> None:
    """A moving joint's spring, reference angle or nonlinear damping: terms the analytic model has not."""
    for j in chain.joints:
        name, dof = _joint(model, j), int(model.jnt_dofadr[j])
        if model.jnt_stiffness[j] != 0.0 or np.any(getattr(model, "jnt_stiffnesspoly", np.zeros((model.njnt, 1)))[j]):
            raise ModelFileError(
                f"{where}: joint {name!r} has a spring (stiffness), which the analytic model has no term for"
            )
        if model.qpos0[int(model.jnt_qposadr[j])] != 0.0:
            raise ModelFileError(
                f"{where}: joint {name!r} has ref={model.qpos0[int(model.jnt_qposadr[j])]:g}; the testbed's joint "
                "angle is measured from the body's pose in the file (ref = 0)"
            )
        if np.any(getattr(model, "dof_dampingpoly", np.zeros((model.nv, 1)))[dof]):
            raise ModelFileError(f"{where}: joint {name!r} has a nonlinear damping polynomial (dampingpoly)")


# ---------------------------------------------------------------- the drives
@dataclass(frozen=True)
class _Drive:
    """A chain joint's effort limit [N m] and what its actuator adds to the joint (gear^2 times its own)."""

    effort: float
    armature: float
    damping: float
    note: str


def _torque_gain(model: mujoco.MjModel, a: int) -> float | None:
    """The gain of an actuator whose force is gain x ctrl (a motor: fixed gain, no bias, no activation),
    or None for any other (a position servo's ctrlrange is a range of positions, not of torques)."""
    direct = (
        model.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
        and model.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE
        and model.actuator_dyntype[a] == mujoco.mjtDyn.mjDYN_NONE
    )
    return abs(float(model.actuator_gainprm[a, 0])) if direct else None


def _drive(model: mujoco.MjModel, where: str, j: int, a: int | None) -> _Drive:
    name = _joint(model, j)
    limits, sources = [], []
    armature = damping = 0.0
    if a is not None:
        gear = abs(float(model.actuator_gear[a, 0]))
        named = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a)
        named = repr(named) if named else "its actuator"
        if model.actuator_forcelimited[a]:
            lo, hi = (gear * float(v) for v in model.actuator_forcerange[a])
            limits.append(min(-lo, hi))
            sources.append(f"forcerange x gear of {named}")
        torque = _torque_gain(model, a)
        if torque is not None and model.actuator_ctrllimited[a]:
            # A direct torque actuator's force is gain x ctrl, and MuJoCo clips ctrl to ctrlrange.
            lo, hi = (gear * torque * float(v) for v in model.actuator_ctrlrange[a])
            limits.append(min(-lo, hi))
            sources.append(f"ctrlrange x gain x gear of {named}")
        armature = gear**2 * float(getattr(model, "actuator_armature", np.zeros(model.nu))[a])
        damping = gear**2 * float(getattr(model, "actuator_damping", np.zeros(model.nu))[a])
        if np.any(getattr(model, "actuator_dampingpoly", np.zeros((model.nu, 1)))[a]):
            raise ModelFileError(f"{where}: the actuator of joint {name!r} has a nonlinear damping polynomial")
    if model.jnt_actfrclimited[j]:
        lo, hi = (float(v) for v in model.jnt_actfrcrange[j])
        limits.append(min(-lo, hi))
        sources.append("actuatorfrcrange")
    effort = min(limits) if limits else math.inf
    if not effort > 0.0:
        raise ModelFileError(
            f"{where}: joint {name!r} cannot be driven both ways ({' and '.join(sources)} leave it no torque "
            "of one sign): it could not follow a path"
        )
    source = " and ".join(sources) if sources else "none in the file"
    return _Drive(effort, armature, damping, f"{name}: {effort:.4g} N m ({source})")


# ---------------------------------------------------------------- editing the spec
@dataclass(frozen=True)
class _Plan:
    """The analysis of a file: its chain (names, base out), each joint's drive, the home pose, the notes."""

    joints: tuple[str, ...]
    locked: tuple[tuple[str, float], ...]  # every joint locked, the file's gripper's and the user's
    shifts: tuple[tuple[float, float, float], ...]  # each joint's position in its MuJoCo body [m]
    drives: tuple[_Drive, ...]
    q_home: tuple[float, ...] | None
    notes: tuple[str, ...]
    timestep_s: float
    integrator: str


def _local_frame(spec: mujoco.MjSpec, body: mujoco.MjsBody) -> tuple[np.ndarray, np.ndarray]:
    """A body's position and orientation quaternion in its parent (or frame), as the file gives them."""
    if body.alt.type == mujoco.mjtOrientation.mjORIENTATION_QUAT:
        quat = np.array(body.quat, dtype=float)
    else:
        quat = np.array(spec.resolve_orientation(spec.compiler.degree, spec.compiler.eulerseq, body.alt))
    return np.array(body.pos, dtype=float), quat / np.linalg.norm(quat)


def _lock(spec: mujoco.MjSpec, model: mujoco.MjModel, j: int, value: float) -> None:
    """Fix joint j's body where the joint at ``value`` holds it (module docstring), and delete the joint."""
    js = spec.joint(_joint(model, j))
    body = js.parent
    pos, quat = _local_frame(spec, body)
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, quat)
    rot = rot.reshape(3, 3)
    axis = np.asarray(model.jnt_axis[j], dtype=float)
    offset = value - float(model.qpos0[int(model.jnt_qposadr[j])])
    if model.jnt_type[j] == _HINGE:
        p = np.asarray(model.jnt_pos[j], dtype=float)
        turn = axis_angle(axis, offset)
        pos = pos + rot @ (p - turn @ p)
        dq = np.zeros(4)
        mujoco.mju_axisAngle2Quat(dq, axis, offset)
        out = np.zeros(4)
        mujoco.mju_mulQuat(out, quat, dq)
        quat = out
    else:
        pos = pos + rot @ (axis * offset)
    body.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
    body.pos, body.quat = pos, quat
    spec.delete(js)


def _add_damping(js: mujoco.MjsJoint, value: float) -> None:
    if isinstance(js.damping, np.ndarray):  # MuJoCo 4: a polynomial, its first coefficient linear
        damping = js.damping.copy()
        damping[0] += value
        js.damping = damping
    else:
        js.damping = float(js.damping) + value


def _edit(
    spec: mujoco.MjSpec, model: mujoco.MjModel, chain: _Chain, couplings: _Couplings, drives: list[_Drive]
) -> None:
    """The spec the testbed simulates: locked joints fixed, their couplings gone, every actuator a torque
    motor on its joint, the testbed's sensors (q, qd, tau of each joint, then the number of contacts)."""
    for e in sorted(couplings.equalities, reverse=True):
        spec.delete(spec.equality(_name(model, mujoco.mjtObj.mjOBJ_EQUALITY, e)))
    for a in list(spec.actuators):
        spec.delete(a)
    for t in sorted(couplings.tendons, reverse=True):
        spec.delete(spec.tendon(_name(model, mujoco.mjtObj.mjOBJ_TENDON, t)))
    for s in list(spec.sensors):
        spec.delete(s)
    for k in list(spec.keys):
        spec.delete(k)
    for j, value in chain.locked.items():
        _lock(spec, model, j, value)
    names = [_joint(model, j) for j in chain.joints]
    for k, (name, drive) in enumerate(zip(names, drives, strict=True)):
        js = spec.joint(name)
        js.armature = float(js.armature) + drive.armature
        if drive.damping:
            _add_damping(js, drive.damping)
        motor = spec.add_actuator(name=f"{SITE_PREFIX}motor{k + 1}", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        _plain_motor(motor)
        motor.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE
        finite = math.isfinite(drive.effort)
        motor.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE if finite else mujoco.mjtLimited.mjLIMITED_FALSE
        if finite:
            motor.ctrlrange = [-drive.effort, drive.effort]
    joint, actuator = mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_ACTUATOR
    for kind, channel in ((mujoco.mjtSensor.mjSENS_JOINTPOS, "q"), (mujoco.mjtSensor.mjSENS_JOINTVEL, "qd")):
        for k, name in enumerate(names):
            spec.add_sensor(name=f"{SITE_PREFIX}{channel}{k + 1}", type=kind, objtype=joint, objname=name)
    for k in range(len(names)):
        spec.add_sensor(
            name=f"{SITE_PREFIX}tau{k + 1}",
            type=mujoco.mjtSensor.mjSENS_ACTUATORFRC,
            objtype=actuator,
            objname=f"{SITE_PREFIX}motor{k + 1}",
        )
    spec.add_sensor(name=f"{SITE_PREFIX}contacts", type=mujoco.mjtSensor.mjSENS_CONTACT, intprm=[1, 0, 1])
    _exclude_base(spec, model, chain)


def _exclude_base(spec: mujoco.MjSpec, model: mujoco.MjModel, chain: _Chain) -> None:
    """MuJoCo's ``filterparent`` keeps a body from touching its parent, except a parent welded to the world:
    the base and the first link, which meet at the first joint, would touch whenever their geoms overlap
    there. The pair is excluded as filterparent excludes every other joint's pair (when the file keeps
    filterparent on)."""
    if int(model.opt.disableflags) & int(mujoco.mjtDisableBit.mjDSBL_FILTERPARENT):
        return
    first = int(model.jnt_bodyid[chain.joints[0]])
    parent = int(model.body_parentid[first])
    if parent != 0 and chain.link[parent] < 0:
        spec.add_exclude(name=f"{SITE_PREFIX}base", bodyname1=_body(model, parent), bodyname2=_body(model, first))


def _plain_motor(motor: mujoco.MjsActuator) -> None:
    """A torque motor with gear 1 and nothing else: what the file's default class gives every actuator
    (an armature, a damping, a delay) is undone, since the file's own drives' went to their joints."""
    motor.set_to_motor()
    motor.gear = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    for name in ("armature", "delay"):
        if hasattr(motor, name):
            setattr(motor, name, 0.0)
    if hasattr(motor, "nsample"):
        motor.nsample = 0
    damping = getattr(motor, "damping", None)
    if isinstance(damping, np.ndarray):
        motor.damping = np.zeros_like(damping)
    elif damping is not None:
        motor.damping = 0.0


def _options(spec: mujoco.MjSpec, mf: ModelFile) -> None:
    if mf.timestep_s is not None:
        spec.option.timestep = mf.timestep_s
    if mf.integrator is not None:
        spec.option.integrator = INTEGRATORS[mf.integrator]


def _edited(mf: ModelFile) -> tuple[mujoco.MjSpec, _Plan]:
    """The file read, analysed and edited as the testbed simulates it (a new spec at each call)."""
    path, where = Path(mf.path), mf.path
    spec = _spec_of(path)
    model = _compile(spec, where)
    _refuse_unsupported(model, where)
    home = _home_key(model)
    chain = _find_chain(model, where, dict(mf.locked), home)
    _refuse_joint_terms(model, where, chain)
    couplings = _couplings(model, where, chain)
    drives = [_drive(model, where, j, couplings.drive.get(j)) for j in chain.joints]
    _edit(spec, model, chain, couplings, drives)
    _options(spec, mf)
    notes = list(chain.notes)
    deleted = [
        (len(couplings.tendons), "tendon"),
        (len(couplings.equalities), "equality constraint"),
        (len(couplings.actuators), "actuator"),
    ]
    moot = ", ".join(f"{k} {what}{'s' if k > 1 else ''}" for k, what in deleted if k)
    if moot:
        notes.append(f"deleted with the locked joints, which they alone couple or drive: {moot}")
    notes.append(
        f"the file's {len(couplings.drive)} actuator(s) of the arm replaced by torque motors (gear 1), "
        "the command clipped at each joint's effort limit: " + "; ".join(d.note for d in drives)
    )
    moved = [d for d in drives if d.armature or d.damping]
    if moved:
        notes.append("actuator armature and damping (times gear^2) moved to their joints")
    if model.nsensor:
        notes.append(f"the file's {model.nsensor} sensor(s) replaced by the testbed's (q, qd, tau of each joint)")
    if any(e.name == f"{SITE_PREFIX}base" for e in spec.excludes):
        first = int(model.jnt_bodyid[chain.joints[0]])
        notes.append(
            f"contacts between the base {_body(model, int(model.body_parentid[first]))!r} and the first link "
            f"{_body(model, first)!r} excluded, as MuJoCo's filterparent excludes every other joint's two bodies"
        )
    q_home = tuple(float(home[int(model.jnt_qposadr[j])]) for j in chain.joints) if model.nkey else None
    integrator = mujoco.mjtIntegrator(int(spec.option.integrator)).name.removeprefix("mjINT_")
    plan = _Plan(
        joints=tuple(_joint(model, j) for j in chain.joints),
        locked=tuple(sorted((_joint(model, j), v) for j, v in chain.locked.items())),
        shifts=tuple(tuple(float(v) for v in model.jnt_pos[j]) for j in chain.joints),
        drives=tuple(drives),
        q_home=q_home,
        notes=tuple(notes),
        timestep_s=float(spec.option.timestep),
        integrator={v: k for k, v in INTEGRATORS.items()}.get(spec.option.integrator, integrator),
    )
    return spec, plan


def _home_key(model: mujoco.MjModel) -> np.ndarray:
    """The file's ``home`` keyframe (its first keyframe when none is called so; the reference pose when it
    has none) as qpos."""
    if not model.nkey:
        return np.asarray(model.qpos0, dtype=float).copy()
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    return np.asarray(model.key_qpos[max(key, 0)], dtype=float).copy()


# ---------------------------------------------------------------- the description
def _quat_rot(q: np.ndarray) -> np.ndarray:
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, np.asarray(q, dtype=float))
    return out.reshape(3, 3)


def _bodies(
    model: mujoco.MjModel, plan: _Plan, where: str
) -> tuple[list[Body], dict[int, tuple[int, np.ndarray, np.ndarray]]]:
    """The chain's bodies from the simulated model (only the chain's hinges are left in it), each with the
    inertias of the bodies fixed to it, in the frame of its joint (the MuJoCo body's moved to ``jnt_pos``);
    and where each MuJoCo body's frame is in its chain body's (``owner``)."""
    bodies: list[Body] = []
    owner = {0: (-1, np.eye(3), np.zeros(3))}  # mj body -> (chain body, R, p of the mj body frame in it)
    for b in range(1, model.nbody):
        pb, pr, pp = owner[int(model.body_parentid[b])]
        r_local, p_local = _quat_rot(model.body_quat[b]), np.asarray(model.body_pos[b], dtype=float)
        if model.body_jntnum[b] == 0:
            owner[b] = (pb, pr @ r_local, pr @ p_local + pp)
        else:
            j = int(model.body_jntadr[b])
            jpos = np.asarray(model.jnt_pos[j], dtype=float)
            r_body = pr @ r_local
            k = len(bodies)
            lo, hi = (float(v) for v in model.jnt_range[j]) if model.jnt_limited[j] else (-math.inf, math.inf)
            dof = int(model.jnt_dofadr[j])
            joint = Joint(
                name=plan.joints[k],
                position=tuple(pr @ p_local + pp + r_body @ jpos),  # type: ignore[arg-type]
                quat=matrix_quat(r_body),
                axis=tuple(float(v) for v in model.jnt_axis[j]),  # type: ignore[arg-type]
                viscous_friction=float(model.dof_damping[dof]),
                coulomb_friction=float(model.dof_frictionloss[dof]),
                limits=(lo, hi),
                effort_limit=plan.drives[k].effort,
                armature=float(model.dof_armature[dof]),
            )
            if pb >= 0:
                bodies[pb].bone_end = np.asarray(joint.position)
            bodies.append(Body(joint))
            owner[b] = (k, np.eye(3), -jpos)
        ob, r, p = owner[b]
        bodies_name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"#{b}"
        if ob >= 0:
            bodies[ob].urdf_links.append(bodies_name)
            if model.body_mass[b] > 0.0:
                r_in = r @ _quat_rot(model.body_iquat[b])
                bodies[ob].parts.append(
                    Part(
                        float(model.body_mass[b]),
                        r @ model.body_ipos[b] + p,
                        r_in @ np.diag(model.body_inertia[b]) @ r_in.T,
                    )
                )
    if len(bodies) != len(plan.joints):  # pragma: no cover - the edits leave exactly the chain
        raise ModelFileError(f"{where}: the simulated model has {len(bodies)} joints, the chain {len(plan.joints)}")
    return bodies, owner


def _tool_point(model: mujoco.MjModel, where: str, owner: dict, n: int, tool_site: str | None) -> np.ndarray:
    """The ``ee`` point in the last chain body's frame: the tool site's position, else the joint's."""
    if tool_site is None:
        return np.zeros(3)
    s = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, tool_site)
    if s < 0:
        sites = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SITE, i) for i in range(model.nsite)]
        listed = ", ".join(str(x) for x in sites if x and not x.startswith(SITE_PREFIX)) or "none"
        raise ModelFileError(f"{where}: no site named {tool_site!r} (its sites: {listed})")
    ob, r, p = owner[int(model.site_bodyid[s])]
    if ob != n - 1:
        raise ModelFileError(f"{where}: the tool site {tool_site!r} does not move with the last link of the arm")
    return r @ model.site_pos[s] + p


@functools.cache
def read_mjcf(mf: ModelFile, name: str | None = None, q_home: tuple[float, ...] | None = None) -> SerialArm:
    """The :class:`SerialArm` of an MJCF file as the testbed simulates it (the module docstring says how),
    read from the compiled simulation model; its ``model_file`` is ``mf`` with every joint the testbed
    locks in ``locked`` (the gripper's too), and its ``notes`` say what was changed. Read once a process per
    file and choice.

    Args:
        mf: the file and the testbed's choices for it (locked joints, tool site, timestep, integrator).
        name: the arm's name (default: the file's name without ``.xml``).
        q_home: the initial configuration [rad] (default: the file's ``home`` keyframe, else 0 clipped into
            each joint's range).

    Raises:
        ModelFileError: a file MuJoCo cannot read or compile, or an element the testbed cannot honour,
            named in one line.
    """
    spec, plan = _edited(mf)
    model = _compile(spec, mf.path)
    bodies, owner = _bodies(model, plan, mf.path)
    ee = _tool_point(model, mf.path, owner, len(bodies), mf.tool_site)
    if mf.tool_site is not None:
        bodies[-1].bone_end = ee
    notes = (
        *plan.notes,
        f"physics step {plan.timestep_s:g} s, integrator {plan.integrator}"
        + (" (the scenario's)" if mf.timestep_s is not None or mf.integrator is not None else " (the file's)"),
    )
    home = q_home if q_home is not None else plan.q_home
    if home is not None and len(home) != len(bodies):
        raise ModelFileError(f"{mf.path}: q_home has {len(home)} values, the arm {len(bodies)} joints")
    return serial_arm(
        name or Path(mf.path).stem,
        bodies,
        ee,
        source=mf.path,
        q_home=None if home is None else tuple(float(v) for v in home),
        model_file=replace(mf, locked=plan.locked),
        notes=notes,
    ).with_gravity(float(-model.opt.gravity[2]))  # along -z: _refuse_unsupported


def load_mjcf(
    path: str | Path,
    *,
    locked: dict[str, float] | None = None,
    tool_site: str | None = None,
    q_home: tuple[float, ...] | None = None,
    timestep_s: float | None = None,
    integrator: str | None = None,
    name: str | None = None,
) -> SerialArm:
    """:func:`read_mjcf` of the file at ``path``, with the choices as keywords (``locked`` joints add to the
    gripper's, which the file's tree determines)."""
    if integrator is not None and integrator not in INTEGRATORS:
        raise ModelFileError(f"unknown integrator {integrator!r}; choose from {', '.join(INTEGRATORS)}")
    if timestep_s is not None and not (math.isfinite(timestep_s) and timestep_s > 0.0):
        raise ModelFileError(f"the physics step must be a time > 0 [s], got {timestep_s!r}")
    mf = ModelFile(
        os.path.abspath(path),
        locked=tuple(sorted((locked or {}).items())),
        tool_site=tool_site,
        timestep_s=None if timestep_s is None else float(timestep_s),
        integrator=integrator,
    )
    return read_mjcf(mf, name=name, q_home=None if q_home is None else tuple(float(v) for v in q_home))


def simulation_spec(mf: ModelFile, points: tuple[ContactPoint, ...]) -> mujoco.MjSpec:
    """The spec of the file as the testbed simulates it, with a site ``testbed/<point>`` at each contact
    point (on its joint's MuJoCo body, in that body's frame: the point moved by the joint's position)."""
    spec, plan = _edited(mf)
    for point in points:
        body = spec.joint(plan.joints[point.link]).parent
        pos = np.asarray(point.position, dtype=float) + np.asarray(plan.shifts[point.link])
        body.add_site(name=site_name(point.name), pos=pos, size=[0.01, 0.01, 0.01], group=5)
    return spec


@functools.cache
def _simulation_model(mf: ModelFile, points: tuple[ContactPoint, ...]) -> mujoco.MjModel:
    return _compile(simulation_spec(mf, points), mf.path)


def simulation_model(arm: SerialArm) -> mujoco.MjModel:
    """The compiled :func:`simulation_spec` of the arm's file, a copy of its own: compiled once a process for
    each file, choice and set of contact points (a model error or a payload in the description changes
    none of them)."""
    if not arm.simulates_file:
        raise ModelFileError(f"the arm {arm.name!r} is not simulated from an MJCF file")
    return copy.copy(_simulation_model(arm.model_file, arm.points))
