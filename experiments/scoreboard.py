"""The scoreboard: every robot x unknown-dynamics scenario x detector, against the targets of zero false alarms.

Run from the repository root:  ``.venv/bin/python experiments/scoreboard.py [--robots NAMES] [--soak-hours H]``

For every robot (the paper's arm and, with example-robot-data installed, the UR5, the Panda and the
xArm7) it runs the built-in unknown-dynamics scenarios with pushes (``model-error``,
``model-error-random``, ``payload``, ``payload-announced``, ``friction-drift``, ``sensor-noise``,
``all-at-once``; the paper's
pushes on the paper's arm, :func:`detector.io.scenario.task_pushes` on the others) and scores each
detector with :func:`detector.evaluation.scoreboard.score`: false alarms per hour, the pushes owed a
detection (true ``|tau_ext,j| > 2 T_j``) that were missed or caught later than 1.2 times the first-order
theory's delay plus one step, the worst delay / theory ratio and the worst identification error. Next to the
four detectors come three options of the adaptive residual, each judged by the same metrics:
``adaptive-load``, with ``rearm_as_load`` on (a long suspicion is learned first as a load at the tool);
``adaptive-state``, the default residual judged against thresholds that follow the state
(:class:`~detector.evaluation.thresholds.StateThresholds`: at least 6 sigma of the velocity noise its model
predicts in r); and ``adaptive-state-load``, both.

Then the soak (``--soak-hours``, default 1; 0 leaves it out): per robot, that many simulated hours without
contact, every detector's model +30 %, the default sensor noise, 0.3 N m Coulomb friction, the viscous
friction rising by half over the run, and a 2 kg payload attached at a seeded random time (seed 0, in the
middle 80 % of the run). Logs keep every 100th step.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import replace

import numpy as np

from detector.episode.run import DetectorSpec, EpisodeResult, detector_model, run_episode
from detector.evaluation.metrics import push_windows
from detector.evaluation.scoreboard import Score, score
from detector.evaluation.thresholds import NOISE_SIGMAS, StateThresholds, predicted_noise, residual_noise
from detector.exceptions import TestbedError
from detector.io.scenario import builtin_scenarios, task_pushes
from detector.model.dynamics import as_serial_arm
from detector.robot.registry import DESCRIBED_ROBOTS, load_robot, robots_directory
from detector.sim.changes import ArmChanges
from detector.sim.sensors import DEFAULT_NOISE

SCENARIOS = (
    "model-error",
    "model-error-random",
    "payload",
    "payload-announced",
    "friction-drift",
    "sensor-noise",
    "all-at-once",
)
"""The built-in unknown-dynamics scenarios with pushes."""

HEADER = (
    "| robot | scenario | detector | armed at [s] | false alarms after arming (per hour armed) | unexpected loads | "
    "missed or late / owed | worst delay / theory | worst identification [N] |\n|---|---|---|---|---|---|---|---|---|"
)


def default_robots() -> list[str]:
    """The paper's arm, and the real arms when example-robot-data is installed."""
    return ["arm3r", *(list(DESCRIBED_ROBOTS) if robots_directory() is not None else [])]


def _armed(s: Score) -> str:
    return "never" if s.armed_at_s is None else f"{s.armed_at_s:.2f}"


def _cells(s: Score) -> str:
    if s.diverged_at_s is not None:
        return f"- | diverged at {s.diverged_at_s:.1f} s | - | - | - | - |"
    ratio = "-" if s.worst_delay_ratio is None else f"{s.worst_delay_ratio:.2f}"
    ident = "-" if s.worst_identification_N is None else f"{s.worst_identification_N:.2f}"
    per_hour = "-" if math.isnan(s.false_alarms_per_hour) else f"{s.false_alarms_per_hour:.0f}"
    return (
        f"{_armed(s)} | {s.false_alarms} ({per_hour}) | {s.unexpected_loads} | "
        f"{s.missed} / {s.owed} | {ratio} | {ident} |"
    )


STATE = StateThresholds(noise_sigmas=NOISE_SIGMAS)
"""The state-dependent thresholds compared: the calibration's noise floor, from the predicted noise."""


def _detectors(specs: tuple[DetectorSpec, ...]) -> tuple[DetectorSpec, ...]:
    """The scenario's detectors, divergence recorded, and the adaptive one again with ``rearm_as_load``,
    with :data:`STATE`, and with both."""
    out = tuple(replace(d, on_divergence="record") for d in specs)
    adaptive = next(d for d in out if d.name == "adaptive")
    load = replace(adaptive, name="adaptive-load", config=replace(adaptive.config, rearm_as_load=True))
    state = replace(adaptive, name="adaptive-state", state_thresholds=STATE)
    return (*out, load, state, replace(load, name="adaptive-state-load", state_thresholds=STATE))


_ALL_AT_ONCE: dict[str, EpisodeResult] = {}
"""Each robot's all-at-once run of :func:`scenario_table`, for :func:`state_threshold_table`."""


def _run(robot: str, name: str) -> EpisodeResult:
    scenario = builtin_scenarios(robot)[name]
    episode = scenario.episode
    if robot != "arm3r":  # the scenario files' pushes are the paper's, drawn for its arm
        episode = replace(episode, pushes=task_pushes(episode.arm, episode.path))
    return run_episode(episode, _detectors(scenario.detectors))


