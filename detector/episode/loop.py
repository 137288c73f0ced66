"""The step loop: MuJoCo's C step, the sensors, the controller and the pushes, compiled, with no Python
between physics steps.

``mj_step1``, ``mj_step2`` and ``mj_jac`` are MuJoCo's own C functions, looked up by symbol in the
``libmujoco`` that the ``mujoco`` package ships and called from numba on the same ``mjModel``/``mjData``
the Python bindings own (``model._address``, ``data._address``); ``sensordata``, ``ctrl``,
``xfrc_applied``, ``xpos``, ``xmat``, ``xipos``, ``qpos`` and ``qvel`` are numpy views of that memory.

One physics step k, in the order of :class:`detector.sim.simulator.Simulator`:

1. ``mj_step1`` (positions, velocities, their sensors), then a check of MuJoCo's warnings;
2. :func:`sense_state`: the sensed (q, qd) of this step (latency, encoder quantization, noise);
3. :func:`_track`: on contact-free steps, the tracking error |q - q_d| of the true state against its
   bound; :func:`_control`: the computed torque (eq. 4.1) on the controller's model at the precomputed
   desired motion of this step, clipped at each joint's effort limit (:func:`_clip`, which also times how
   long a joint's command stays there);
4. :func:`_push`: every push acting now, at its contact point, into ``xfrc_applied``, and the ground truth
   ``tau_ext = sum J_c^T F`` from ``mj_jac`` at that point;
5. ``mj_step2`` (actuation, acceleration, integration), checks, :func:`sense_torque`, and the count of
   contacts MuJoCo found (a user's file keeps its collision geometry; the ground truth has no contact
   torque, so a contact stops the episode unless the scenario allows it);
6. every ``decimation``-th step, the sample (q_s, qd_s, tau_s): :func:`_steps` steps every compiled
   detector on it (:mod:`detector.detectors.compiled`), so each detector's residual, its alarm
   (``Output.alarm``) and a divergence are known to the loop at the step they happen. The kinematics pass
   is computed once per step and geometry: the controller's at the sensed state serves every detector on
   the controller's geometry, and each other geometry's is computed once for all its detectors.

Python runs between chunks of :data:`CHUNK_STEPS` steps: it samples the desired motion, the pushes and the
sensor noise of the next chunk (vectorized, before the chunk), runs the detectors written in plain Python
over the chunk's samples (``stream``: they see the same samples, after the fact), reports progress and
turns a status code from the loop into the exception the user sees.
"""

from __future__ import annotations

import glob
import math
import os
from typing import NamedTuple

import llvmlite.binding as llvm
import mujoco
import numba
import numpy as np
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic, overload

from detector.control.controller import ControlLaw, ControlWork, computed_torque
from detector.detectors.compiled import STEPS
from detector.model import kernels

__all__ = [
    "LOG_JOINT",
    "LOG_CARTESIAN",
    "CHUNK_STEPS",
    "OK",
    "SENSOR",
    "PHYSICS",
    "MjViews",
    "StepConfig",
    "ChunkInputs",
    "Logs",
    "Stream",
    "LoopState",
    "Geometry",
    "Detectors",
    "run_chunk",
    "ChunkRunner",
    "sense_state",
    "sense_torque",
    "BOUND",
    "replay",
    "is_compiled",
    "mujoco_library",
]

LOG_JOINT = ("q", "qd", "q_sensed", "qd_sensed", "q_des", "qd_des", "qdd_des", "tau", "tau_ext")
"""The per-step logs with one column per joint (each rows x n), in the order of :attr:`Logs.joint`."""
LOG_CARTESIAN = ("force", "ee", "ee_des")
"""The per-step logs of 3 columns (world): the summed push force, the end-effector and its desired position."""
(L_Q, L_QD, L_QS, L_QDS, L_QDES, L_QDDES, L_QDDDES, L_TAU, L_TAUEXT) = range(len(LOG_JOINT))
L_FORCE, L_EE, L_EEDES = range(len(LOG_CARTESIAN))

CHUNK_STEPS = 4000


