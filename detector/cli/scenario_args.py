"""The scenario a command runs and the flags that change it (``run`` and ``calibrate``): choosing it,
its overrides, and the flags' own parsers, each error naming the flag as typed."""

from __future__ import annotations

import argparse
import sys
from dataclasses import fields, replace
from pathlib import Path

from detector._validate import per_joint
from detector.detectors import KINDS
from detector.exceptions import ConfigError, InvalidParameterError
from detector.io.scenario import (
    DEFAULT_SCENARIO,
    SCENARIO_DIR,
    Scenario,
    builtin_scenarios,
    is_scenario_file,
    load_scenario,
    read_thresholds_file,
    with_model_error,
)
from detector.model.dynamics import as_serial_arm
from detector.sim.pushes import Push
from detector.sim.sensors import SensorConfig

__all__ = ["ROBOT_HELP", "Flag", "select_scenario", "apply_overrides", "add_scenario_args", "count", "out_flag"]

ROBOT_HELP = (
    "the robot: arm3r (the paper's arm, default), chainN (a seeded DH chain of N = 1 to 12 joints), ur5, panda, "
    "xarm7 (with example-robot-data), or the path of an MJCF or URDF file, simulated as the file describes it; "
    "`collision-testbed robots` lists them"
)


def select_scenario(args: argparse.Namespace) -> Scenario:
    if args.config is not None:
        if args.scenario is not None:
            raise ConfigError("give a scenario name or --config FILE, not both")
        return load_scenario(args.config, robot=args.robot)
    name = args.scenario or DEFAULT_SCENARIO
    scenarios = builtin_scenarios(args.robot)
    if name not in scenarios:
        if is_scenario_file(name):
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


FLAG_NAMES = {"gate_ratio": "eta"}
"""The flag of a detector setting where it is not the setting's own name (``--eta`` sets ``gate_ratio``)."""

GAIN_HELP = {
    "k": "residual gain k [1/s] for every detector: one number, or one per joint (20,30,40); or NAME=K,... "
    "(defaults: paper 0.2, momentum and adaptive 50)",
    "lambda1": "the paper's lambda1 (eq. 3.9; default 1.5), or NAME=L",
    "lambda2": "the paper's lambda2 (eq. 3.9; default 1.1), or NAME=L",
    "gamma": "adaptation rate of the adaptive residual [1/s] (default 30)",
    "gate_ratio": "gate ratio of the adaptive residual: no adaptation while |r| > eta T (default 0.8)",
}


def gain_settings() -> dict[str, tuple[str, bool]]:
    """The detector settings flags may set, from the registry (:attr:`detector.detectors.registry.Kind.parameters`):
    setting -> (its flag, whether some kind takes it per joint: its config field is typed as a tuple)."""
    out: dict[str, tuple[str, bool]] = {}
    for kind in KINDS.values():
        types = {f.name: str(f.type) for f in fields(kind.config)}
        for name in kind.parameters:
            flag, per = out.get(name, (FLAG_NAMES.get(name, name.replace("_", "-")), False))
            out[name] = (flag, per or "tuple" in types[name])
    return out


def per_detector(
    text: str, names: list[str], flag: str, joints: int | None = None
) -> tuple[dict[str, float | tuple[float, ...]], set[str]]:
    """``--k 20`` (every detector) or ``--k paper=0.5,adaptive=20``: values, and the names given explicitly.

    With ``joints`` (a per-joint setting such as k), a value may be one number per joint, a comma list:
    ``--k 20,30,40`` for every detector, ``--k paper=0.2,0.3,0.4,adaptive=20`` (the numbers after NAME= are
    its own until the next NAME=); :func:`detector._validate.per_joint` checks the count.
    """
    groups: list[tuple[str | None, list[str]]] = []
    for item in text.split(","):
        if "=" in item:
            name, value = item.split("=", 1)
            if name not in names:
                raise ConfigError(f"{flag}: no detector {name!r} in this run (detectors: {', '.join(names)})")
            groups.append((name, [value]))
        elif groups and (joints is not None or groups[-1][0] is None):
            groups[-1][1].append(item)
        else:
            groups.append((None, [item]))
    out: dict[str, float | tuple[float, ...]] = {}
    for name, items in groups:
        try:
            numbers = [float(v) for v in items]
        except ValueError as exc:
            what = "a number, one per joint" if joints is not None else "a number"
            raise ConfigError(f"{flag} needs {what} or NAME=NUMBER, got {text!r}") from exc
        if joints is None and len(numbers) > 1:
            raise ConfigError(f"{flag} takes one number per detector (NAME=NUMBER,...), got {text!r}")
        try:
            value = per_joint(flag, "", numbers[0] if len(numbers) == 1 else numbers, joints)
        except InvalidParameterError as exc:  # exc.field: "" or the entry's index, "[1]"
            raise ConfigError(f"{flag}{exc.field or ''}: {exc.problem}") from exc
        out.update(dict.fromkeys([name] if name else names, value))
    return out, {name for name, _ in groups if name}


