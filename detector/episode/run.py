"""One episode: MuJoCo steps the arm under the controller while the detectors watch (paper section 4.5).

Data flows one way: simulator -> sensors -> controller and detectors -> logs. The compiled detectors step
inside the physics step (:mod:`detector.episode.loop`), so their alarms are known at the step they
happen; the detectors are passive (nothing they compute reaches the arm), so several run side by side on
the same simulated motion. What an episode is lives in :mod:`.spec`, what it produced in :mod:`.result`,
its preparation in :mod:`.plan` and the detectors' plumbing in :mod:`.detect`; this module runs it.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Sequence

import numpy as np

from detector.control.controller import control_law
from detector.episode import detect, loop
from detector.episode.loop import LOG_CARTESIAN, LOG_JOINT, ChunkInputs, Logs, LoopState, MjViews, StepConfig
from detector.episode.plan import Plan, available_memory_bytes, validate_episode
from detector.episode.result import ArmState, DetectorTrace, EpisodeResult
from detector.episode.spec import (
    LOG_FIELDS,
    DetectorSpec,
    EpisodeConfig,
    build_detector,
    check_schedule,
    detector_model,
    model_has_coulomb,
)
from detector.evaluation.metrics import ResidualRecord, evaluate
from detector.exceptions import DivergenceError, SensorError, TrackingError
from detector.robot.mjcf_file import INTEGRATORS
from detector.sim.simulator import physics_error

INTEGRATOR_NAMES = {int(v): k for k, v in INTEGRATORS.items()}

__all__ = [
    "DetectorSpec",
    "EpisodeConfig",
    "DetectorTrace",
    "EpisodeResult",
    "ArmState",
    "run_episode",
    "validate_episode",
    "build_detector",
    "detector_model",
    "model_has_coulomb",
    "check_schedule",
    "available_memory_bytes",
    "LOG_FIELDS",
]


def run_episode(
    config: EpisodeConfig,
    detectors: Sequence[DetectorSpec],
    progress: Callable[[float], None] | None = None,
) -> EpisodeResult:
    """Simulate one episode with the given detectors side by side.

    Args:
        config: the scenario.
        detectors: the detectors (names must differ).
        progress: called with the fraction done, after every chunk of simulated time.

    Raises:
        InvalidParameterError: duplicate detector names, arms of different sizes, a push at a point the
            arm does not have.
        TrajectoryError: the path is out of reach or singular somewhere in the episode (checked every
            10 ms before the simulation starts).
        SensorError: a sensor reading is not finite.
        PhysicsError: MuJoCo warned or the state became non-finite.
        DivergenceError: a detector with ``on_divergence = "stop"`` diverged.
    """
    wall_start = time.perf_counter()
    plan = Plan(config, detectors)
    raw = _simulate(plan, progress)
    return _assemble(plan, raw, time.perf_counter() - wall_start)


def loop_records(plan: Plan) -> tuple[MjViews, StepConfig, LoopState]:
    """The step loop's views of MuJoCo's memory, its configuration and its state, for ``plan``."""
    config, sim, dt, n = plan.config, plan.sim, plan.dt, plan.n
    model, data = sim.model, sim.data
    lat = config.sensors.latency_steps
    mj = MjViews(
        model=np.uint64(model._address),
        data=np.uint64(data._address),
        sensordata=data.sensordata,
        ctrl=data.ctrl,
        xfrc_applied=data.xfrc_applied,
        xpos=data.xpos,
        xmat=data.xmat,
        xipos=data.xipos,
        site_xpos=data.site_xpos,
        qpos=data.qpos,
        qvel=data.qvel,
        warnings=sim.warning_counts,
        dof_damping=model.dof_damping,
    )
    cfg = StepConfig(
        dt=dt,
        decimation=plan.decimation,
        latency=lat,
        quantum=plan.sensors.quantum_rad,
        log_every=plan.log_every,
        ee_site=sim.site_id("ee"),
        law=control_law(plan.controller_model, config.gains),
        push_body=np.array([b for b, _ in plan.push_points], dtype=np.int64),
        push_point=np.array([p for _, p in plan.push_points], dtype=float).reshape(-1, 3),
        viscous0=np.array(plan.arm.viscous_friction, dtype=float),
        viscous_rate=np.array(plan.changes.viscous_friction_rate, dtype=float),
        drift=bool(any(plan.changes.viscous_friction_rate)),
        effort=np.array(plan.arm.effort_limits, dtype=float),
        track_bound=config.tracking.max_error_rad,
        saturation_steps=max(1, round(config.tracking.max_saturation_s / dt)),
        stop_on_failure=not config.tracking.allow,
        contact_sensor=plan.sim.contact_sensor,
    )
    st = LoopState(
        state_ring=np.zeros((lat + 1, 2 * n)),
        torque_ring=np.zeros((lat + 1, n)),
        counters=np.zeros(2, dtype=np.int64),
        q_s=np.zeros(n),
        qd_s=np.zeros(n),
        tau_s=np.zeros(n),
        tau=np.zeros(n),
        tau_ext=np.zeros(n),
        cmd=np.zeros(n),
        rot=np.zeros((n, 3, 3)),
        org=np.zeros((n, 3)),
        chain=np.zeros((n, 2 * n + 2, 6)),
        point=np.zeros(3),
        jacp=np.zeros((3, model.nv)),
        jacr=np.zeros((3, model.nv)),
        status=np.zeros(4, dtype=np.int64),
        track=np.zeros(n),
        saturation=np.zeros((3, n), dtype=np.int64),
        contacts=np.array([0, -1], dtype=np.int64),
        failure=np.zeros(4, dtype=np.int64),
    )
    return mj, cfg, st


def _simulate(plan: Plan, progress: Callable[[float], None] | None) -> dict:
    """The episode, chunk by chunk: the compiled step loop with the compiled detectors inside it, then the
    Python detectors over the chunk's samples."""
    config, dt, n = plan.config, plan.dt, plan.n
    plan.trajectory.check(config.duration_s)
    plan.trajectory.reset()
    logs = Logs(np.zeros((len(LOG_JOINT), plan.n_log, n)), np.zeros((len(LOG_CARTESIAN), plan.n_log, 3)))
    mj, cfg, st = loop_records(plan)
    out = detect.build_outputs(plan, st)
    det_q = np.zeros((plan.n_det, n))
    det_qd = np.zeros((plan.n_det, n)) if plan.keeps_velocity else None
    per_chunk = -(-loop.CHUNK_STEPS // plan.decimation) + 1
    stream = loop.Stream(np.zeros((per_chunk, n)), np.zeros((per_chunk, n)), np.zeros((per_chunk, n)))
    chunk = loop.ChunkRunner(mj, cfg, st, logs, stream, out.loop)
    plan.reset()
    splits = [plan.payload_step] if plan.payload_step is not None and plan.payload_step < plan.n_steps else []
    bounds = sorted({*range(0, plan.n_steps, loop.CHUNK_STEPS), plan.n_steps, *splits})
    for k0, k1 in itertools.pairwise(bounds):
        if k0 == plan.payload_step:
            plan.attach_payload()
        desired, ee_desired = plan.trajectory.sample(np.arange(k0, k1) * dt)
        inputs = ChunkInputs(
            desired=desired,
            ee_desired=ee_desired,
            force=plan.force_rows(k0, k1),
            noise=plan.sensors.noise(k1 - k0),
            free=plan.contact_free(k0, k1),
        )
        m = int(chunk((k0, k1), inputs))
        i0 = int(st.counters[1]) - m
        det_q[i0 : i0 + m] = stream.q[:m]
        if det_qd is not None:
            det_qd[i0 : i0 + m] = stream.qd[:m]
        detect.collect_divergences(plan, out, int(st.counters[1]))
        if st.status[0] != loop.OK:
            _raise_status(plan, st, out)
        report = None if progress is None else _progress_within(progress, plan, k0, k1, m)
        detect.run_python(plan, out, stream, i0, m, report)
        if progress is not None:
            progress(k1 / plan.n_steps)
    return {
        "log": {name: logs.joint[i] for i, name in enumerate(LOG_JOINT)}
        | {name: logs.cartesian[i] for i, name in enumerate(LOG_CARTESIAN)},
        "residuals": out.residuals,
        "parameters": out.parameters,
        "adapting": out.adapting,
        "q_sensed": det_q,
        "qd_sensed": det_qd,
        "diverged": out.diverged,
        "slots": out.slots,
        "arm_state": _arm_state(plan, st),
    }


def _progress_within(progress: Callable[[float], None], plan: Plan, k0: int, k1: int, m: int) -> Callable[[int], None]:
    """Progress while the Python detectors take a chunk's m samples: from k0's fraction to k1's."""

    def report(done: int) -> None:
        progress((k0 + (k1 - k0) * done / max(m, 1)) / plan.n_steps)

    return report


def _arm_state(plan: Plan, st: LoopState) -> ArmState:
    """What the loop measured of the arm itself: tracking, saturation, contacts, the failure it let pass."""
    failure = _failure_message(plan, st.failure, st.track) if st.failure[0] != loop.OK else None
    return ArmState(
        max_tracking_error_rad=tuple(float(v) for v in st.track),
        saturated_s=tuple(float(v) * plan.dt for v in st.saturation[1]),
        longest_saturation_s=tuple(float(v) * plan.dt for v in st.saturation[2]),
        contact_s=float(st.contacts[0]) * plan.dt,
        first_contact_s=None if st.contacts[1] < 0 else float(st.contacts[1]) * plan.dt,
        failure=failure,
        timestep_s=plan.dt,
        integrator=INTEGRATOR_NAMES.get(int(plan.sim.model.opt.integrator), "unknown"),
    )


def _failure_message(plan: Plan, status: np.ndarray, track: np.ndarray) -> str:
    """The line of a lost tracking, a saturation or a contact (``status = [code, step, a, b]``; ``track``
    the largest contact-free error of each joint so far [rad])."""
    code, k, a, _ = (int(v) for v in status)
    t = k * plan.dt
    bounds = plan.config.tracking
    joint = plan.arm.joints[a].name if code in (loop.TRACKING, loop.SATURATED) else ""
    if code == loop.TRACKING:
        return (
            f"the arm lost its path: joint {a + 1} ({joint}) passed {bounds.max_error_rad:g} rad from it at "
            f"t = {t:.3f} s with no push acting (tracking.max_error_rad; largest error so far "
            f"{float(track[a]):.3g} rad)"
        )
    if code == loop.SATURATED:
        return (
            f"joint {a + 1} ({joint}) has been commanded its effort limit of {plan.arm.joints[a].effort_limit:g} N m "
            f"for {bounds.max_saturation_s:g} s at t = {t:.3f} s (tracking.max_saturation_s): the controller no "
            "longer linearizes the arm"
        )
    return (
        f"the arm's geometry touched{plan.sim.contact_names()} ({a} contact(s) at t = {t:.3f} s), a contact the "
        "ground truth has no torque for; the scenario's path or home pose runs the arm into itself or its base"
    )


def _raise_status(plan: Plan, st: LoopState, out: detect.Outputs) -> None:
    code, k, a, b = (int(v) for v in st.status)
    t = k * plan.dt
    if code == loop.DIVERGED:
        stopping = (d for d, s in zip(out.diverged, plan.specs, strict=True) if d and s.on_divergence == "stop")
        raise DivergenceError(next(stopping)[1])
    if code in (loop.TRACKING, loop.SATURATED, loop.CONTACT):
        hint = "; what follows is no result (tracking.allow = true runs on and reports it)"
        raise TrackingError(_failure_message(plan, st.status, st.track) + hint)
    if code == loop.PHYSICS:
        info = int(plan.sim.data.warning[a].lastinfo) if a >= 0 else 0
        raise physics_error(k, t, a, info, plan.force_rows(k, k + 1).sum(axis=0)[0])
    channel = ("position", "velocity", "torque")[a]
    value = plan.sim.data.sensordata[plan.n * a + b]
    raise SensorError(f"joint {b + 1} {channel} sensor read {float(value)} at t = {t:.3f} s")


def _assemble(plan: Plan, raw: dict, wall_time_s: float) -> EpisodeResult:
    """Metrics and traces from the raw logs of either loop."""
    config = plan.config
    t = np.arange(plan.n_log) * plan.dt * plan.log_every
    t_det = np.arange(plan.n_det) * plan.dt * plan.decimation
    traces = {}
    for j, (spec, model) in enumerate(zip(plan.specs, plan.detector_models, strict=True)):
        residual = raw["residuals"][j]
        rule = spec.state_thresholds
        series = None
        if rule is not None and rule.active:
            series = rule.series(
                plan.thresholds[j],
                model,
                spec.threshold_gains,
                raw["q_sensed"],
                raw["qd_sensed"],
                config.sensors.velocity_noise_std,
                detector=spec.name,
            )
        record = ResidualRecord(
            t_det,
            residual,
            tuple(plan.thresholds[j]),
            raw["q_sensed"],
            model,
            name=spec.name,
            unit=plan.detectors[j].unit,
            threshold_series=series,
        )
        metrics = evaluate(record, config.truth())
        traces[spec.name] = DetectorTrace(
            spec=spec,
            t=t_det,
            residual=residual,
            parameters=raw["parameters"][j],
            adapting=raw["adapting"][j],
            q_sensed=raw["q_sensed"],
            metrics=metrics,
            base_names=model.base.names,
            diverged_at_s=raw["diverged"][j][0] if raw["diverged"][j] else None,
            divergence=raw["diverged"][j][1] if raw["diverged"][j] else None,
            parameters_t=t_det[:: plan.log_every] if raw["parameters"][j] is not None else None,
            threshold_series=series,
            unit=plan.detectors[j].unit,
            first_alarm_s=detect.first_alarm(raw["slots"][j], plan.dt * plan.decimation),
        )
    return EpisodeResult(
        config=config,
        t=t,
        detectors=traces,
        wall_time_s=wall_time_s,
        mujoco_warnings=plan.sim.warnings(),
        arm_state=raw["arm_state"],
        **raw["log"],
    )
