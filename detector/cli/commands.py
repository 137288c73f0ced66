"""The ``collision-testbed`` command line: run, calibrate, scenarios, sweep, bench, check, params."""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import re
import shlex
import signal
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from detector._validate import non_negative, positive
from detector.evaluation.thresholds import NOISE_SIGMAS, THRESHOLD_FLOOR, calibrate_thresholds, residual_noise
from detector.exceptions import ConfigError, InvalidParameterError, PhysicsError, TestbedError
from detector.io._atomic import replaced
from detector.io._outdir import check_output_file
from detector.io.scenario import (
    DEFAULT_SCENARIO,
    SCENARIO_DIR,
    Scenario,
    builtin_scenarios,
    load_scenario,
    read_thresholds_file,
    with_model_error,
)
from detector.model.dynamics import AnalyticModel, as_serial_arm
from detector.sim.pushes import Push

__all__ = ["main", "Progress"]


class Progress:
    """A one-line progress bar on a terminal; silent when stderr is not a terminal."""

    def __init__(self, label: str, enabled: bool | None = None) -> None:
        self.label = label
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self.start = time.perf_counter()
        self._last = -1.0

    def __call__(self, fraction: float) -> None:
        if not self.enabled or (fraction < 1.0 and fraction - self._last < 0.01):
            return
        self._last = fraction
        width = 30
        filled = round(width * fraction)
        elapsed = time.perf_counter() - self.start
        eta = elapsed / fraction * (1 - fraction) if fraction > 0 else float("nan")
        sys.stderr.write(
            f"\r{self.label} [{'#' * filled}{'.' * (width - filled)}] {fraction:4.0%} "
            f"{elapsed:5.1f} s, {eta:4.1f} s left "
        )
        if fraction >= 1.0:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _compile_notice() -> None:
    from detector.episode import loop

    if not loop.is_compiled():
        print(
            "compiling the step loop (first run after installation, about 10 s; later runs start at once)...",
            file=sys.stderr,
        )


# ---------------------------------------------------------------- scenario selection and overrides
def _scenario(args: argparse.Namespace) -> Scenario:
    if args.config is not None:
        if args.scenario is not None:
            raise ConfigError("give a scenario name or --config FILE, not both")
        return load_scenario(args.config, robot=args.robot)
    name = args.scenario or DEFAULT_SCENARIO
    scenarios = builtin_scenarios(args.robot)
    if name not in scenarios:
        if Path(name).suffix == ".toml" or Path(name).is_file():
            return load_scenario(name, robot=args.robot)
        if (SCENARIO_DIR / f"{name}.toml").is_file():  # a built-in one that does not fit this robot: say why
            return load_scenario(SCENARIO_DIR / f"{name}.toml", robot=args.robot)
        raise ConfigError(
            f"unknown scenario {name!r}; `collision-testbed scenarios` lists them: {', '.join(scenarios)}"
        )
    return scenarios[name]


def _parse_push(text: str) -> Push:
    parts = text.split(",")
    if len(parts) != 5:
        raise ConfigError(f"--push needs ONSET,DURATION,FX,FY,FZ (5 numbers), got {text!r}")
    try:
        onset, duration, fx, fy, fz = (float(p) for p in parts)
    except ValueError as exc:
        raise ConfigError(f"--push needs 5 numbers, got {text!r}") from exc
    try:
        return Push(onset, duration, (fx, fy, fz))
    except InvalidParameterError as exc:
        part = {"onset_s": "ONSET", "duration_s": "DURATION"}.get(exc.field or "")
        part = part or {f"force_world[{i}]": f"F{axis}" for i, axis in enumerate("XYZ")}.get(exc.field or "", "")
        raise ConfigError(f"--push {text}: {part} {exc.problem}" if part else f"--push {text}: {exc}") from exc


def _per_detector(text: str, names: list[str], flag: str) -> tuple[dict[str, float], set[str]]:
    """``--k 20`` (every detector) or ``--k paper=0.5,adaptive=20``: values, and the names given explicitly."""
    out: dict[str, float] = {}
    explicit: set[str] = set()
    for item in text.split(","):
        if "=" in item:
            name, value = item.split("=", 1)
            if name not in names:
                raise ConfigError(f"{flag}: no detector {name!r} in this run (detectors: {', '.join(names)})")
            targets = [name]
            explicit.add(name)
        else:
            value, targets = item, names
        try:
            number = float(value)
        except ValueError as exc:
            raise ConfigError(f"{flag} needs a number or NAME=NUMBER, got {item!r}") from exc
        if not math.isfinite(number):
            raise ConfigError(f"{flag} must be finite, got {item!r}")
        out.update(dict.fromkeys(targets, number))
    return out, explicit


def _read_thresholds(text: str, names: list[str], arm: object) -> dict[str, tuple[float, ...]]:
    """``--thresholds``: a file from ``calibrate`` (of this arm), or one number or one per joint for every
    detector (each detector checks the count against its arm's joints)."""
    path = Path(text)
    if path.suffix == ".toml" or path.is_file():
        out = read_thresholds_file(path, arm)  # type: ignore[arg-type]
        unknown = sorted(set(out) - set(names))
        if unknown:
            raise ConfigError(f"{text}: key 'thresholds.{unknown[0]}': no such detector in this run")
        return out
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError as exc:
        raise ConfigError(f"--thresholds needs a file, one number or one per joint, got {text!r}") from exc
    return dict.fromkeys(names, values[0] if len(values) == 1 else values)


