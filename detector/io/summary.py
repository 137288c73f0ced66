"""``summary.json`` of a run, and the short table printed to stdout.

The document (fields may be added; these stay). ``[n]`` is a list with one entry per joint of the arm
(``robot.joints`` of them: 3 for the paper's), ``[3]`` one per world axis, ``[w]`` one per entry of the
detector's residual: ``[n]`` for a residual per joint, a list of one for a residual that is one number
(``"per_joint": false``, :mod:`detector.evaluation.residual`), whose ``isolated_link``,
``isolation_correct`` and identification errors are always null (one number cannot say which link or which
force)::

    {"scenario": {"name", "description", "source"},
     "robot": {"name", "joints": n, "joint_names": [n], "points": ["link1", ..., "ee"], "source",
               "file": path | null, "simulated": "file" | "generated MJCF",
               "timestep_s", "integrator", "effort_limit_nm": [n] (null: none), "armature": [n],
               "notes": ["what the testbed did to the robot's file", ...]},   # the simulated arm
     "parameters": {"episode": {...}, "detectors": {...}},      # every parameter actually used
     "software": {"python", "numpy", "mujoco", ...},
     "engine": "compiled" | "reference", "wall_time_s": ...,
     "tracking": {"max_abs_joint_error_rad": [n], "max_ee_error_m": ...,    # outside the push windows
                  "bound_rad", "saturated_s": [n], "longest_saturation_s": [n], "saturation_bound_s",
                  "contact_s", "first_contact_s", "failure": null | "the failure the run went on past"},
     "detectors": {"<name>": {
         "kind", "thresholds": [w],         # the fixed ones; with state_thresholds, each push's at its onset
         "unit": "N m" | "W" | ...,         # the residual's
         "per_joint": true | false,         # false: the residual is one number (w = 1)
         "state_thresholds": null | "what they add",
         "contact_free_max_abs_residual": [w],
         "false_alarms": {"count", "times_s": [...], "total_time_s"},      # once armed
         "armed_at_s": t | null,            # time to arm since the start (null: never armed)
         "unarmed_alarms": {"count", "times_s": [...], "total_time_s"},   # before arming
         "unexpected_loads": {"count", "times_s": [...], "total_time_s"}, # at an unannounced load change
         "announced_loads": {"count", "times_s": [...], "total_time_s"},  # in an announced one's window
         "pushes": [{"onset_s", "duration_s", "force_N": [3], "point", "link", "detected",
                     "delay_ms" (or null), "joints": [...], "peak_residual": [w],
                     "isolated_link" (or null), "isolation_correct" (or null),
                     "force_estimate_error_N" (or null), "force_estimate_error_isolated_N" (or null),
                     "alarm_at_onset", "armed", "thresholds": [w]}],
         "events": [{"onset_s", "end_s", "joints", "peak_residual": [w], "isolated_link" (or null)}],
         "diverged_at_s": null | t, "divergence": null | message,     # on_divergence = "record"
         "parameters": null | {"names": [...], "final": [...], "true": [...], "final_error_max_abs"}}}}
"""

from __future__ import annotations

import math
import platform
from importlib import metadata
from typing import Any

import numpy as np

from detector.episode.run import EpisodeResult
from detector.evaluation.metrics import push_windows
from detector.evaluation.residual import JOINT_UNIT, residual_unit
from detector.io.scenario import Scenario
from detector.model.dynamics import as_serial_arm
from detector.robot.description import EE

__all__ = ["SUMMARY_DETECTOR_FIELDS", "summarize", "software_versions", "push_table", "validate_summary"]

SUMMARY_DETECTOR_FIELDS = ("thresholds", "contact_free_max_abs_residual", "false_alarms", "pushes")
_PUSH_FIELDS = ("onset_s", "duration_s", "force_N", "detected", "delay_ms", "joints", "peak_residual")
_PUSH_FIELDS += ("force_estimate_error_N",)


