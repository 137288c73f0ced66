"""The Rerun recording of an episode (``recording.rrd``), written with Rerun's columnar API.

What is in it (entity paths; ``time`` is the one timeline, in seconds):

- ``world/arm/link1`` ... ``link{n}``: each of the n links' pose (the analytic model's body frames at the
  true q), with its solids under ``.../geom``: for an arm simulated from its MJCF file, every geom of the
  file as MuJoCo compiled it (meshes, boxes, capsules ...; ``.../geom/visual/<k>`` and the collision geoms,
  translucent, under ``.../geom/collision/<k>``); else the description's meshes (a URDF's), its cylinders,
  or a line to the next joint where it has none; ``world/ee`` the end-effector; ``world/path/desired`` and
  ``world/path/actual`` the two paths as lines; ``world/contact`` the point each push acts at (its named
  contact point: the end-effector or a point on another link) and ``world/push`` the force there as an
  arrow (1 cm per N), while the push acts. The 3D scene is decimated to ``scene_hz``.
- ``plots/q/actual``, ``plots/q/desired``, ``plots/qd``, ``plots/tau_ext`` (the true J_c^T F),
  ``plots/residual/<detector>`` with ``plots/threshold/<detector>`` (+T and -T), and
  ``plots/x_hat/<detector>`` for the adaptive detectors: every physics (or detector) sample, one series
  per joint (``r joint 3``) in each, one series (``r [W]``, in its unit) for a residual that is one number
  (:mod:`detector.evaluation.residual`); ``plots/armed/<detector>``: 1 from the time the detector is armed
  (its alarms count, :mod:`detector.evaluation.arming`), 0 before, at the detector's samples.
- ``events/<detector>``: a text entry at the onset of each collision event.

A recording is written to a temporary file and renamed at the end, so a crash never leaves a truncated
one. ``spawn=True`` streams to a Rerun viewer instead: the ``rerun`` installed beside the interpreter, else
the one on the PATH.
"""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from detector.episode.run import DetectorTrace, EpisodeResult
from detector.evaluation.residual import is_per_joint, residual_unit
from detector.exceptions import TestbedError
from detector.io._atomic import replaced
from detector.model.dynamics import AnalyticModel, as_serial_arm
from detector.robot.description import SerialArm

__all__ = ["write_recording", "recording_entities", "blueprint"]

_ARROW_M_PER_N = 0.01
_LINK_COLOR = (150, 160, 180)
_LINE_RADIUS_M = 0.02  # a link drawn as a line (no cylinder in its description) gets this thickness


def _joint_names(result: EpisodeResult) -> list[str]:
    return [f"joint {j + 1}" for j in range(result.q.shape[1])]


def _quat_z_to(u: np.ndarray) -> list[float]:
    """Quaternion (x, y, z, w) turning +z onto the unit vector u (Rerun's order)."""
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, u)
    s = np.linalg.norm(axis)
    if s < 1e-12:
        return [0.0, 0.0, 0.0, 1.0] if u[2] > 0 else [1.0, 0.0, 0.0, 0.0]
    angle = math.atan2(s, float(z @ u))
    axis = axis / s * math.sin(angle / 2)
    return [*axis.tolist(), math.cos(angle / 2)]


def recording_entities(result: EpisodeResult) -> dict[str, int]:
    """The entity paths a recording of ``result`` holds, with the rows each time-indexed one has."""
    n = len(result.t)
    scene = len(_scene_indices(result))
    out = {f"/world/arm/link{i + 1}": scene for i in range(result.q.shape[1])}
    out.update({"/world/ee": scene, "/world/push": scene, "/world/contact": scene})
    out.update({"/plots/q/actual": n, "/plots/q/desired": n, "/plots/qd": n, "/plots/tau_ext": n})
    for name, trace in result.detectors.items():
        out[f"/plots/residual/{name}"] = len(trace.t)
        out[f"/plots/threshold/{name}"] = 2
        out[f"/plots/armed/{name}"] = len(trace.t)
        if trace.parameters is not None:
            out[f"/plots/x_hat/{name}"] = len(trace.parameters_t)
    return out