class _Flag:
    """Names a flag in the errors of what it sets (``--eta: must be > 0, got -5.0``), never the field."""

    def __init__(self, flag: str, typed: str | None = None) -> None:
        self.flag = flag if typed is None else f"{flag} {typed}"

    def __enter__(self) -> None:
        return None

    def __exit__(self, kind, exc, tb) -> None:
        if isinstance(exc, InvalidParameterError):
            raise ConfigError(f"{self.flag}: {exc.problem}") from exc


def _apply_overrides(scenario: Scenario, args: argparse.Namespace) -> Scenario:
    episode = scenario.episode
    detectors = list(scenario.detectors)
    if args.detectors is not None:
        wanted = [d.strip() for d in args.detectors.split(",") if d.strip()]
        available = [d.name for d in detectors]
        unknown = [d for d in wanted if d not in available]
        if unknown or not wanted:
            raise ConfigError(
                f"--detectors: unknown detector {unknown[0] if unknown else args.detectors!r}; "
                f"this scenario has {', '.join(available)}"
            )
        detectors = [d for d in detectors if d.name in wanted]
    names = [d.name for d in detectors]
    try:
        pushes, no_push = getattr(args, "push", None), getattr(args, "no_push", False)
        if no_push and pushes:
            raise ConfigError("--push and --no-push exclude each other")
        if no_push:
            episode = replace(episode, pushes=())
        elif pushes:
            episode = replace(episode, pushes=tuple(_parse_push(p) for p in pushes))
        if args.duration is not None:
            with _Flag("--duration"):
                # Pushes given on the command line must fit; the scenario's own are cut or left out, with a note.
                if not pushes:
                    longer, episode = episode, episode.shortened(args.duration)
                    for note in longer.left_out_by(args.duration):
                        print(f"collision-testbed: note: {note}", file=sys.stderr)
                else:
                    episode = replace(episode, duration_s=args.duration)
        if args.seed is not None:
            with _Flag("--seed"):
                episode = replace(episode, seed=args.seed)
        sensors = episode.sensors
        for flag, field_name in (
            ("noise_position", "position_noise_std"),
            ("noise_velocity", "velocity_noise_std"),
            ("noise_torque", "torque_noise_std"),
            ("encoder_counts", "encoder_counts_per_rev"),
            ("latency_steps", "latency_steps"),
        ):
            value = getattr(args, flag)
            if value is not None:
                with _Flag(f"--{flag.replace('_', '-')}"):
                    sensors = replace(sensors, **{field_name: value})
        episode = replace(episode, sensors=sensors)
        if args.model_error is not None:
            with _Flag("--model-error"):
                detectors = [replace(d, arm=with_model_error(episode.arm, args.model_error)) for d in detectors]
        flags = {"k": "k", "lambda1": "lambda1", "lambda2": "lambda2", "gamma": "gamma", "gate_ratio": "eta"}
        gains = {
            field_name: (flag, *_per_detector(getattr(args, flag), names, f"--{flag}"))
            for field_name, flag in flags.items()
            if getattr(args, flag)
        }
        thresholds = {}
        given = getattr(args, "thresholds", None)
        if given:
            with _Flag("--thresholds"):
                thresholds = _read_thresholds(given, names, episode.arm)
        updated = []
        for d in detectors:
            config = d.config
            for field_name, (flag, per, explicit) in gains.items():
                if d.name not in per:
                    continue
                if not hasattr(config, field_name):
                    if d.name in explicit:
                        raise ConfigError(f"--{flag}: detector {d.name!r} ({d.kind}) has no setting {flag!r}")
                    continue  # a gain given for every detector applies where it exists
                with _Flag(f"--{flag}", f"(detector {d.name!r})" if d.name in explicit else None):
                    config = replace(config, **{field_name: per[d.name]})
            with _Flag("--thresholds"):
                updated.append(replace(d, config=config, thresholds=thresholds.get(d.name, d.thresholds)))
        detectors = updated
    except InvalidParameterError as exc:
        raise ConfigError(str(exc)) from exc
    return replace(scenario, episode=episode, detectors=tuple(detectors))