def _read_thresholds(text: str, names: list[str], arm: object, joints: int) -> dict[str, float | tuple[float, ...]]:
    """``--thresholds``: a file from ``calibrate`` (of this arm), or one number or one per joint (``joints``
    of them) for every detector."""
    path = Path(text)
    if path.suffix == ".toml" or path.is_file():
        out = read_thresholds_file(path, arm)  # type: ignore[arg-type]
        unknown = sorted(set(out) - set(names))
        if unknown:
            raise ConfigError(f"{text}: key 'thresholds.{unknown[0]}': no such detector in this run")
        return out
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError as exc:
        raise ConfigError(f"--thresholds needs a file, one number or one per joint, got {text!r}") from exc
    return dict.fromkeys(names, per_joint("--thresholds", "", values[0] if len(values) == 1 else values, joints))


class Flag:
    """Names a flag in the errors of what it sets (``--eta: must be > 0, got -5.0``), never the field."""

    def __init__(self, flag: str, typed: str | None = None) -> None:
        self.flag = flag if typed is None else f"{flag} {typed}"

    def __enter__(self) -> None:
        return None

    def __exit__(self, kind, exc, tb) -> None:
        if isinstance(exc, InvalidParameterError):
            raise ConfigError(f"{self.flag}: {exc.problem}") from exc


def _sensor_overrides(sensors: SensorConfig, args: argparse.Namespace) -> SensorConfig:
    """The sensor flags (``--noise-position`` ...) over the scenario's sensors."""
    for flag, field_name in (
        ("noise_position", "position_noise_std"),
        ("noise_velocity", "velocity_noise_std"),
        ("noise_torque", "torque_noise_std"),
        ("encoder_counts", "encoder_counts_per_rev"),
        ("latency_steps", "latency_steps"),
    ):
        value = getattr(args, flag)
        if value is not None:
            with Flag(f"--{flag.replace('_', '-')}"):
                sensors = replace(sensors, **{field_name: value})
    return sensors


def apply_overrides(scenario: Scenario, args: argparse.Namespace) -> Scenario:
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
            with Flag("--duration"):
                # Pushes given on the command line must fit; the scenario's own are cut or left out, with a note.
                if not pushes:
                    longer, episode = episode, episode.shortened(args.duration)
                    for note in longer.left_out_by(args.duration):
                        print(f"collision-testbed: note: {note}", file=sys.stderr)
                else:
                    episode = replace(episode, duration_s=args.duration)
        if args.seed is not None:
            with Flag("--seed"):
                episode = replace(episode, seed=args.seed)
        episode = replace(episode, sensors=_sensor_overrides(episode.sensors, args))
        if args.model_error is not None:
            with Flag("--model-error"):
                detectors = [replace(d, arm=with_model_error(episode.arm, args.model_error)) for d in detectors]
        joints = as_serial_arm(episode.arm).n
        gains = {}
        for field_name, (flag, per) in gain_settings().items():
            given = getattr(args, flag.replace("-", "_"), None)
            if given:
                gains[field_name] = (flag, *per_detector(given, names, f"--{flag}", joints if per else None))
        thresholds = {}
        given = getattr(args, "thresholds", None)
        if given:
            with Flag("--thresholds"):
                thresholds = _read_thresholds(given, names, episode.arm, joints)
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
                with Flag(f"--{flag}", f"(detector {d.name!r})" if d.name in explicit else None):
                    config = replace(config, **{field_name: per[d.name]})
            with Flag("--thresholds"):
                updated.append(replace(d, config=config, thresholds=thresholds.get(d.name, d.thresholds)))
        detectors = updated
    except InvalidParameterError as exc:
        raise ConfigError(str(exc)) from exc
    return replace(scenario, episode=episode, detectors=tuple(detectors))


def count(text: str) -> int:
    """A whole number >= 1, for flags that count what is done (a check of no state checks nothing)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: at least 1")
    return value


def out_flag(text: str) -> str:
    # Path("") is ".", which would be refused as the current directory: say what was typed instead.
    if not text.strip():
        raise ConfigError("--out is an empty path: give a directory, e.g. --out runs/NAME")
    return text


def add_scenario_args(p: argparse.ArgumentParser, pushes: bool = True) -> None:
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
    for field_name, (flag, per) in gain_settings().items():
        generic = f"{field_name} of every detector that has it" + (", one number or one per joint" if per else "")
        p.add_argument(f"--{flag}", metavar=flag.upper(), help=GAIN_HELP.get(field_name, generic + "; or NAME=V"))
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