def _scene_indices(result: EpisodeResult, scene_hz: float = 50.0) -> np.ndarray:
    dt = float(result.t[1] - result.t[0]) if len(result.t) > 1 else 1.0
    step = max(1, round(1.0 / (scene_hz * dt)))
    return np.arange(0, len(result.t), step)


def blueprint(result: EpisodeResult) -> rrb.Blueprint:
    """The viewer layout: the 3D scene beside the plots and the collision events."""
    plots = [
        rrb.TimeSeriesView(origin="/plots/q", name="q and q_d [rad]"),
        rrb.TimeSeriesView(origin="/plots/qd", name="qd [rad/s]"),
        rrb.TimeSeriesView(origin="/plots/tau_ext", name="true tau_ext = J_c^T F [N m]"),
    ]
    for name, tr in result.detectors.items():
        plots.append(
            rrb.TimeSeriesView(
                origin="/plots",
                contents=[f"/plots/residual/{name}", f"/plots/threshold/{name}"],
                name=f"residual {name} [{residual_unit(tr)}]",
            )
        )
    plots.append(rrb.TimeSeriesView(origin="/plots/armed", name="armed (1: alarms count)"))
    adaptive = [name for name, tr in result.detectors.items() if tr.parameters is not None]
    for name in adaptive:
        plots.append(rrb.TimeSeriesView(origin=f"/plots/x_hat/{name}", name=f"X_hat {name}"))
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(origin="/world", name="arm"), rrb.TextLogView(origin="/events", name="events")
            ),
            rrb.Grid(*plots),
            column_shares=[2, 3],
        ),
        collapse_panels=True,
    )


def _send(rec: rr.RecordingStream, entity: str, times: np.ndarray, values: np.ndarray, names: list[str]) -> None:
    rec.log(entity, rr.SeriesLines(names=names), static=True)
    rec.send_columns(
        entity, indexes=[rr.TimeColumn("time", duration=times)], columns=rr.Scalars.columns(scalars=values)
    )


MESH_FORMATS = (".stl", ".obj", ".glb", ".gltf")
"""The mesh files Rerun's ``Asset3D`` reads; a link whose visual meshes are in another format (COLLADA,
say) is drawn with its collision meshes where those are readable."""


def _readable_meshes(arm: SerialArm, link: int) -> list:
    """The meshes to draw for ``link`` (-1: the base): its visual ones if Rerun reads them all, else its
    collision ones if it reads those, else none (the cylinders or a line are drawn instead)."""
    meshes = [m for m in getattr(arm, "meshes", ()) if m.link == link]
    for kind in ("visual", "collision"):
        chosen = [m for m in meshes if m.kind == kind]
        if chosen and all(Path(m.path).suffix.lower() in MESH_FORMATS and Path(m.path).is_file() for m in chosen):
            return chosen
    return []


def _log_meshes(rec: rr.RecordingStream, entity: str, meshes: list) -> None:
    for k, mesh in enumerate(meshes):
        w, x, y, z = mesh.quat
        rec.log(
            f"{entity}/mesh{k}",
            rr.Transform3D(translation=mesh.position, quaternion=rr.Quaternion(xyzw=[x, y, z, w]), scale=mesh.scale),
            static=True,
        )
        rec.log(f"{entity}/mesh{k}", rr.Asset3D(path=mesh.path), static=True)


_COLLISION_ALPHA = 90