def _count(text: str) -> int:
    """A whole number >= 1, for flags that count what is done (a check of no state checks nothing)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: at least 1")
    return value


def _out_flag(text: str) -> str:
    # Path("") is ".", which would be refused as the current directory: say what was typed instead.
    if not text.strip():
        raise ConfigError("--out is an empty path: give a directory, e.g. --out runs/NAME")
    return text


# ---------------------------------------------------------------- commands
def _cmd_run(args: argparse.Namespace) -> int:
    from detector.io.runner import run_scenario
    from detector.io.summary import push_table

    scenario = _apply_overrides(_scenario(args), args)
    out_dir = Path(_out_flag(args.out)) if args.out is not None else Path("runs") / scenario.output_name
    _compile_notice()
    progress = Progress(f"{scenario.name}")
    output = run_scenario(
        scenario,
        out_dir,
        record=not args.no_recording,
        figures=not args.no_figures,
        spawn=args.spawn,
        progress=progress,
    )
    s = output.summary
    robot = s["robot"]
    print(f"{scenario.name}: {scenario.episode.duration_s:g} s simulated in {s['wall_time_s']:.2f} s")
    print(
        f"robot {robot['name']} ({robot['joints']} joints, {robot['simulated']}, step {robot['timestep_s']:g} s, "
        f"{robot['integrator']})"
    )
    for note in robot["notes"]:
        print(f"  {note}")
    print(push_table(s))
    print(
        f"wrote {out_dir}/ (summary.json, timeseries.npz"
        f"{', recording.rrd' if not (args.no_recording or args.spawn) else ''}"
        f"{', figures/' if not args.no_figures else ''})"
    )
    return 0


def _program() -> str:
    """The command as the user typed it (``.venv/bin/collision-testbed``), so a printed command runs as is."""
    typed = sys.argv[0] if sys.argv else ""
    return typed if Path(typed).name == "collision-testbed" else "collision-testbed"


def _run_command(argv: Sequence[str], thresholds: Path) -> str:
    """The ``run`` command that uses a calibration: the calibrate command's own scenario and overrides
    (its ``--out``, ``--margin``, ``--floor`` and ``--noise-sigmas`` left out), and ``--thresholds FILE``."""
    words, skip = [_program(), "run"], False
    for word in argv[1:]:
        if skip:
            skip = False
            continue
        flag = word.split("=", 1)[0]
        if flag in ("--out", "--margin", "--floor", "--noise-sigmas"):
            skip = "=" not in word
            continue
        words.append(word)
    return shlex.join([*words, "--thresholds", str(thresholds)])


CALIBRATION_HEADER = "# collision-testbed calibrate:"
"""The first line of a thresholds file that ``calibrate`` writes: the only kind of file it replaces."""


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from detector.episode.run import run_episode

    plain = _scenario(args)
    # Without pushes before the overrides, so that --duration has no pushes to leave out and note.
    scenario = _apply_overrides(replace(plain, episode=replace(plain.episode, pushes=())), args)
    episode = scenario.episode
    with _Flag("--floor"):
        floor = positive("calibrate", "floor", args.floor)
    with _Flag("--margin"):
        margin = non_negative("calibrate", "margin", args.margin)
    with _Flag("--noise-sigmas"):
        sigmas = non_negative("calibrate", "noise_sigmas", args.noise_sigmas)
    # Not inside runs/<scenario>/: the run that uses the file replaces that directory.
    out = check_output_file(
        args.out if args.out is not None else Path("runs") / f"{scenario.output_name}-thresholds.toml",
        CALIBRATION_HEADER,
    )
    _compile_notice()
    result = run_episode(episode, scenario.detectors, progress=Progress(f"calibrate {scenario.name}"))
    lines = [
        f"{CALIBRATION_HEADER} scenario {scenario.name!r} without pushes, {episode.duration_s:g} s;",
        f"# T = max(2 m_r + {margin:g} * 2 m_r, {floor:g}, {sigmas:g} sigma) (paper section 5, a floor and a",
        "# noise floor), m_r the largest |r| of each joint, sigma its noise (sqrt(mean(diff(r)^2) / 2)).",
        "# Calibrated on this robot; a run on another (other joints) refuses the file.",
        "[robot]",
        f"name = {json.dumps(scenario.robot)}",
        f"joints = [{', '.join(json.dumps(j.name) for j in as_serial_arm(episode.arm).joints)}]",
        "",
        "[thresholds]",
    ]
    floored = []
    for name, trace in result.detectors.items():
        m_r = np.max(np.abs(trace.residual), axis=0)
        sigma = residual_noise(trace.residual)
        thr = calibrate_thresholds(m_r, margin, floor, sigma, sigmas)
        # A quoted key: detector names come from scenario files and may hold any character.
        lines.append(f"{json.dumps(name)} = [{', '.join(f'{v:.6g}' for v in thr)}]")
        m_r_text, thr_text = (", ".join(f"{v:.4g}" for v in values) for values in (m_r, thr))
        print(f"{name:<10} m_r = [{m_r_text}] N m  ->  T = [{thr_text}]")
        noisy = [
            str(j + 1)
            for j, (v, sd) in enumerate(zip(m_r, sigma, strict=True))
            if sigmas * sd > max(2.0 * v * (1.0 + margin), floor)
        ]
        if noisy:
            print(
                f"collision-testbed: note: {name}: the noise floor ({sigmas:g} sigma) sets joint {', '.join(noisy)}",
                file=sys.stderr,
            )
        joints = [str(j + 1) for j, v in enumerate(m_r) if max(2.0 * v * (1.0 + margin), sigmas * sigma[j]) < floor]
        if joints:
            floored.append(f"{name} (joint {', '.join(joints)})")
    if floored:
        print(
            f"collision-testbed: warning: the floor of {floor:g} N m replaces the paper's formula for "
            f"{'; '.join(floored)}: their contact-free residual is below {floor / (2 * (1 + margin)):.3g} N m "
            "(`--floor` sets it)",
            file=sys.stderr,
        )
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        with replaced(out) as tmp:
            tmp.write_text("\n".join(lines) + "\n")
    except OSError as exc:
        raise TestbedError(f"cannot write the thresholds file {str(out)!r}: {exc.strerror}") from exc
    print(f"wrote {out}; use it with:\n  {_run_command(args.argv, out)}")
    return 0


class SweepProgress:
    """Episodes done, rate and time left, on a terminal; silent otherwise."""

    def __init__(self, enabled: bool | None = None) -> None:
        self.enabled = sys.stderr.isatty() if enabled is None else enabled

    def __call__(self, done: int, total: int, elapsed: float) -> None:
        if not self.enabled or total == 0:
            return
        rate = done / elapsed if elapsed > 0 else 0.0
        left = (total - done) / rate if rate > 0 else float("nan")
        width = 30
        filled = round(width * done / total)
        sys.stderr.write(
            f"\rsweep [{'#' * filled}{'.' * (width - filled)}] {done}/{total} episodes, {rate * 60:.0f}/min, "
            f"{left:.0f} s left "
        )
        if done == total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def sweep_output_name(config: object) -> str:
    """The default directory of a sweep: ``sweep-<scenario>-<robot>``."""
    from detector.robot.registry import robot_label

    return f"sweep-{config.scenario}-{robot_label(config.robot)}"  # type: ignore[attr-defined]


def _cmd_sweep(args: argparse.Namespace) -> int:
    from detector.sweep import run as sw
    from detector.sweep.report import summarize_sweep, sweep_table, write_sweep_figures

    overrides = {
        "scenario": args.scenario,
        "robot": args.robot,
        "magnitudes": args.magnitudes,
        "onsets": args.onsets,
        "durations": args.durations,
        "directions": args.directions,
        "points": args.points,
        "duration_s": args.duration,
        "detectors": args.detectors,
        "k": args.k,
        "gamma": args.gamma,
        "thresholds": args.thresholds,
        "model_error": args.model_error,
        "sample": args.sample,
        "seed": args.seed,
    }
    config = sw.load_sweep_config(args.config, overrides)
    out = Path(_out_flag(args.out)) if args.out is not None else Path("runs") / sweep_output_name(config)
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    n_points = len(sw.sweep_points(config))
    sw.check_first_point(config)
    sw.check_sweep_output(out, config, args.resume)
    print(f"sweep of {n_points} points on {config.scenario} into {out}/", file=sys.stderr)
    _compile_notice()
    written: dict = {}

    def report(facts: dict) -> None:  # while the sweep still holds its directory
        table = sw.write_tables(out, config)  # results.parquet and joints.parquet
        summary = summarize_sweep(table, facts)
        summary["config"] = config.to_dict()
        with replaced(out / "summary.json") as tmp:
            tmp.write_text(json.dumps(summary, indent=2, default=str) + "\n")
        written.update(table=table, summary=summary)
        try:
            write_sweep_figures(table, summary, out / "figures")
        except (OSError, TestbedError) as exc:  # told after the table: the results above are written
            written["figures_error"] = exc

    facts = sw.run_sweep(
        config,
        out,
        workers=workers,
        scheduler=args.scheduler,
        resume=args.resume,
        record=args.record,
        progress=SweepProgress(),
        finish=report,
    )
    table, summary = written["table"], written["summary"]
    print(sweep_table(summary))
    if "figures_error" in written:
        exc = written["figures_error"]
        reason = getattr(exc, "strerror", None) or exc
        raise TestbedError(
            f"cannot write the sweep figures into {str(out / 'figures')!r}: {reason}; the results are written "
            f"(points/, results.parquet, joints.parquet, summary.json in {out}/)"
        ) from exc
    print(f"wrote {out}/ (points/, results.parquet, joints.parquet, summary.json, figures/)")
    if facts["failed"]:
        errors = [e for e in table.column("error").to_pylist() if e]
        print(f"collision-testbed: {facts['failed']} point(s) failed; the first: {errors[0]}", file=sys.stderr)
        if facts["failed"] == facts["run"]:
            return 1
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from detector.cli.bench import run_bench

    _compile_notice()
    workers = tuple(int(w) for w in args.workers.split(",")) if args.workers else None
    say = None if args.json else print
    figures = run_bench(repeats=args.repeats, workers=workers, out=say, robot=args.robot)
    if args.json:
        print(json.dumps(figures, indent=2))
    else:
        print(
            f"machine: {figures['machine']['cpu']}, {figures['machine']['cores']} cores, Python "
            f"{figures['machine']['python']}; medians of {args.repeats} repetitions"
        )
    return 0


def _cmd_scenarios(args: argparse.Namespace) -> int:
    scenarios = builtin_scenarios()
    width = max(len(n) for n in scenarios)
    for name, scenario in scenarios.items():
        print(f"{name:<{width}}  {scenario.description}")
    return 0


def _shown(path: str) -> str:
    """``path`` relative to the working directory where it lies below it, as a user would write it."""
    try:
        rel = os.path.relpath(path)
    except ValueError:  # another drive
        return path
    return path if rel.startswith("..") else rel


def _cmd_check(args: argparse.Namespace) -> int:
    from detector.evaluation.file_check import file_agreement
    from detector.evaluation.reference import agreement, random_states
    from detector.robot.registry import load_robot

    name = getattr(args, "robot", "arm3r")
    with _Flag("--robot"):
        arm = as_serial_arm(load_robot(name))
    result = agreement(arm, n_states=args.states, seed=args.seed)
    what = "Analytic model" if name == "arm3r" else f"Analytic model of {arm.name} ({result.n_joints} joints)"
    print(f"{what}, rigid body with armature and viscous friction, {args.states} random states (seed {args.seed}),")
    print("|q| <= pi, |qd| <= 3 rad/s, |qdd| <= 10 rad/s^2; largest absolute difference:")
    rows = list(result.torque_rows())
    if arm.simulates_file:
        print("  against MuJoCo on the file as the testbed simulates it and Pinocchio on the generated MJCF:")
    else:
        print("  against MuJoCo and Pinocchio on the generated MJCF:")
    for label, value, unit in rows:
        print(f"    {label:<50} {value:9.2e} {unit}")
    worst = result.worst
    if arm.model_file is not None:
        mf = arm.model_file
        own = file_agreement(arm, random_states(args.states, args.seed, joints=arm.n))
        held = f", {len(mf.locked)} locked joint(s) held" if mf.locked else ""
        print(f"  against MuJoCo and Pinocchio reading the file itself ({_shown(mf.path)}{held}):")
        for label, value, unit in own.rows():
            if np.isnan(value):
                print(f"    {label:<50} not a reference: {own.pinocchio_unable}")
            else:
                print(f"    {label:<50} {value:9.2e} {unit}")
        worst = max(worst, own.worst)
        if any(own.friction_gap):
            gap = np.asarray(own.friction_gap)
            j = int(np.argmax(gap))
            print(
                "  friction, by construction not checked: the model's f_c tanh(qd / w) against MuJoCo's frictionloss "
                f"force at the same states and torques differs by up to {gap[j]:.3g} N m (joint {j + 1}, "
                f"f_c = {arm.coulomb_friction[j]:g} N m); the bound is 2 f_c: a constraint holds a joint up to f_c, "
                "the model's law says f_c tanh(qd / w)"
            )
    print(f"  (largest |tau| in the sample: {result.max_torque:.1f} N m)")
    if worst > 1e-9:
        print(f"FAIL: disagreement {worst:.2e} above 1e-9", file=sys.stderr)
        return 1
    print("OK: all agree to 1e-9")
    return 0


def _cmd_params(args: argparse.Namespace) -> int:
    from detector.robot.registry import load_robot

    name = getattr(args, "robot", "arm3r")
    model = AnalyticModel(load_robot(name))
    base = model.base
    x = model.parameters()
    whose = "the paper's arm" if name == "arm3r" else f"{name} ({model.n} joints)"
    print(f"{base.size} base parameters of {whose} (X of eq. 2.3):\n")
    print("| k | name | definition | value |")
    print("|---|---|---|---|")
    for k, (definition, value) in enumerate(zip(base.definitions(), x, strict=True)):
        name, expr = definition.split(" = ", 1)
        print(f"| {k + 1} | `{name}` | `{expr}` | {value:.6g} |")
    return 0


def _cmd_robots(args: argparse.Namespace) -> int:
    """The built-in robots: name, joint count and source (the described ones when their data is installed)."""
    from detector.robot.registry import DESCRIBED_ROBOTS, INSTALL_HINT, MAX_CHAIN, ROBOTS, load_robot, robots_directory

    rows = [("arm3r", "3", ROBOTS["arm3r"])]
    rows.append(("chainN", f"1-{MAX_CHAIN}", "random_chain(N, seed=N): a seeded DH chain of N joints"))
    installed = robots_directory() is not None
    for name, entry in DESCRIBED_ROBOTS.items():
        if installed:
            arm = as_serial_arm(load_robot(name))
            rows.append((name, str(arm.n), arm.source))
        else:
            rows.append((name, "-", f"example-robot-data {entry.file} (not installed: {INSTALL_HINT})"))
    width = max(len(r[0]) for r in rows)
    print(f"{'name':<{width}}  joints  source")
    for name, n, source in rows:
        print(f"{name:<{width}}  {n:>6}  {source}")
    print("or the path of an MJCF or URDF file of a serial arm, simulated as the file describes it (docs/robots.md)")
    return 0


# ---------------------------------------------------------------- parser
ROBOT_HELP = (
    "the robot: arm3r (the paper's arm, default), chainN (a seeded DH chain of N = 1 to 12 joints), ur5, panda, "
    "xarm7 (with example-robot-data), or the path of an MJCF or URDF file, simulated as the file describes it; "
    "`collision-testbed robots` lists them"
)


def _add_scenario_args(p: argparse.ArgumentParser, pushes: bool = True) -> None:
    """The scenario and its overrides; ``pushes=False`` (calibrate) leaves out --push, --no-push and
    --thresholds, which a run without pushes that computes thresholds has no use for."""
    p.add_argument(
        "scenario", nargs="?", help=f"a built-in scenario name or a .toml file (default: {DEFAULT_SCENARIO})"
    )
    p.add_argument("--config", metavar="FILE.toml", help="a scenario file instead of a built-in name")
    p.add_argument("--robot", metavar="NAME", help=ROBOT_HELP + "; replaces the scenario's")
    p.add_argument(
        "--detectors",
        metavar="NAMES",
        help="comma list of the scenario's detectors to run "
        "(momentum, paper, paper-tuned, adaptive, ...: `scenarios` lists each scenario's; default: all of them)",
    )
    if pushes:
        p.add_argument(
            "--push",
            action="append",
            metavar="ONSET,DURATION,FX,FY,FZ",
            help="a push at the end-effector: onset [s], duration [s], force [N] in world axes; "
            "repeatable; replaces the scenario's pushes",
        )
        p.add_argument("--no-push", action="store_true", help="no pushes at all")
    p.add_argument("--duration", type=float, metavar="S", help="simulated time [s] (default: the scenario's, 40)")
    p.add_argument("--seed", type=int, metavar="N", help="seed of the sensor noise (default: the scenario's, 0)")
    p.add_argument(
        "--model-error",
        type=float,
        metavar="E",
        help="error of every detector's model as a fraction: 0.3 scales each link's mass, centre-of-"
        "mass offset and inertia by 1.3 (default: the scenario's, 0)",
    )
    p.add_argument(
        "--k",
        metavar="K",
        help="residual gain k [1/s] for every detector, or NAME=K,... (defaults: paper 0.2, momentum and adaptive 50)",
    )
    p.add_argument("--lambda1", metavar="L", help="the paper's lambda1 (eq. 3.9; default 1.5), or NAME=L")
    p.add_argument("--lambda2", metavar="L", help="the paper's lambda2 (eq. 3.9; default 1.1), or NAME=L")
    p.add_argument("--gamma", metavar="G", help="adaptation rate of the adaptive residual [1/s] (default 30)")
    p.add_argument(
        "--eta",
        metavar="ETA",
        help="gate ratio of the adaptive residual: no adaptation while |r| > eta T (default 0.8)",
    )
    if pushes:
        p.add_argument(
            "--thresholds",
            metavar="FILE|T|T1,T2,T3",
            help="thresholds [N m]: a file from `calibrate`, or numbers for every detector (default 2)",
        )
    p.add_argument("--noise-position", type=float, metavar="STD", help="joint position noise std [rad] (default 0)")
    p.add_argument("--noise-velocity", type=float, metavar="STD", help="joint velocity noise std [rad/s] (default 0)")
    p.add_argument("--noise-torque", type=float, metavar="STD", help="torque reading noise std [N m] (default 0)")
    p.add_argument("--encoder-counts", type=int, metavar="N", help="quantize positions to N counts/rev (default off)")
    p.add_argument("--latency-steps", type=int, metavar="N", help="sensor latency in 1 ms steps (default 0)")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="collision-testbed",
        description="MuJoCo testbed for model-based collision detection with an adaptive momentum residual.",
        epilog="Exit status: 0 done; 1 a sweep whose every point failed; 2 a refused input (flag, file, key or "
        "value) or an output that cannot be written; 3 the physics broke during an episode (a MuJoCo warning "
        "such as BADQACC, or a non-finite state): no result is written.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    run = sub.add_parser(
        "run",
        help="run one episode and write summary, recording and figures",
        description="Run one episode with all chosen detectors side by side. Writes summary.json, "
        "recording.rrd (open it with the `rerun` viewer installed beside this command), timeseries.npz and "
        "figures/ into --out (default runs/SCENARIO-ROBOT/).",
    )
    _add_scenario_args(run)
    run.add_argument(
        "--out",
        metavar="DIR",
        help="output directory: new, empty or an earlier run's, which is replaced whole "
        "(default: runs/<scenario>-<robot>/)",
    )
    run.add_argument("--no-recording", action="store_true", help="skip the Rerun recording")
    run.add_argument("--no-figures", action="store_true", help="skip the matplotlib figures")
    run.add_argument("--spawn", action="store_true", help="stream to a Rerun viewer instead of recording.rrd")
    run.set_defaults(func=_cmd_run)

    cal = sub.add_parser(
        "calibrate",
        help="contact-free run and the paper's threshold formula",
        description="Run the scenario without pushes and write T = 2 m_r + margin * 2 m_r "
        "per detector and joint (paper section 5) to a TOML file for `run --thresholds FILE`.",
    )
    _add_scenario_args(cal, pushes=False)
    cal.add_argument("--out", metavar="FILE", help="thresholds file (default: runs/<scenario>-<robot>-thresholds.toml)")
    cal.add_argument("--margin", type=float, default=0.1, help="safety margin as a fraction of 2 m_r (default 0.1)")
    cal.add_argument(
        "--noise-sigmas",
        type=float,
        default=NOISE_SIGMAS,
        help=f"each threshold at least this many standard deviations of its residual's noise "
        f"(default {NOISE_SIGMAS:g}; 0: none)",
    )
    cal.add_argument(
        "--floor",
        type=float,
        default=THRESHOLD_FLOOR,
        metavar="T",
        help=f"smallest threshold [N m]: a near-zero residual (an exact model) would otherwise give a threshold "
        f"that round-off crosses (default {THRESHOLD_FLOOR:g})",
    )
    cal.set_defaults(func=_cmd_calibrate)

    scen = sub.add_parser(
        "scenarios",
        help="list the built-in scenarios",
        description="List the built-in scenarios (shipped with the package) by name, with one line on each; "
        "`run NAME` runs one, and a .toml file of your own is run with `run FILE.toml`.",
    )
    scen.set_defaults(func=_cmd_scenarios)

    sweep = sub.add_parser(
        "sweep",
        help="many episodes over push magnitude, onset, duration, direction (local cores or Dask)",
        description="Run a grid of episodes, one push each, all chosen detectors side by side. Ranges are "
        "START:STOP:COUNT (inclusive) or comma lists. Without options: the paper's two pushes (their directions "
        "and durations) scaled from 5 to 50 N and moved from 2 to 36 s. Writes points/ (one Parquet file per "
        "finished point), results.parquet, summary.json and figures/ into --out.",
    )
    sweep.add_argument("--config", metavar="SWEEP.toml", help="a sweep file: a [sweep] table with these keys")
    sweep.add_argument(
        "--out",
        metavar="DIR",
        help="output directory: new, empty or this sweep's (default: runs/sweep-<scenario>-<robot>/)",
    )
    sweep.add_argument("--scenario", metavar="NAME", help="base scenario (default: paper-collision)")
    sweep.add_argument("--robot", metavar="NAME", help=ROBOT_HELP)
    sweep.add_argument("--magnitudes", metavar="RANGE", help="push magnitudes [N] (default 5:50:10)")
    sweep.add_argument("--onsets", metavar="RANGE", help="push onsets [s] (default 2:36:10)")
    sweep.add_argument("--durations", metavar="RANGE", help="push durations [s] (default 0.35,1)")
    sweep.add_argument(
        "--directions",
        metavar="SET|X,Y,Z;...",
        help="push directions: paper (its two pushes, default), axes (+-x, +-y, +-z) or vectors",
    )
    sweep.add_argument(
        "--points", metavar="NAMES", help="contact points the push acts at: comma list (default ee; link1, link2 ...)"
    )
    sweep.add_argument("--duration", type=float, metavar="S", help="episode length [s] (default 40)")
    sweep.add_argument("--detectors", metavar="NAMES", help="comma list of the scenario's detectors (default all)")
    sweep.add_argument("--k", metavar="RANGE", help="residual gains [1/s] to cross with (default: the scenario's)")
    sweep.add_argument("--gamma", metavar="RANGE", help="adaptation rates [1/s] to cross with (adaptive detectors)")
    sweep.add_argument("--thresholds", metavar="RANGE", help="thresholds [N m] to cross with (every joint)")
    sweep.add_argument("--model-error", metavar="RANGE", help="detectors' model errors (fractions) to cross with")
    sweep.add_argument("--sample", type=int, metavar="N", help="a seeded random sample of N grid points (default all)")
    sweep.add_argument(
        "--seed", type=int, metavar="N", help="sweep seed: the sample and each point's noise (default 0)"
    )
    sweep.add_argument("--workers", type=int, metavar="N", help="local processes (default: all cores)")
    sweep.add_argument("--scheduler", metavar="ADDRESS", help="a Dask distributed scheduler (tcp://host:8786) instead")
    sweep.add_argument(
        "--resume",
        action="store_true",
        help="continue the sweep of this grid in --out, running only its missing points",
    )
    sweep.add_argument("--record", action="store_true", help="also write each episode's run directory (large)")
    sweep.set_defaults(func=_cmd_sweep)

    bench = sub.add_parser(
        "bench",
        help="time the step loop against MuJoCo itself, each detector's update, the recording and sweeps",
        description="Prints, measured in this process: (a) 40000 mj_step from Python, (b) the full paper episode "
        "with all detectors, (c) their ratio, (d) the median cost of each detector's update and of the controller, "
        "(e) writing the Rerun recording and the figures, (f) sweep throughput on 1 and on all cores. Medians of "
        "--repeats repetitions; the first (loading or compiling) episode apart.",
    )
    bench.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    bench.add_argument("--repeats", type=_count, default=5, help="repetitions of each timing (default 5)")
    bench.add_argument("--workers", metavar="N,M", help="worker counts for the sweep throughput (default 1 and all)")
    bench.add_argument("--robot", metavar="NAME", default="arm3r", help=ROBOT_HELP)
    bench.set_defaults(func=_cmd_bench)

    check = sub.add_parser(
        "check",
        help="compare the analytic model's torques with MuJoCo and Pinocchio",
        description="Compare the analytic model (inverse dynamics, regressor, mass matrix, bias forces) with "
        "MuJoCo's mj_inverse and Pinocchio's rnea at random states: on the MJCF the testbed simulates and, for "
        "a robot read from a file, on that file itself (MJCF or URDF); exits 1 if any difference is above 1e-9. "
        "The friction loss of an MJCF file is compared apart and reported.",
    )
    check.add_argument("--states", type=_count, default=100, help="number of random states (default 100)")
    check.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    check.add_argument("--robot", default="arm3r", metavar="NAME", help=ROBOT_HELP)
    check.set_defaults(func=_cmd_check)
    params = sub.add_parser(
        "params",
        help="print the base parameters of the paper's arm as a Markdown table",
        description="Print the base parameters X of eq. 2.3 (found by QR of the regressor) for the paper's "
        "arm: name, definition in terms of the links' inertial parameters and friction, and value.",
    )
    params.add_argument("--robot", default="arm3r", metavar="NAME", help=ROBOT_HELP)
    params.set_defaults(func=_cmd_params)
    robots = sub.add_parser(
        "robots",
        help="list the built-in robots with their joint count and source",
        description="List the robots --robot NAME knows: the paper's arm, the seeded DH chains, and ur5, panda "
        "and xarm7 when example-robot-data is installed (pip install 'collision-testbed[robots]').",
    )
    robots.set_defaults(func=_cmd_robots)
    return parser


_NEGATIVE = re.compile(r"-\.?\d")
"""A value that begins like a negative number (``-1,0,0``, ``-0.2,0.2``, ``-.5``): never an option here."""


def _value_flags(parser: argparse.ArgumentParser) -> set[str]:
    """Every option string, of the parser and its subcommands, that takes a value."""
    flags: set[str] = set()
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                flags |= _value_flags(sub)
        elif action.option_strings and action.nargs != 0:
            flags.update(action.option_strings)
    return flags


def _join_negative_values(parser: argparse.ArgumentParser, argv: Sequence[str]) -> list[str]:
    """``--flag -1,0,0`` as ``--flag=-1,0,0``: argparse takes a value that begins with ``-`` for an option
    unless it is a single plain number, so comma lists and ranges of negative numbers would be refused."""
    flags = _value_flags(parser)
    out: list[str] = []
    args = list(argv)
    i = 0
    while i < len(args):
        arg = args[i]
        if arg == "--":
            out.extend(args[i:])
            break
        if arg in flags and i + 1 < len(args) and _NEGATIVE.match(args[i + 1]):
            out.append(f"{arg}={args[i + 1]}")
            i += 2
            continue
        out.append(arg)
        i += 1
    return out


EXIT_BAD_INPUT = 2
"""Exit code of a refused input: a bad flag, file, key or value, or a file that cannot be read or written."""
EXIT_BROKEN_PHYSICS = 3
"""Exit code of an episode whose physics broke (a MuJoCo warning or a non-finite state): no result."""


class _Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised like Ctrl-C so that the same cleanup runs."""


