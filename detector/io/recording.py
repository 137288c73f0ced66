"""The Rerun recording of an episode (``recording.rrd``), written with Rerun's columnar API.

What is in it (entity paths; ``time`` is the one timeline, in seconds):

- ``world/arm/link{1,2,3}``: each link's pose, with its cylinder under ``.../geom``; ``world/ee`` the
  end-effector; ``world/path/desired`` and ``world/path/actual`` the two paths as lines; ``world/push`` an
  arrow at the end-effector while a push acts (1 cm per N). The 3D scene is decimated to ``scene_hz``.
- ``plots/q/actual``, ``plots/q/desired``, ``plots/qd``, ``plots/tau_ext`` (the true J^T F),
  ``plots/residual/<detector>`` with ``plots/threshold/<detector>`` (+T and -T), and
  ``plots/x_hat/<detector>`` for the adaptive detectors: every physics (or detector) sample.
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

from detector.episode.run import EpisodeResult
from detector.exceptions import TestbedError
from detector.io._atomic import replaced
from detector.model.dynamics import AnalyticModel
from detector.robot.arm import N_JOINTS

__all__ = ["write_recording", "recording_entities", "blueprint"]

_JOINTS = [f"joint {j + 1}" for j in range(N_JOINTS)]
_ARROW_M_PER_N = 0.01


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
    out = {f"/world/arm/link{i + 1}": scene for i in range(N_JOINTS)}
    out.update({"/world/ee": scene, "/world/push": scene})
    out.update({"/plots/q/actual": n, "/plots/q/desired": n, "/plots/qd": n, "/plots/tau_ext": n})
    for name, trace in result.detectors.items():
        out[f"/plots/residual/{name}"] = len(trace.t)
        out[f"/plots/threshold/{name}"] = 2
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
        rrb.TimeSeriesView(origin="/plots/tau_ext", name="true tau_ext [N m]"),
    ]
    for name in result.detectors:
        plots.append(
            rrb.TimeSeriesView(
                origin="/plots",
                contents=[f"/plots/residual/{name}", f"/plots/threshold/{name}"],
                name=f"residual {name} [N m]",
            )
        )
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


def _log(rec: rr.RecordingStream, result: EpisodeResult, scene_hz: float) -> None:
    arm = result.config.arm
    model = AnalyticModel(arm)
    t = result.t
    rec.send_blueprint(blueprint(result))
    rec.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    # The arm: static cylinders in each body frame, the body poses at scene_hz.
    idx = _scene_indices(result, scene_hz)
    ts = t[idx]
    rot, org = model.body_poses(result.q[idx])
    for i in range(N_JOINTS):
        axis = arm.link_axis(i)
        rec.log(
            f"/world/arm/link{i + 1}/geom",
            rr.Cylinders3D(
                lengths=[arm.lengths[i]],
                radii=[arm.radii[i]],
                centers=[axis * arm.lengths[i] / 2],
                quaternions=[_quat_z_to(axis)],
                colors=[(150, 160, 180)],
            ),
            static=True,
        )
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
    force = result.force[idx]
    active = np.any(force != 0.0, axis=1)
    rec.send_columns(
        "/world/push",
        indexes=[rr.TimeColumn("time", duration=ts)],
        columns=rr.Arrows3D.columns(origins=result.ee[idx][active], vectors=force[active] * _ARROW_M_PER_N).partition(
            active.astype(np.int64)
        ),
    )
    # Time series at the full rate.
    _send(rec, "/plots/q/actual", t, result.q, [f"q {j}" for j in _JOINTS])
    _send(rec, "/plots/q/desired", t, result.q_des, [f"q_d {j}" for j in _JOINTS])
    _send(rec, "/plots/qd", t, result.qd, [f"qd {j}" for j in _JOINTS])
    _send(rec, "/plots/tau_ext", t, result.tau_ext, [f"tau_ext {j}" for j in _JOINTS])
    for name, trace in result.detectors.items():
        _send(rec, f"/plots/residual/{name}", trace.t, trace.residual, [f"r {j}" for j in _JOINTS])
        thr = np.asarray(trace.spec.thresholds)
        ends = np.array([trace.t[0], trace.t[-1]])
        _send(
            rec,
            f"/plots/threshold/{name}",
            ends,
            np.tile(np.concatenate([thr, -thr]), (2, 1)),
            [f"+T {j}" for j in _JOINTS] + [f"-T {j}" for j in _JOINTS],
        )
        if trace.parameters is not None:
            _send(rec, f"/plots/x_hat/{name}", trace.parameters_t, trace.parameters, list(trace.base_names))
        for event in trace.metrics.events:
            rec.set_time("time", duration=event.onset_s)
            peaks = ", ".join(f"{v:+.2f}" for v in event.peak_residual)
            rec.log(
                f"/events/{name}",
                rr.TextLog(
                    f"{name}: collision at {event.onset_s:.3f} s, joints {list(event.joints)}, peaks [{peaks}] N m, "
                    f"isolated to link {event.isolated_link}",
                    level=rr.TextLogLevel.WARN,
                ),
            )
    rec.reset_time()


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