def _geom_shape(model: object, g: int, color: list[int]) -> object | None:
    """A MuJoCo geom as a Rerun archetype in the geom's own frame (None: a plane, or a kind not drawn)."""
    import mujoco

    kind, size = int(model.geom_type[g]), np.asarray(model.geom_size[g], dtype=float)  # type: ignore[attr-defined]
    kinds = mujoco.mjtGeom
    if kind == kinds.mjGEOM_BOX:
        return rr.Boxes3D(half_sizes=[size], colors=[color], fill_mode="solid")
    if kind in (kinds.mjGEOM_SPHERE, kinds.mjGEOM_ELLIPSOID):
        half = [size[0]] * 3 if kind == kinds.mjGEOM_SPHERE else size
        return rr.Ellipsoids3D(half_sizes=[half], colors=[color], fill_mode="solid")
    if kind == kinds.mjGEOM_CAPSULE:
        return rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], translations=[[0, 0, -size[1]]], colors=[color])
    if kind == kinds.mjGEOM_CYLINDER:
        return rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=[color], fill_mode="solid")
    if kind == kinds.mjGEOM_MESH:
        mesh = int(model.geom_dataid[g])  # type: ignore[attr-defined]
        v0, nv = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])  # type: ignore[attr-defined]
        f0, nf = int(model.mesh_faceadr[mesh]), int(model.mesh_facenum[mesh])  # type: ignore[attr-defined]
        return rr.Mesh3D(
            vertex_positions=model.mesh_vert[v0 : v0 + nv],  # type: ignore[attr-defined]
            triangle_indices=model.mesh_face[f0 : f0 + nf],  # type: ignore[attr-defined]
            albedo_factor=color,
        )
    return None


def _file_geometry(rec: rr.RecordingStream, arm: SerialArm) -> None:
    """Every geom of an arm simulated from its MJCF file, static, in the frame of the link it moves with
    (the base's under ``world/arm/base``): its pose at q = 0 in the link's frame (the MuJoCo body's moved to
    the joint, :mod:`detector.robot.mjcf_file`)."""
    import mujoco

    from detector.robot.mjcf_file import simulation_model

    model = simulation_model(arm)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    link_of_body = np.full(model.nbody, -1)
    for b in range(1, model.nbody):
        own = model.body_jntnum[b] > 0
        link_of_body[b] = int(model.body_jntadr[b]) if own else link_of_body[model.body_parentid[b]]
    for g in range(model.ngeom):
        link = int(link_of_body[model.geom_bodyid[g]])
        if link >= 0:
            body = int(model.jnt_bodyid[link])
            r_link = data.xmat[body].reshape(3, 3)
            o_link = data.xpos[body] + r_link @ model.jnt_pos[link]
        else:
            r_link, o_link = np.eye(3), np.zeros(3)
        r_geom = r_link.T @ data.geom_xmat[g].reshape(3, 3)
        p_geom = r_link.T @ (data.geom_xpos[g] - o_link)
        collision = model.geom_contype[g] != 0 or model.geom_conaffinity[g] != 0
        rgba = model.mat_rgba[model.geom_matid[g]] if model.geom_matid[g] >= 0 else model.geom_rgba[g]
        color = [round(255 * float(c)) for c in rgba[:3]] + [_COLLISION_ALPHA if collision else 255]
        shape = _geom_shape(model, g, color)
        if shape is None:
            continue
        parent = f"/world/arm/link{link + 1}/geom" if link >= 0 else "/world/arm/base"
        entity = f"{parent}/{'collision' if collision else 'visual'}/{g}"
        rec.log(entity, rr.Transform3D(translation=p_geom, mat3x3=r_geom), static=True)
        rec.log(entity, shape, static=True)


def _link_geometry(rec: rr.RecordingStream, arm: SerialArm) -> None:
    """Each link's solids in its body frame, static: an MJCF file's own geoms (:func:`_file_geometry`), else
    the description's meshes where Rerun can read them (:func:`_readable_meshes`), else its cylinders,
    else a line to the next joint (to the end-effector for the last link)."""
    if arm.simulates_file:
        _file_geometry(rec, arm)
        return
    base = _readable_meshes(arm, -1)
    if base:
        _log_meshes(rec, "/world/arm/base", base)
    for i in range(arm.n):
        cylinders = [c for c in arm.visuals if c.link == i]
        entity = f"/world/arm/link{i + 1}/geom"
        meshes = _readable_meshes(arm, i)
        if meshes:
            _log_meshes(rec, entity, meshes)
        elif cylinders:
            starts = np.array([c.start for c in cylinders], dtype=float)
            ends = np.array([c.end for c in cylinders], dtype=float)
            lengths = np.linalg.norm(ends - starts, axis=1)
            axes = (ends - starts) / np.where(lengths > 0, lengths, 1.0)[:, None]
            rec.log(
                entity,
                rr.Cylinders3D(
                    lengths=lengths,
                    radii=[c.radius for c in cylinders],
                    centers=(starts + ends) / 2,
                    quaternions=[_quat_z_to(u) for u in axes],
                    colors=[_LINK_COLOR] * len(cylinders),
                ),
                static=True,
            )
        else:
            tip = arm.joints[i + 1].position if i + 1 < arm.n else arm.ee.position
            rec.log(
                entity,
                rr.LineStrips3D([[(0.0, 0.0, 0.0), tip]], radii=[_LINE_RADIUS_M], colors=[_LINK_COLOR]),
                static=True,
            )