def software_versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for dist in ("collision-testbed", "numpy", "mujoco", "pin", "rerun-sdk", "numba", "matplotlib"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:  # pragma: no cover - all are dependencies
            out[dist] = "not installed"
    return out


def _json(value: Any) -> Any:
    """JSON-safe: tuples to lists, numpy scalars to Python, NaN and inf to None (JSON has neither)."""
    if isinstance(value, dict):
        return {str(k): _json(v) for k, v in value.items()}
    if isinstance(value, list | tuple | np.ndarray):
        return [_json(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def summarize(scenario: Scenario, result: EpisodeResult, engine: str) -> dict[str, Any]:
    """The summary document of one run."""
    n = result.q.shape[1]
    arm = as_serial_arm(result.config.arm)
    free = ~push_windows(result.t, result.config.pushes, result.config.settle_s)
    joint_err = np.abs(result.q - result.q_des)[free]
    ee_err = np.linalg.norm(result.ee - result.ee_des, axis=1)[free]
    end = float(result.t[-1]) if len(result.t) else 0.0
    detectors = {}
    for name, trace in result.detectors.items():
        rule = trace.spec.state_thresholds
        entry = {
            "kind": trace.spec.kind,
            **trace.metrics.to_dict(),
            "unit": residual_unit(trace),
            "state_thresholds": rule.describe() if rule is not None and rule.active else None,
        }
        entry["diverged_at_s"] = trace.diverged_at_s
        entry["divergence"] = trace.divergence
        if trace.parameters is not None:
            truth = result.true_parameters(name, end)
            final = trace.parameters[-1]
            entry["parameters"] = {
                "names": list(trace.base_names),
                "initial": trace.parameters[0].tolist(),
                "final": final.tolist(),
                "true": truth.tolist(),
                "final_error_max_abs": float(np.max(np.abs(final - truth))),
            }
        else:
            entry["parameters"] = None
        detectors[name] = entry
    return _json(
        {
            "scenario": {"name": scenario.name, "description": scenario.description, "source": scenario.source},
            "robot": robot_section(arm, result),
            "parameters": scenario.to_dict(),
            "software": software_versions(),
            "engine": engine,
            "wall_time_s": result.wall_time_s,
            "mujoco_warnings": result.mujoco_warnings,
            "tracking": {
                "max_abs_joint_error_rad": joint_err.max(axis=0) if joint_err.size else [0.0] * n,
                "max_ee_error_m": float(ee_err.max()) if ee_err.size else 0.0,
                **_arm_state(result),
            },
            "detectors": detectors,
        }
    )


def robot_section(arm: Any, result: EpisodeResult) -> dict[str, Any]:
    """The simulated robot as the summary records it: what it is, where it comes from, how it is simulated
    and what the testbed changed in its file."""
    state = result.arm_state
    return {
        "name": arm.name,
        "joints": arm.n,
        "joint_names": [j.name for j in arm.joints],
        "points": [p.name for p in arm.points],
        "source": arm.source,
        "file": arm.model_file.path if arm.model_file is not None else None,
        "simulated": "file" if arm.simulates_file else "generated MJCF",
        "timestep_s": None if state is None else state.timestep_s,
        "integrator": None if state is None else state.integrator,
        "effort_limit_nm": list(arm.effort_limits),
        "armature": list(arm.armature),
        "notes": list(arm.notes),
    }


def _arm_state(result: EpisodeResult) -> dict[str, Any]:
    state, bounds = result.arm_state, result.config.tracking
    if state is None:
        return {}
    return {
        "bound_rad": bounds.max_error_rad,
        "saturated_s": list(state.saturated_s),
        "longest_saturation_s": list(state.longest_saturation_s),
        "saturation_bound_s": bounds.max_saturation_s,
        "contact_s": state.contact_s,
        "first_contact_s": state.first_contact_s,
        "failure": state.failure,
    }


def validate_summary(summary: dict[str, Any]) -> list[str]:
    """The documented fields missing or of the wrong shape (empty when the document is valid)."""
    problems = []
    for key in ("scenario", "parameters", "software", "wall_time_s", "detectors"):
        if key not in summary:
            problems.append(f"missing '{key}'")
    # A document written before ``robot`` was added is of the paper's 3-joint arm.
    n = summary.get("robot", {}).get("joints", 3)
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        problems.append(f"robot.joints: not a whole number >= 1, got {n!r}")
        n = None
    for name, det in summary.get("detectors", {}).items():
        for key in SUMMARY_DETECTOR_FIELDS:
            if key not in det:
                problems.append(f"detectors.{name}: missing '{key}'")
        # A document written before residuals of one number is per joint throughout.
        w, what = (n, "one per joint") if det.get("per_joint", True) else (1, "the residual is one number")
        for key in ("thresholds", "contact_free_max_abs_residual"):
            if w is not None and key in det and (not isinstance(det[key], list) or len(det[key]) != w):
                problems.append(f"detectors.{name}.{key}: not a list of {w} ({what})")
        fa = det.get("false_alarms", {})
        if not {"count", "times_s"} <= set(fa):
            problems.append(f"detectors.{name}.false_alarms: needs count and times_s")
        for i, push in enumerate(det.get("pushes", [])):
            for key in _PUSH_FIELDS:
                if key not in push:
                    problems.append(f"detectors.{name}.pushes[{i}]: missing '{key}'")
            if push.get("detected") is False and push.get("delay_ms") is not None:
                problems.append(f"detectors.{name}.pushes[{i}]: undetected push with a delay")
            if not det.get("per_joint", True) and push.get("isolated_link") is not None:
                problems.append(f"detectors.{name}.pushes[{i}]: a residual of one number isolated to a link")
            peaks = push.get("peak_residual")
            if w is not None and isinstance(peaks, list) and len(peaks) != w:
                problems.append(f"detectors.{name}.pushes[{i}].peak_residual: not a list of {w} ({what})")
    return problems


def _armed_at(det: dict[str, Any]) -> str:
    """A detector's time to arm as the console shows it (a document from before arming: armed at 0)."""
    t = det.get("armed_at_s", 0.0)
    return "never" if t is None else f"{t:.2f} s"


def _tracking_lines(summary: dict[str, Any]) -> list[str]:
    """What the arm itself did: its largest contact-free error, its saturated joints, a failure passed."""
    t = summary.get("tracking", {})
    if "bound_rad" not in t:
        return []
    err = max(t["max_abs_joint_error_rad"], default=0.0)
    line = f"tracking: largest contact-free error {err * 1e3:.3g} mrad (bound {t['bound_rad']:g} rad)"
    saturated = [f"joint {j + 1} {s:.3g} s" for j, s in enumerate(t["saturated_s"]) if s > 0.0]
    line += "; on an effort limit: " + (", ".join(saturated) if saturated else "never")
    lines = [line]
    if t.get("contact_s"):
        lines.append(f"contacts of the arm's geometry: {t['contact_s']:.3g} s from t = {t['first_contact_s']:.3f} s")
    if t.get("failure"):
        lines.append(f"NOT A RESULT (tracking.allow): {t['failure']}")
    return lines


def _push_row(i: int, name: str, det: dict[str, Any], width: int, isolation: bool) -> str:
    """Push ``i`` of one detector as a row of :func:`push_table`. A residual of one number has no joints and
    no isolation (``-``); a peak in another unit than N m carries it."""
    p = det["pushes"][i]
    per_joint = det.get("per_joint", True)
    delay = "-" if p["delay_ms"] is None else f"{p['delay_ms']:.0f}"
    if p.get("alarm_at_onset"):
        delay += "*"
    if p.get("armed") is False:
        delay += "~"
    joints = (",".join(map(str, p["joints"])) if per_joint else "") or "-"
    peaks = " ".join(f"{v:+7.2f}" for v in p["peak_residual"])
    unit = det.get("unit", JOINT_UNIT)
    if unit != JOINT_UNIT:
        peaks += f" {unit}"
    row = f"{i + 1:<5} {name:<11} {'yes' if p['detected'] else 'no':<9} {delay:>10}  {joints:<{width}}  "
    if isolation:
        iso = "-" if p.get("isolated_link") is None else f"link {p['isolated_link']}"
        row += f"{iso + ('!' if p.get('isolation_correct') is False else ''):<8}  "
    return row + peaks


def push_table(summary: dict[str, Any]) -> str:
    """Per push and detector: detected, delay, joints, peaks (the table ``run`` prints).

    Then the false alarms (once armed), the time each detector took to arm and the alarms before it,
    which are not false alarms (:mod:`detector.evaluation.arming`).

    Pushes all at the end-effector (the paper's) give the paper's table; a push at another point adds a
    column naming each detector's isolated link (``!`` where it is not the push's). A detector whose
    residual is one number shows ``-`` for its joints and isolation, and its peak with the residual's unit
    when that is not N m.
    """
    dets = summary["detectors"]
    n_pushes = max((len(d["pushes"]) for d in dets.values()), default=0)
    pushes = [next(d["pushes"][i] for d in dets.values() if len(d["pushes"]) > i) for i in range(n_pushes)]
    isolation = any(p.get("point", EE) != EE for p in pushes)
    width = max([6] + [len(",".join(map(str, p["joints"]))) for d in dets.values() for p in d["pushes"]])
    head = f"push  detector    detected  delay [ms]  {'joints':<{width}}  "
    lines = [head + ("isolated  " if isolation else "") + "peak residual [N m]"]
    for i in range(n_pushes):
        for name, det in dets.items():
            lines.append(_push_row(i, name, det, width, isolation))
    if n_pushes == 0:
        lines.append("(no pushes)")
    lines.extend(_tracking_lines(summary))
    fa = ", ".join(f"{name} {det['false_alarms']['count']}" for name, det in dets.items())
    lines.append(f"false alarms: {fa}")
    lines.append("armed at: " + ", ".join(f"{name} {_armed_at(det)}" for name, det in dets.items()))
    following = [(name, rule) for name, det in dets.items() if (rule := det.get("state_thresholds"))]
    if following:
        lines.append("thresholds that follow the state: " + "; ".join(f"{name} {rule}" for name, rule in following))
    unarmed = [(name, u) for name, det in dets.items() if (u := det.get("unarmed_alarms", {})).get("count")]
    if unarmed:
        text = ", ".join(f"{name} {u['count']} ({u['total_time_s']:.2f} s)" for name, u in unarmed)
        lines.append(f"alarms before arming (not false alarms): {text}")
    for key, what in (
        ("unexpected_loads", "at an unannounced load change"),
        ("announced_loads", "in an announced one"),
    ):
        loads = [(name, u) for name, det in dets.items() if (u := det.get(key, {})).get("count")]
        if loads:
            text = ", ".join(f"{name} {u['count']} ({u['total_time_s']:.2f} s)" for name, u in loads)
            lines.append(f"alarms {what} (not false alarms): {text}")
    for name, det in dets.items():
        if det.get("diverged_at_s") is not None:
            lines.append(f"{name} diverged at t = {det['diverged_at_s']:.3f} s and stopped: {det['divergence']}")
    if any(p.get("alarm_at_onset") for d in dets.values() for p in d["pushes"]):
        lines.append("* already in alarm when the push began")
    if any(p.get("armed") is False for d in dets.values() for p in d["pushes"]):
        lines.append("~ not yet armed when the push began")
    if isolation:
        at = ", ".join(f"{i + 1} at {p.get('point', EE)} (link {p.get('link')})" for i, p in enumerate(pushes))
        lines.append(f"pushes {at}; ! isolated to another link")
    return "\n".join(lines)