def scenario_table(robots: list[str]) -> str:
    """The scenarios' scoreboard, as Markdown."""
    lines = [HEADER]
    for robot in robots:
        for name in SCENARIOS:
            result = _run(robot, name)
            if name == "all-at-once":
                _ALL_AT_ONCE[robot] = result
            for s in score(result):
                lines.append(f"| {robot} | {name} | {s.detector} | {_cells(s)}")
    return "\n".join(lines)


def state_threshold_table(robots: list[str]) -> str:
    """How high :data:`STATE` lifts each joint's threshold over ``all-at-once`` (the largest and the median
    ``T_j(t)`` of ``adaptive-state``), and how well it predicts the noise: on the joint where the predicted
    noise ``K_j sigma_v ||M_j(q)||`` is largest, the measured noise (:func:`residual_noise`) over its
    prediction, per second without a push: median, least and largest. As Markdown."""
    lines = [
        "| robot | adaptive-state in all-at-once: largest T_j(t) [N m] | median T_j(t) [N m] | "
        "noise measured / predicted, joint: median (least, largest) of 1 s windows |",
        "|---|---|---|---|",
    ]
    for robot in robots:
        result = _ALL_AT_ONCE.get(robot) or _run(robot, "all-at-once")
        trace = result.detectors["adaptive-state"]
        series = trace.threshold_series
        assert series is not None
        top, mid = np.max(series, axis=0), np.median(series, axis=0)
        spec = trace.spec
        model = detector_model(spec)
        sigma_v = result.config.sensors.velocity_noise_std
        predicted = predicted_noise(model, spec.threshold_gains, trace.q_sensed, sigma_v)
        j = int(np.argmax(np.median(predicted, axis=0)))
        quiet = ~push_windows(trace.t, result.config.pushes, result.config.settle_s)
        ratios = []
        for t0 in np.arange(0.0, result.config.duration_s, 1.0):
            rows = (trace.t >= t0) & (trace.t < t0 + 1.0)
            if np.all(quiet[rows]):
                ratios.append(float(residual_noise(trace.residual[rows])[j] / np.mean(predicted[rows, j])))
        lines.append(
            f"| {robot} | {', '.join(f'{v:.2f}' for v in top)} | {', '.join(f'{v:.2f}' for v in mid)} | "
            f"{j + 1}: {np.median(ratios):.2f} ({min(ratios):.2f}, {max(ratios):.2f}) |"
        )
    return "\n".join(lines)


def soak(robot: str, hours: float, seed: int = 0) -> EpisodeResult:
    """``hours`` without contact under every unknown at once, the payload at a seeded random time."""
    scenario = builtin_scenarios(robot)["model-error-contact-free"]
    duration = hours * 3600.0
    rng = np.random.default_rng(seed)
    fv = np.asarray(as_serial_arm(scenario.episode.arm).viscous_friction)
    changes = ArmChanges(
        payload_mass_kg=2.0,
        payload_at_s=float(rng.uniform(0.1, 0.9) * duration),
        viscous_friction_rate=tuple(float(v) for v in 0.5 * fv / duration),
        coulomb_friction=0.3,
    )
    # The controller is told of no change either (as in the built-in all-at-once): its tracking degrades, the
    # bound is that scenario's.
    tracking = builtin_scenarios(robot)["all-at-once"].episode.tracking
    episode = replace(
        scenario.episode, sensors=DEFAULT_NOISE, changes=changes, log_every=100, duration_s=duration, tracking=tracking
    )
    return run_episode(episode, _detectors(scenario.detectors))


def soak_table(robots: list[str], hours: float) -> str:
    """The soak's scoreboard, as Markdown: false alarms per hour, and when the last one began."""
    lines = [
        f"| robot | detector | armed at [s] | false alarms in {hours:g} h after arming | per hour | "
        "last one began at [s] | unexpected loads | payload at [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for robot in robots:
        result = soak(robot, hours)
        at = result.config.changes.payload_at_s
        for s in score(result):
            trace = result.detectors[s.detector]
            if s.diverged_at_s is not None:
                lines.append(
                    f"| {robot} | {s.detector} | - | diverged at {s.diverged_at_s:.1f} s | - | - | - | {at:.0f} |"
                )
                continue
            times = trace.metrics.false_alarms.times_s
            last = "-" if not times else f"{max(times):.1f}"
            lines.append(
                f"| {robot} | {s.detector} | {_armed(s)} | {s.false_alarms} | "
                f"{'-' if math.isnan(s.false_alarms_per_hour) else f'{s.false_alarms_per_hour:.1f}'} | {last} | "
                f"{s.unexpected_loads} | {at:.0f} |"
            )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", help="comma list of robots (default: every built-in one)")
    parser.add_argument("--soak-hours", type=float, default=1.0, help="simulated hours of the soak (0: none)")
    args = parser.parse_args(argv)
    if not (math.isfinite(args.soak_hours) and args.soak_hours >= 0.0):
        parser.error(f"--soak-hours must be a finite number >= 0, got {args.soak_hours!r}")
    robots = args.robots.split(",") if args.robots else default_robots()
    for robot in robots:  # every name checked before minutes of runs, not after
        try:
            load_robot(robot)
        except TestbedError as exc:
            parser.error(f"--robots: {exc}")
    start = time.perf_counter()
    print(scenario_table(robots))
    print()
    print(state_threshold_table(robots))
    if args.soak_hours > 0.0:
        print()
        print(soak_table(robots, args.soak_hours))
    print(f"({time.perf_counter() - start:.0f} s wall time)", file=sys.stderr)


if __name__ == "__main__":
    main()