def _push_arrows(model: AnalyticModel, result: EpisodeResult, idx: np.ndarray) -> tuple[np.ndarray, ...]:
    """At the scene samples ``idx``: per sample how many pushes act, and for each acting push its contact
    point [m] (world, at the true q) and its force [N] (world)."""
    ts = result.t[idx]
    q = result.q[idx]
    counts = np.zeros(len(idx), dtype=np.int64)
    rows: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # (sample, origin, force)
    for push in result.config.pushes:
        if not np.any(push.force_world):
            continue
        # The physics steps [round(onset/dt), round(end/dt)) of Push.window_steps, at the logged times.
        acting = np.flatnonzero((ts >= push.onset_s - 1e-9) & (ts < push.end_s - 1e-9))
        if acting.size:
            counts[acting] += 1
            origins = model.point_positions(q[acting], push.point)
            rows.append((acting, origins, np.tile(push.force_world, (acting.size, 1))))
    if not rows:
        return counts, np.zeros((0, 3)), np.zeros((0, 3))
    sample = np.concatenate([r[0] for r in rows])
    order = np.argsort(sample, kind="stable")  # the columns go sample by sample
    return counts, np.concatenate([r[1] for r in rows])[order], np.concatenate([r[2] for r in rows])[order]


def _log(rec: rr.RecordingStream, result: EpisodeResult, scene_hz: float) -> None:
    arm = as_serial_arm(result.config.arm)
    model = AnalyticModel(result.config.arm)
    t = result.t
    joints = _joint_names(result)
    rec.send_blueprint(blueprint(result))
    rec.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    # The arm: static solids in each body frame, the body poses at scene_hz.
    idx = _scene_indices(result, scene_hz)
    ts = t[idx]
    rot, org = model.body_poses(result.q[idx])
    _link_geometry(rec, arm)
    for i in range(arm.n):
        rec.send_columns(
            f"/world/arm/link{i + 1}",
            indexes=[rr.TimeColumn("time", duration=ts)],
            columns=rr.Transform3D.columns(translation=org[:, i], mat3x3=rot[:, i]),
        )
    rec.log("/world/path/desired", rr.LineStrips3D([result.ee_des[idx]], colors=[(80, 160, 255)]), static=True)
    rec.log("/world/path/actual", rr.LineStrips3D([result.ee[idx]], colors=[(255, 140, 40)]), static=True)
    rec.send_columns(
        "/world/ee",
        indexes=[rr.TimeColumn("time", duration=ts)],
        columns=rr.Points3D.columns(positions=result.ee[idx], radii=np.full(len(idx), 0.02)),
    )
    counts, origins, forces = _push_arrows(model, result, idx)
    rec.send_columns(
        "/world/push",
        indexes=[rr.TimeColumn("time", duration=ts)],
        columns=rr.Arrows3D.columns(origins=origins, vectors=forces * _ARROW_M_PER_N).partition(counts),
    )
    rec.send_columns(
        "/world/contact",
        indexes=[rr.TimeColumn("time", duration=ts)],
        columns=rr.Points3D.columns(
            positions=origins, radii=np.full(len(origins), 0.03), colors=np.tile((220, 40, 40), (len(origins), 1))
        ).partition(counts),
    )
    # Time series at the full rate.
    _send(rec, "/plots/q/actual", t, result.q, [f"q {j}" for j in joints])
    _send(rec, "/plots/q/desired", t, result.q_des, [f"q_d {j}" for j in joints])
    _send(rec, "/plots/qd", t, result.qd, [f"qd {j}" for j in joints])
    _send(rec, "/plots/tau_ext", t, result.tau_ext, [f"tau_ext {j}" for j in joints])
    n = len(joints)
    for name, trace in result.detectors.items():
        _log_detector(
            rec, name, trace, joints if is_per_joint(name, trace.residual.shape[1], n, residual_unit(trace)) else None
        )
    rec.reset_time()