OK, SENSOR, PHYSICS, TRACKING, SATURATED, CONTACT, DIVERGED = 0, 1, 2, 3, 4, 5, 6
"""Codes the loop leaves in ``status[0]`` (``status = [code, step, a, b]``): finished, a non-finite sensor
reading (a = channel, b = joint), broken physics (a = MuJoCo warning or -1, b = before/after mj_step2),
lost tracking (a = joint), a command on its effort limit for too long (a = joint), an unscripted contact
(a = the number of contacts), a detector that stops the episode diverged (a = its sample; its
``Output.stopped`` says which parameter)."""


def mujoco_library() -> str:
    """Path of the MuJoCo shared library inside the installed ``mujoco`` package."""
    found = sorted(glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco.so*")))
    found += sorted(glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco*.dylib")))
    if not found:
        raise ImportError(f"no libmujoco shared library next to {mujoco.__file__}")
    return found[0]


llvm.load_library_permanently(mujoco_library())
_mj_step1 = types.ExternalFunction("mj_step1", types.void(types.voidptr, types.voidptr))
_mj_step2 = types.ExternalFunction("mj_step2", types.void(types.voidptr, types.voidptr))
_mj_jac = types.ExternalFunction(
    "mj_jac",
    types.void(types.voidptr, types.voidptr, types.voidptr, types.voidptr, types.voidptr, types.intc),
)


class MjViews(NamedTuple):
    """MuJoCo's memory as the loop reads and writes it (views, nothing copied)."""

    model: int  # mjModel address
    data: int  # mjData address
    sensordata: np.ndarray  # [q (n), qd (n), tau (n)]
    ctrl: np.ndarray
    xfrc_applied: np.ndarray  # (nbody, 6)
    xpos: np.ndarray  # (nbody, 3) body origins, world
    xmat: np.ndarray  # (nbody, 9) body orientations, row-major
    xipos: np.ndarray  # (nbody, 3) centres of mass, world
    site_xpos: np.ndarray  # (nsite, 3)
    qpos: np.ndarray
    qvel: np.ndarray
    warnings: np.ndarray  # mjData.warning[i].number
    dof_damping: np.ndarray  # written when the friction drifts


class StepConfig(NamedTuple):
    """What the stages need besides the state; all fixed over an episode."""

    dt: float  # physics step [s]
    decimation: int  # the detectors sample every this many steps
    latency: int  # sensor latency [steps]
    quantum: float  # encoder resolution [rad], 0: none
    log_every: int  # keep every this many steps in the logs
    ee_site: int  # MuJoCo id of the ee site
    law: ControlLaw  # eq. 4.1 on the controller's model
    push_body: np.ndarray  # (P,) MuJoCo body of each push
    push_point: np.ndarray  # (P, 3) its contact point in that body's frame [m]
    viscous0: np.ndarray  # (n,) the arm's f_v at t = 0
    viscous_rate: np.ndarray  # (n,) its rate of increase [N m s/rad per s]
    drift: bool  # whether the friction drifts
    effort: np.ndarray  # (n,) each joint's effort limit [N m] (inf: none)
    track_bound: float  # contact-free |q - q_d| bound [rad] (inf: none)
    saturation_steps: int  # longest a command may stay on its limit [steps]
    stop_on_failure: bool  # a lost tracking, saturation or contact stops the episode (else it is counted)
    contact_sensor: int  # sensordata index of the contact count, -1: the model has none


class ChunkInputs(NamedTuple):
    """Everything precomputed for steps [k0, k1): one row per step."""

    desired: np.ndarray  # (rows, 3n) [q_d, qd_d, qdd_d]
    ee_desired: np.ndarray  # (rows, 3) [m]
    force: np.ndarray  # (P, rows, 3) each push's force [N], world
    noise: np.ndarray  # (rows, 3n) sensor noise [q, qd, tau]
    free: np.ndarray  # (rows,) bool: no push acts and none ended less than settle_s before


class Logs(NamedTuple):
    joint: np.ndarray  # (len(LOG_JOINT), n_log, n)
    cartesian: np.ndarray  # (len(LOG_CARTESIAN), n_log, 3)


class Stream(NamedTuple):
    """The detectors' samples of one chunk: (q_s, qd_s, tau_s), rows in order (for the detectors that
    run outside the loop, in Python, and the evaluation)."""

    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray


class LoopState(NamedTuple):
    """What carries over from one step (and chunk) to the next, and scratch space."""

    state_ring: np.ndarray  # (latency + 1, 2n) raw (q, qd) readings
    torque_ring: np.ndarray  # (latency + 1, n) raw torque readings
    counters: np.ndarray  # int64 [readings taken, detector samples taken]
    q_s: np.ndarray
    qd_s: np.ndarray
    tau_s: np.ndarray
    tau: np.ndarray  # the command of this step
    tau_ext: np.ndarray
    cmd: np.ndarray  # the commanded acceleration
    rot: np.ndarray  # (n, 3, 3)
    org: np.ndarray  # (n, 3)
    chain: np.ndarray  # (n, 2n+2, 6)
    point: np.ndarray  # (3,)
    jacp: np.ndarray  # (3, nv)
    jacr: np.ndarray  # (3, nv)
    status: np.ndarray  # int64 [code, step, a, b]
    track: np.ndarray  # (n,) largest contact-free |q - q_d| so far [rad]
    saturation: np.ndarray  # int64 (3, n): steps on the limit now in a row, in all, the longest run
    contacts: np.ndarray  # int64 [steps with a contact, the first such step (-1: none)]
    failure: np.ndarray  # int64 [code, step, a, b] of the first failure counted (stop_on_failure off)


class Geometry(NamedTuple):
    """A detector model geometry other than the controller's, and its kinematics pass at the current sample
    (the arrays every detector on that geometry reads as ``ModelArrays.rot``, ``org`` and ``chain``)."""

    kinematics: kernels.Kinematics
    rot: np.ndarray
    org: np.ndarray
    chain: np.ndarray


class Detectors(NamedTuple):
    """The compiled detectors the loop steps at each sample.

    Attributes:
        geometries: typed list of :class:`Geometry`, the detector geometries other than the controller's
            (whose kinematics pass the controller leaves in ``LoopState.chain`` at the sensed state).
        kinds: tuple of typed lists of :class:`detector.detectors.compiled.Slot`, one list per registered
            compiled kind, so that one compiled loop serves every set of detectors.

    Every list ends with one pad entry of its type that is never stepped
    (:func:`detector.episode.detect.loop_detectors` appends it), so that the loop can take :data:`BOUND`
    entries out of each list whatever its length.
    """

    geometries: object
    kinds: tuple


BOUND = 2
"""Detectors of one kind (and detector geometries) the loop takes out of their typed lists once per
chunk; any more are taken from them at every sample (slower: a call that counts a reference)."""


jit = kernels.jit
inline = kernels.inline


@inline
def _warned(mj, st, k, where):
    """Whether MuJoCo warned (its checks of qpos, qvel, ctrl and qacc); leaves the status if it did."""
    for w in range(mj.warnings.shape[0]):
        if mj.warnings[w] != 0:
            st.status[0], st.status[1], st.status[2], st.status[3] = PHYSICS, k, w, where
            return True
    return False


@inline
def _ring(cfg, taken):
    """Slots of the latency ring buffer after ``taken`` readings: where this one goes, and the one
    ``latency`` readings old that the sensors report (the first reading until the ring has filled)."""
    if cfg.latency == 0:
        return 0, 0
    slot = taken % (cfg.latency + 1)
    old = (taken - cfg.latency) % (cfg.latency + 1) if taken >= cfg.latency else 0
    return slot, old


@inline
def sense_state(mj, cfg, st, noise, row, n, k):
    """The sensed (q, qd) of step k: the reading of ``latency`` steps before, the position quantized, the
    noise of :class:`detector.sim.sensors.Sensors` added; False on a non-finite reading (status set)."""
    for j in range(2 * n):
        if not math.isfinite(mj.sensordata[j]):
            st.status[0], st.status[1], st.status[2], st.status[3] = SENSOR, k, j // n, j % n
            return False
    slot, old = _ring(cfg, st.counters[0])
    for j in range(2 * n):
        st.state_ring[slot, j] = mj.sensordata[j]
    for j in range(n):
        qv = st.state_ring[old, j]
        if cfg.quantum > 0.0:
            qv = np.round(qv / cfg.quantum) * cfg.quantum
        st.q_s[j] = qv + noise[row, j]
        st.qd_s[j] = st.state_ring[old, n + j] + noise[row, n + j]
    return True


@inline
def _control(cfg, st, desired, row, n):
    """The computed torque of eq. 4.1 on the controller's model at this step's desired motion."""
    computed_torque(cfg.law, ControlWork(st.chain, st.rot, st.org, st.cmd), st.q_s, st.qd_s, desired, row, st.tau)


@inline
def _fail(cfg, st, code, k, a, b):
    """A lost tracking, saturation or contact at step k: stops the loop (True) or is only kept."""
    if cfg.stop_on_failure:
        st.status[0], st.status[1], st.status[2], st.status[3] = code, k, a, b
        return True
    if st.failure[0] == OK:
        st.failure[0], st.failure[1], st.failure[2], st.failure[3] = code, k, a, b
    return False


@inline
def _track(mj, cfg, st, inputs, row, n, k):
    """On a contact-free step, the true tracking error of every joint against its bound."""
    if not inputs.free[row]:
        return False
    for j in range(n):
        e = abs(mj.qpos[j] - inputs.desired[row, j])
        if e > st.track[j]:
            st.track[j] = e
        if e > cfg.track_bound:
            return _fail(cfg, st, TRACKING, k, j, 0)
    return False


@inline
def _clip(cfg, st, n, k):
    """The command clipped at each joint's effort limit; a joint's command on its limit for longer than
    ``saturation_steps`` in a row fails."""
    for j in range(n):
        limit = cfg.effort[j]
        if abs(st.tau[j]) >= limit:
            st.tau[j] = limit if st.tau[j] > 0.0 else -limit
            st.saturation[0, j] += 1
            st.saturation[1, j] += 1
            if st.saturation[0, j] > st.saturation[2, j]:
                st.saturation[2, j] = st.saturation[0, j]
            if st.saturation[0, j] > cfg.saturation_steps and _fail(cfg, st, SATURATED, k, j, 0):
                return True
        else:
            st.saturation[0, j] = 0
    return False


@inline
def _contact(mj, cfg, st, k):
    """Whether MuJoCo found a contact this step (the file's collision geometry touching)."""
    if cfg.contact_sensor < 0:
        return False
    found = mj.sensordata[cfg.contact_sensor]
    if found > 0.0:
        st.contacts[0] += 1
        if st.contacts[1] < 0:
            st.contacts[1] = k
        return _fail(cfg, st, CONTACT, k, int(found), 0)
    return False


@inline
def _push(mj, cfg, st, force, row, n, logged):
    """Every push of this step at its contact point, into ``xfrc_applied`` (which MuJoCo applies at the
    body's centre of mass, hence the moment ``(p - x_com) x F``), and, on logged steps, the ground truth
    ``tau_ext = sum_c J_c^T F_c`` from ``mj_jac`` at each point (eq. 2.4)."""
    for j in range(n):
        st.tau_ext[j] = 0.0
    for c in range(cfg.push_body.shape[0]):
        b = cfg.push_body[c]
        for m in range(6):
            mj.xfrc_applied[b, m] = 0.0
    for c in range(cfg.push_body.shape[0]):
        fx, fy, fz = force[c, row, 0], force[c, row, 1], force[c, row, 2]
        if fx == 0.0 and fy == 0.0 and fz == 0.0:
            continue
        b = cfg.push_body[c]
        for r in range(3):
            st.point[r] = mj.xpos[b, r] + (
                mj.xmat[b, 3 * r] * cfg.push_point[c, 0]
                + mj.xmat[b, 3 * r + 1] * cfg.push_point[c, 1]
                + mj.xmat[b, 3 * r + 2] * cfg.push_point[c, 2]
            )
        rx, ry, rz = st.point[0] - mj.xipos[b, 0], st.point[1] - mj.xipos[b, 1], st.point[2] - mj.xipos[b, 2]
        mj.xfrc_applied[b, 0] += fx
        mj.xfrc_applied[b, 1] += fy
        mj.xfrc_applied[b, 2] += fz
        mj.xfrc_applied[b, 3] += ry * fz - rz * fy
        mj.xfrc_applied[b, 4] += rz * fx - rx * fz
        mj.xfrc_applied[b, 5] += rx * fy - ry * fx
        if logged:
            _mj_jac(mj.model, mj.data, st.jacp.ctypes.data, st.jacr.ctypes.data, st.point.ctypes.data, b)
            for j in range(n):
                st.tau_ext[j] += st.jacp[0, j] * fx + st.jacp[1, j] * fy + st.jacp[2, j] * fz


@inline
def sense_torque(mj, cfg, st, noise, row, n, k):
    """The sensed applied torque of step k (latency and noise); False on a non-finite one."""
    for j in range(n):
        if not math.isfinite(mj.sensordata[2 * n + j]):
            st.status[0], st.status[1], st.status[2], st.status[3] = SENSOR, k, 2, j
            return False
    slot, old = _ring(cfg, st.counters[0])
    for j in range(n):
        st.torque_ring[slot, j] = mj.sensordata[2 * n + j]
    for j in range(n):
        st.tau_s[j] = st.torque_ring[old, j] + noise[row, 2 * n + j]
    st.counters[0] += 1
    return True


@inline
def _alarm(alarm, thresholds, r, g):
    """The loop's alarm at sample g: some ``|r_j| > T_j`` (``Output.alarm``)."""
    ringing = False
    for j in range(r.shape[0]):
        if abs(r[j]) > thresholds[j]:
            ringing = True
    alarm[0] = 1 if ringing else 0
    if ringing:
        alarm[2] += 1
        if alarm[1] < 0:
            alarm[1] = g


# One detector of a kind at sample g, written out per kind by :func:`_slot_step` with that kind's
# step (``step``) and, if its state has an estimate X_hat (``state.x``), its log: its step on the sensed
# sample (its residual into its row of ``Output.residual``), its alarm and its X_hat log. True if its
# divergence stops the episode. A diverged detector is skipped; what it then shows (NaN, not adapting)
# is filled in once, after the chunk (:func:`detector.episode.detect.collect_divergences`).
_SLOT_STEP = """
def slot_step(slot, q, qd, tau, g):
    out = slot.out
    stopped = out.stopped
    if stopped[0] >= 0:
        return False
    r = out.residual[g]
    adapt, bad, value = step(slot.model, slot.settings, slot.state, g, q, qd, tau, r)
    if bad >= 0:
        worst = out.value
        stopped[0], stopped[1], worst[0] = g, bad, value
        return slot.stop_episode
    adapting = out.adapting
    adapting[g] = adapt
    _alarm(out.alarm, out.thresholds, r, g)
{log}    return False
"""

_LOG_ESTIMATE = """    parameters, every = out.parameters, slot.log_every
    if parameters.shape[0] > 0 and g % every == 0:
        x = slot.state.x
        for b in range(x.shape[0]):
            parameters[g // every, b] = x[b]
"""


def borrowed(x):
    """``x`` (an array, or a record or tuple of them, nested) with every array's reference count left out:
    the same arrays, written and read as before, but no atomic count at each use. Only for what the
    caller keeps alive for as long as the result is used (compiled code only)."""
    raise NotImplementedError("borrowed runs in compiled code only")


@intrinsic
def _borrowed_array(typingctx, arr):
    def codegen(context, builder, sig, args):
        src = context.make_array(arr)(context, builder, args[0])
        dst = context.make_array(arr)(context, builder)
        for name in ("nitems", "itemsize", "data", "shape", "strides"):
            setattr(dst, name, getattr(src, name))
        dst.meminfo = cgutils.get_null_value(dst.meminfo.type)
        dst.parent = cgutils.get_null_value(dst.parent.type)
        return dst._getvalue()

    return arr(arr), codegen


@overload(borrowed, jit_options={"error_model": "numpy"})
def _overload_borrowed(x):
    if isinstance(x, types.Array):
        return lambda x: _borrowed_array(x)
    if not isinstance(x, types.BaseTuple):
        return lambda x: x  # a number, or a typed list (one count per chunk)
    items = "".join(f"borrowed(x[{i}]), " for i in range(len(x)))
    made = f"cls({items})" if isinstance(x, types.BaseNamedTuple) else f"({items})"
    scope = {"cls": getattr(x, "instance_class", None), "borrowed": borrowed}
    exec(f"def impl(x):\n    return {made}", scope)  # code written here from x's type, nothing from outside
    return scope["impl"]


def replay(dets, q, qd, tau):
    """Every compiled detector of ``dets`` over the samples of rows q, qd, tau (n each), as the step loop
    steps them, each sample's kinematics pass computed for every geometry of ``dets.geometries`` first;
    True if one's divergence stopped it (compiled code only: the stage costs of
    :mod:`detector.cli.bench_stages`)."""
    raise NotImplementedError("replay runs in compiled code only")


def _steps(steps, mj, cfg, inputs, st, logs, stream, dets):
    """The loop of :func:`run_chunk`, written out for the types of ``dets`` (compiled code only)."""
    raise NotImplementedError("_steps runs in compiled code only")


def _field(record_type, name):
    return record_type.types[record_type.fields.index(name)]


def _slot_step(kind):
    """The compiled :data:`_SLOT_STEP` of the kind whose typed list of slots has numba type ``kind``,
    inlined where it is called."""
    item = kind.item_type
    scope = {"_alarm": _alarm, "step": STEPS[_field(item, "settings").instance_class]}
    estimates = "x" in _field(item, "state").fields
    exec(_SLOT_STEP.format(log=_LOG_ESTIMATE if estimates else ""), scope)  # the code above, nothing from outside
    return numba.njit(error_model="numpy", inline="always")(scope["slot_step"])


# Each detector is stepped by a call to its kind's slot_step, its step inlined there as any
# ``inline="always"`` function. The generated loop is compiled without numba's reference counting
# (``_NO_COUNTS``): no use of an array or record in it is an atomic increment and decrement (at every
# sample those had cost more than the detectors' arithmetic, and they made the code far larger to
# compile), and the compiler refuses anything in it that would allocate. The caller (run_chunk, bench's stage
# replay) holds every record for the call. Typed lists need the counts, so their entries are taken by
# ``_item``, which counts, as borrowed copies: the first BOUND slots of each kind once per chunk, into
# local variables (a pad where a list is shorter), any more at each sample.
# The step is inlined once per kind, on a slot chosen among those locals (or taken from the list past
# BOUND): each more inlined copy or bound slot costs the first run seconds of compiling.
# These overloads are not inlined overloads: numba's dead-code elimination after inlining an overload
# drops writes to arrays taken from a record's field (numba issue #10041), which lost the adapting flags.
_NO_COUNTS = {"error_model": "numpy", "_nrt": False}


def _generated(dets, head, loop, tail, names=None):
    """The function ``head`` (its scope: ``names`` and what it calls here): the slots of ``dets`` bound,
    then ``loop``, followed at the indentation of its last line by every detector at sample g on (q_s,
    qd_s, tau_s), setting ``stop``, then ``tail``."""
    kinds = _field(dets, "kinds")
    scope = {"chain": kernels.chain, "_item": _item, **(names or {})}
    scope.update({f"slot_step_{i}": _slot_step(kind) for i, kind in enumerate(kinds)})
    lines = [head, "    geos, kinds = dets.geometries, dets.kinds", *_bound("n_geo", "geos", "geo")]
    for i in range(len(kinds)):
        lines += [f"    kind_{i} = kinds[{i}]", *_bound(f"n_{i}", f"kind_{i}", f"slot_{i}")]
    pad = " " * (len(loop[-1]) - len(loop[-1].lstrip()))
    chain = f"{pad}    chain(geo.kinematics, q_s, qd_s, geo.rot, geo.org, geo.chain)"
    lines += [*loop, f"{pad}stop = False"]
    for m in range(BOUND):
        lines += [f"{pad}if n_geo > {m}:", f"{pad}    geo = geo_{m}", chain]
    lines += [f"{pad}for m in range({BOUND}, n_geo):", f"{pad}    geo = _item(geos, m)", chain]
    chosen = "".join(f"slot_{{i}}_{m} if m == {m} else " for m in range(BOUND)) + "_item(kind_{i}, m)"
    for i in range(len(kinds)):
        lines += [
            f"{pad}for m in range(n_{i}):",
            f"{pad}    slot = {chosen.format(i=i)}",
            f"{pad}    if slot_step_{i}(slot, q_s, qd_s, tau_s, g):",
            f"{pad}        stop = True",
        ]
    exec("\n".join([*lines, *tail]), scope)  # code written here from the registry's kinds, nothing from outside
    return scope


@kernels.counted
def _item(items, m):
    """Entry m of a typed list, borrowed (for the loop, which counts no references)."""
    return borrowed(items[m])


def _bound(count, items, prefix):
    # Locals prefix_m = items[m] for m < BOUND, the pad (the last entry) where the list is shorter.
    lines = [f"    {count} = len({items}) - 1"]
    return lines + [f"    {prefix}_{m} = _item({items}, min({m}, {count}))" for m in range(BOUND)]


@overload(replay, jit_options=_NO_COUNTS)
def _overload_replay(dets, q, qd, tau):
    loop = ["    for g in range(q.shape[0]):", "        q_s, qd_s, tau_s = q[g], qd[g], tau[g]"]
    tail = ["        if stop:", "            return True", "    return False"]
    return _generated(dets, "def impl(dets, q, qd, tau):", loop, tail)["impl"]


@overload(_steps, jit_options=_NO_COUNTS)
def _overload_steps(steps, mj, cfg, inputs, st, logs, stream, dets):
    loop = [
        "    sample0 = st.counters[1]",
        "    k0, k1 = steps",
        "    q_s, qd_s, tau_s = st.q_s, st.qd_s, st.tau_s",
        "    for k in range(k0, k1):",
        "        taken = _step(k, k0, mj, cfg, inputs, st, logs)",
        "        if taken == STOPPED:",
        "            break",
        "        if taken == SAMPLED:",
        "            g = _sample(st, stream, sample0)",
    ]
    tail = [
        "            if stop:",
        "                st.status[0], st.status[1], st.status[2], st.status[3] = DIVERGED, k, g, 0",
        "                break",
        "    return st.counters[1] - sample0",
    ]
    names = {"_step": _step, "_sample": _sample, "DIVERGED": DIVERGED, "STOPPED": _STOPPED, "SAMPLED": _SAMPLED}
    return _generated(dets, "def impl(steps, mj, cfg, inputs, st, logs, stream, dets):", loop, tail, names)["impl"]


_SAMPLED, _NO_SAMPLE, _STOPPED = 0, 1, 2


@inline
def _step(k, k0, mj, cfg, inputs, st, logs):
    """Physics step k of the chunk beginning at k0, every stage but the detectors: ``_SAMPLED`` if it
    took a sample for the detectors (its q_s, qd_s, tau_s in ``st``), ``_NO_SAMPLE`` if not, ``_STOPPED``
    if the loop must stop (``st.status`` says why)."""
    n = st.q_s.shape[0]
    row = k - k0
    if cfg.drift:
        t = k * cfg.dt
        for j in range(n):
            mj.dof_damping[j] = cfg.viscous0[j] + cfg.viscous_rate[j] * t
    _mj_step1(mj.model, mj.data)
    if _warned(mj, st, k, 1):
        return _STOPPED
    if not sense_state(mj, cfg, st, inputs.noise, row, n, k):
        return _STOPPED
    if _track(mj, cfg, st, inputs, row, n, k):
        return _STOPPED
    _control(cfg, st, inputs.desired, row, n)
    if _clip(cfg, st, n, k):
        return _STOPPED
    for j in range(n):
        mj.ctrl[j] = st.tau[j]
    logged = k % cfg.log_every == 0
    _push(mj, cfg, st, inputs.force, row, n, logged)
    if logged:
        _log_true(mj, cfg, st, logs, k // cfg.log_every, n)
    _mj_step2(mj.model, mj.data)
    if _warned(mj, st, k, 2):
        return _STOPPED
    finite = True
    for j in range(n):
        finite = finite and math.isfinite(mj.qpos[j]) and math.isfinite(mj.qvel[j])
    if not finite:
        st.status[0], st.status[1], st.status[2], st.status[3] = PHYSICS, k, -1, 2
        return _STOPPED
    if not sense_torque(mj, cfg, st, inputs.noise, row, n, k):
        return _STOPPED
    if _contact(mj, cfg, st, k):
        return _STOPPED
    if logged:
        _log_sensed(cfg, st, inputs, logs, row, k // cfg.log_every, n)
    return _SAMPLED if k % cfg.decimation == 0 else _NO_SAMPLE


@inline
def _sample(st, stream, sample0):
    """The sample just taken into its row of ``stream`` (row 0: the chunk's first, of global index
    ``sample0``); its global index g."""
    g = st.counters[1]
    i = g - sample0
    for j in range(st.q_s.shape[0]):
        stream.q[i, j] = st.q_s[j]
        stream.qd[i, j] = st.qd_s[j]
        stream.tau[i, j] = st.tau_s[j]
    st.counters[1] += 1
    return g


@inline
def _log_true(mj, cfg, st, logs, li, n):
    """The logged row li of the true state, the applied push's ground truth and the end effector."""
    for j in range(n):
        logs.joint[L_Q, li, j] = mj.qpos[j]
        logs.joint[L_QD, li, j] = mj.qvel[j]
        logs.joint[L_TAUEXT, li, j] = st.tau_ext[j]
    for r in range(3):
        logs.cartesian[L_EE, li, r] = mj.site_xpos[cfg.ee_site, r]


@inline
def _log_sensed(cfg, st, inputs, logs, row, li, n):
    """The logged row li of the sensed state, the desired motion, the command and the push force."""
    for j in range(n):
        logs.joint[L_QS, li, j] = st.q_s[j]
        logs.joint[L_QDS, li, j] = st.qd_s[j]
        logs.joint[L_QDES, li, j] = inputs.desired[row, j]
        logs.joint[L_QDDES, li, j] = inputs.desired[row, n + j]
        logs.joint[L_QDDDES, li, j] = inputs.desired[row, 2 * n + j]
        logs.joint[L_TAU, li, j] = st.tau[j]
    for r in range(3):
        total = 0.0
        for c in range(inputs.force.shape[0]):
            total += inputs.force[c, row, r]
        logs.cartesian[L_FORCE, li, r] = total
        logs.cartesian[L_EEDES, li, r] = inputs.ee_desired[row, r]


@kernels.counted
def run_chunk(steps, mj, cfg, inputs, st, logs, stream, dets):
    """Physics steps ``[k0, k1) = steps``: the stages above in order; the detectors' samples go to ``stream`` (row 0 is
    the chunk's first sample) and to the compiled detectors ``dets``. Returns the number of samples
    taken; ``st.status[0]`` says why it stopped early (the codes above)."""
    return _steps(steps, mj, cfg, inputs, st, logs, stream, dets)


class ChunkRunner:
    """:func:`run_chunk` for one episode's records ``mj, cfg, st, logs, stream, dets`` (the same objects
    at every chunk), whose numba types are taken once.

    numba's dispatcher types every argument of every call, and typing these records (nested tuples of
    arrays and typed lists) takes about as long as 300 physics steps of the paper's arm. What changes from
    chunk to chunk, ``steps`` and the :class:`ChunkInputs`, is typed at each call, and the compiled entry
    of that exact signature is taken (loaded or compiled on first use). The entry unboxes its arguments
    without checking their types: that is safe because the records are immutable named tuples, the same
    objects for the whole episode, and the rest is typed at every call.
    """

    def __init__(self, mj: MjViews, cfg: StepConfig, st: LoopState, logs: Logs, stream: Stream, dets: Detectors):
        self._records = (mj, cfg, st, logs, stream, dets)
        self._types = tuple(numba.typeof(r) for r in self._records)
        self._entries: dict = {}

    def __call__(self, steps: tuple[int, int], inputs: ChunkInputs) -> int:
        """Physics steps ``[k0, k1) = steps`` (:func:`run_chunk`): the number of samples taken."""
        key = (numba.typeof(steps), numba.typeof(inputs))
        entry = self._entries.get(key)
        if entry is None:
            tm, tc, ts, tl, tst, td = self._types
            entry = self._entries[key] = run_chunk.compile((key[0], tm, tc, key[1], ts, tl, tst, td))
        mj, cfg, st, logs, stream, dets = self._records
        return entry(steps, mj, cfg, inputs, st, logs, stream, dets)


def is_compiled() -> bool:
    """Whether numba's on-disk cache holds a step loop compiled from the current sources.

    Asks numba's own cache index (which is empty when the sources' stamp no longer matches); where a numba
    release lacks that private interface, falls back to looking for the index file.
    """
    try:
        return bool(run_chunk._cache._cache_file._load_index())
    except (AttributeError, OSError):
        cache_dir = numba.config.CACHE_DIR or os.path.join(os.path.dirname(__file__), "__pycache__")
        return bool(glob.glob(os.path.join(cache_dir, "loop.run_chunk*.nbi")))