_TERMINATING = tuple(getattr(signal, name) for name in ("SIGTERM", "SIGHUP") if hasattr(signal, name))


def _terminate(signum: int, frame: object) -> None:
    # Once: a second signal during the cleanup would cut it short (SIGKILL still ends the process).
    for sig in _TERMINATING:
        signal.signal(sig, signal.SIG_IGN)
    raise _Terminated(signum)


def _handle_termination() -> dict[int, object]:
    """Handle SIGTERM (what ``timeout`` and job schedulers send) and SIGHUP like Ctrl-C; the previous handlers."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    previous = {}
    for sig in _TERMINATING:
        if signal.getsignal(sig) is not signal.SIG_IGN:  # nohup's ignored SIGHUP stays ignored
            previous[sig] = signal.signal(sig, _terminate)
    return previous


class _StdoutError(OSError):
    """Writing to standard output failed (a closed pipe, a full disk): told in one line, not a traceback."""


class _Stdout:
    """Standard output whose write errors are :class:`_StdoutError`, so they are told apart from the
    errors of the files a command writes."""

    def __init__(self, stream) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        try:
            return self._stream.write(text)
        except OSError as exc:
            raise _StdoutError(exc.errno, exc.strerror) from exc

    def flush(self) -> None:
        try:
            self._stream.flush()
        except OSError as exc:
            raise _StdoutError(exc.errno, exc.strerror) from exc

    def __getattr__(self, name: str):
        return getattr(self._stream, name)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``collision-testbed``; returns the exit code (0, 1 a sweep whose every point failed,
    2 bad input, 3 broken physics, 130 interrupted, 143 terminated (SIGTERM), 129 hung up (SIGHUP))."""
    parser = _parser()
    argv = _join_negative_values(parser, sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    args.argv = argv
    np.set_printoptions(precision=4, suppress=True)
    previous = _handle_termination()
    stdout, sys.stdout = sys.stdout, _Stdout(sys.stdout)
    try:
        code = int(args.func(args))
        sys.stdout.flush()  # here, so that a closed or full stdout is told below, not at exit
        return code
    except _StdoutError as exc:
        with contextlib.suppress(OSError):  # nothing more goes to it, not even at exit
            os.dup2(os.open(os.devnull, os.O_WRONLY), stdout.fileno())
        if isinstance(exc.__cause__, BrokenPipeError):  # `... | head`: stop quietly, as a shell tool does
            return 128 + signal.SIGPIPE
        print(f"collision-testbed: error: cannot write to standard output: {exc.strerror}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except PhysicsError as exc:
        print(f"collision-testbed: error: {exc}", file=sys.stderr)
        return EXIT_BROKEN_PHYSICS
    except TestbedError as exc:
        print(f"collision-testbed: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except _Terminated as exc:
        signum = int(exc.args[0])
        print(f"collision-testbed: terminated ({signal.Signals(signum).name})", file=sys.stderr)
        return 128 + signum
    except KeyboardInterrupt:
        print("collision-testbed: interrupted", file=sys.stderr)
        return 130
    finally:
        sys.stdout = stdout
        for sig, handler in previous.items():
            if handler is not None:
                signal.signal(sig, handler)  # type: ignore[arg-type]