def _log_detector(rec: rr.RecordingStream, name: str, trace: DetectorTrace, joints: list[str] | None) -> None:
    """One detector's residual, thresholds, arming, X_hat and collision events; ``joints`` names the
    entries of a residual per joint, None for a residual of one number (one series, ``r [unit]``)."""
    unit = residual_unit(trace)
    entries = [f"r {j}" for j in joints] if joints is not None else [f"r [{unit}]"]
    _send(rec, f"/plots/residual/{name}", trace.t, trace.residual, entries)
    tags = joints if joints is not None else [f"[{unit}]"]
    labels = [f"+T {j}" for j in tags] + [f"-T {j}" for j in tags]
    if trace.threshold_series is not None:  # thresholds that follow the state, sample by sample
        series = trace.threshold_series
        _send(rec, f"/plots/threshold/{name}", trace.t, np.concatenate([series, -series], axis=1), labels)
    else:
        thr = np.asarray(trace.metrics.thresholds)  # one per entry (the spec may give one for all)
        ends = np.array([trace.t[0], trace.t[-1]])
        _send(rec, f"/plots/threshold/{name}", ends, np.tile(np.concatenate([thr, -thr]), (2, 1)), labels)
    # 1 once the detector is armed (its alarms count), 0 before; all 0 when it never is.
    t_armed = trace.metrics.armed_at_s
    armed = np.zeros(len(trace.t)) if t_armed is None else (trace.t - trace.t[0] >= t_armed - 1e-12).astype(float)
    _send(rec, f"/plots/armed/{name}", trace.t, armed[:, None], ["armed"])
    if trace.parameters is not None:
        _send(rec, f"/plots/x_hat/{name}", trace.parameters_t, trace.parameters, list(trace.base_names))
    for event in trace.metrics.events:
        rec.set_time("time", duration=event.onset_s)
        peaks = ", ".join(f"{v:+.2f}" for v in event.peak_residual)
        if joints is not None:
            text = (
                f"{name}: collision at {event.onset_s:.3f} s, joints {list(event.joints)}, peaks [{peaks}] N m, "
                f"isolated to link {event.isolated_link}"
            )
        else:  # one number: no joints, no link
            text = f"{name}: collision at {event.onset_s:.3f} s, peak {peaks} {unit}"
        rec.log(f"/events/{name}", rr.TextLog(text, level=rr.TextLogLevel.WARN))


def write_recording(
    result: EpisodeResult, path: str | Path, name: str = "episode", scene_hz: float = 50.0, spawn: bool = False
) -> Path | None:
    """Write ``result`` to ``path`` as a Rerun recording (or stream it to a viewer with ``spawn``).

    Returns the path written, or None when spawning.
    """
    rec = rr.RecordingStream("collision-testbed", recording_id=f"{name}-{os.getpid()}")
    rec.send_recording_name(name)
    if spawn:
        # The viewer installed beside this interpreter (.venv/bin/rerun), found without an activated venv.
        beside = Path(sys.executable).with_name("rerun")
        try:
            rr.spawn(recording=rec, executable_path=str(beside) if beside.is_file() else None)
            _log(rec, result, scene_hz)
            rec.flush()
        except Exception as exc:  # rerun raises plain exceptions when no viewer starts (no display, say)
            message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise TestbedError(
                f"cannot stream to a Rerun viewer ({message}); run without --spawn and open recording.rrd later"
            ) from exc
        return None
    path = Path(path)
    with replaced(path) as tmp:
        rec.save(tmp)
        _log(rec, result, scene_hz)
        rec.flush()
        rec.disconnect()
    return path
