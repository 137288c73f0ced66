"""The grid of a sweep: its axes (:class:`SweepConfig`, from a sweep file and flags), its points and
the scenario each point runs."""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from detector.exceptions import ConfigError
from detector.io.scenario import (
    DEFAULT_ROBOT,
    DEFAULT_SCENARIO,
    Scenario,
    builtin_scenarios,
    is_scenario_file,
    load_scenario,
    read_toml,
    with_model_error,
)
from detector.model.dynamics import as_serial_arm
from detector.robot.description import EE
from detector.sim.pushes import PAPER_PUSHES, Push

__all__ = [
    "DIRECTION_SETS",
    "SCENARIO_DIGEST",
    "SweepConfig",
    "SweepPoint",
    "parse_range",
    "parse_directions",
    "sweep_points",
    "point_scenario",
    "grid_hash",
    "load_sweep_config",
]


def _unit(v: Sequence[float]) -> tuple[float, float, float]:
    a = np.asarray(v, dtype=float)
    return tuple(float(x) for x in a / np.linalg.norm(a))  # type: ignore[return-value]


DIRECTION_SETS: dict[str, tuple[tuple[str, tuple[float, float, float]], ...]] = {
    "paper": (("push1", _unit(PAPER_PUSHES[0].force_world)), ("push2", _unit(PAPER_PUSHES[1].force_world))),
    "axes": tuple(
        (f"{sign}{axis}", tuple(float(s if i == k else 0.0) for i in range(3)))  # type: ignore[misc]
        for k, axis in enumerate("xyz")
        for sign, s in (("+", 1.0), ("-", -1.0))
    ),
}
"""Named direction sets: ``paper`` (the directions of the paper's two pushes) and ``axes`` (±x, ±y, ±z)."""


def parse_range(text: str, name: str, minimum: float = 0.0, strict: bool = False) -> tuple[float, ...]:
    """``start:stop:count`` (inclusive, evenly spaced) or a comma list, each value >= ``minimum`` (> if strict)."""
    text = text.strip()
    try:
        if ":" in text:
            parts = text.split(":")
            if len(parts) != 3:
                raise ValueError
            start, stop, count = float(parts[0]), float(parts[1]), int(parts[2])
            if count < 1:
                raise ConfigError(f"{name}: {text!r} is an empty range (count {count} < 1)")
            if stop < start:
                raise ConfigError(f"{name}: {text!r} is inverted (stop {stop:g} < start {start:g})")
            values = tuple(float(v) for v in np.linspace(start, stop, count))
        else:
            values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError as exc:
        raise ConfigError(f"{name}: {text!r} is neither start:stop:count nor a comma list of numbers") from exc
    if not values:
        raise ConfigError(f"{name}: no values in {text!r}")
    for v in values:
        if not _within(v, minimum, strict):
            raise ConfigError(f"{name}: value {v:g} in {text!r} must be finite and {_bound(minimum, strict)}")
    return values


def _within(v: float, minimum: float, strict: bool) -> bool:
    return math.isfinite(v) and (v > minimum if strict else v >= minimum)


def _bound(minimum: float, strict: bool) -> str:
    return f"{'>' if strict else '>='} {minimum:g}"


# Each swept axis: its smallest allowed value and whether that value itself is excluded.
_RANGES: dict[str, tuple[float, bool]] = {
    "magnitudes": (0.0, False),  # 0 N: a point without force, the false-alarm baseline
    "onsets": (0.0, False),
    "durations": (0.0, True),
    "k": (0.0, True),
    "gamma": (0.0, False),  # 0 freezes X_hat
    "thresholds": (0.0, True),
    "model_error": (-1.0, True),  # a fraction: -100 % would be a massless arm
}


def parse_directions(text: str) -> tuple[tuple[str, tuple[float, float, float]], ...]:
    """A named set (``paper``, ``axes``) or vectors ``x,y,z;x,y,z`` (normalized; a zero vector is an error)."""
    text = text.strip()
    if text in DIRECTION_SETS:
        return DIRECTION_SETS[text]
    out = []
    for i, item in enumerate(text.split(";")):
        try:
            v = [float(x) for x in item.split(",")]
        except ValueError as exc:
            raise ConfigError(f"directions: {item!r} is not x,y,z (or a set: {', '.join(DIRECTION_SETS)})") from exc
        if len(v) != 3 or not all(math.isfinite(x) for x in v):
            raise ConfigError(f"directions: {item!r} is not 3 finite numbers x,y,z")
        if np.linalg.norm(v) == 0.0:
            raise ConfigError(f"directions: {item!r} is a zero vector")
        out.append((f"d{i + 1}", _unit(v)))
    return tuple(out)


SCENARIO_DIGEST = "scenario_sha256"
"""The key of :meth:`SweepConfig.to_dict` that holds a scenario file's digest (not a field)."""


def _file_digest(path: str) -> str:
    """The SHA-256 of a file's bytes ("" if it cannot be read: resolving the scenario says why)."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return ""


@dataclass(frozen=True)
class SweepConfig:
    """What to sweep; the defaults are the built-in sweep.

    The default covers the paper's two pushes (its two directions and durations) scaled from 5 to 50 N
    and moved across the whole motion (onsets 2 to 36 s) on the ``paper-collision`` scenario.

    Attributes:
        scenario: the base scenario (its pushes are replaced by each point's): a built-in scenario's name or
            the path of a scenario file (:func:`detector.io.scenario.is_scenario_file`), whose Python
            detectors and ``[robot]`` table come with it; the workers get it parsed.
        robot: the robot it runs on (:func:`detector.robot.registry.load_robot`): for a built-in scenario the
            paper's arm by default; for a file "" (the default) keeps the file's robot, a name replaces it.
        magnitudes: push magnitudes [N], >= 0 (0: a point without force, for the false-alarm baseline).
        onsets: push onsets [s].
        durations: push durations [s].
        directions: (name, unit vector) pairs, world axes.
        points: the contact points the push acts at, by name (``ee``, ``link1`` ... of the scenario's arm).
        duration_s: episode length [s].
        detectors: the scenario's detectors to run (by name); empty for all.
        k: residual gains [1/s] to cross with (every detector's k); empty: the scenario's.
        gamma: adaptation rates [1/s] of the adaptive detectors to cross with; empty: the scenario's.
        thresholds: thresholds [N m] to cross with (the same on every joint and detector); empty: the scenario's.
        model_error: detectors' model errors (fractions) to cross with; empty: the scenario's.
        sample: run a seeded random sample of this many grid points instead of the whole grid (0: all).
        seed: the sweep's seed (of the sample, and the base of every point's sensor-noise seed).
    """

    scenario: str = DEFAULT_SCENARIO
    robot: str = ""
    magnitudes: tuple[float, ...] = tuple(float(v) for v in np.linspace(5.0, 50.0, 10))
    onsets: tuple[float, ...] = tuple(float(v) for v in np.linspace(2.0, 36.0, 10))
    durations: tuple[float, ...] = (0.35, 1.0)
    directions: tuple[tuple[str, tuple[float, float, float]], ...] = DIRECTION_SETS["paper"]
    points: tuple[str, ...] = (EE,)
    duration_s: float = 40.0
    detectors: tuple[str, ...] = ()
    k: tuple[float, ...] = ()
    gamma: tuple[float, ...] = ()
    thresholds: tuple[float, ...] = ()
    model_error: tuple[float, ...] = ()
    sample: int = 0
    seed: int = 0

    def __post_init__(self) -> None:
        if not self.robot and not is_scenario_file(self.scenario):
            object.__setattr__(self, "robot", DEFAULT_ROBOT)
        for name in ("magnitudes", "onsets", "durations"):
            if not getattr(self, name):
                raise ConfigError(f"sweep: {name} is empty")
        for name, (minimum, strict) in _RANGES.items():
            values = tuple(float(v) for v in getattr(self, name))
            for v in values:
                if not _within(v, minimum, strict):
                    raise ConfigError(f"sweep: {name} value {v!r} must be finite and {_bound(minimum, strict)}")
            object.__setattr__(self, name, values)
        if not self.directions:
            raise ConfigError("sweep: directions is empty")
        object.__setattr__(self, "points", tuple(self.points))
        if not self.points:
            raise ConfigError("sweep: points is empty")
        for p in self.points:
            if not isinstance(p, str) or not p.strip():
                raise ConfigError(f"sweep: points must be contact point names (ee, link1 ...), got {p!r}")
        if len(set(self.points)) != len(self.points):
            raise ConfigError(f"sweep: points repeat: {list(self.points)}")
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ConfigError(f"sweep: duration_s must be > 0, got {self.duration_s!r}")
        late = [(o, d) for o in self.onsets for d in self.durations if o + d > self.duration_s]
        if late:
            raise ConfigError(
                f"sweep: a push at {late[0][0]:g} s for {late[0][1]:g} s ends after the episode ({self.duration_s:g} s)"
            )
        for name in ("sample", "seed"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ConfigError(f"sweep: {name} must be a whole number >= 0, got {value!r}")

    def to_dict(self) -> dict[str, Any]:
        """The grid as plain JSON values (``OUT/sweep.json``, and what ``--resume`` compares)."""
        out: dict[str, Any] = {}
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if name == "directions":
                value = [[n, list(v)] for n, v in value]
            elif isinstance(value, tuple):
                value = list(value)
            out[name] = value
        if is_scenario_file(self.scenario):  # the grid includes what the file says: an edited file is another
            out[SCENARIO_DIGEST] = _file_digest(self.scenario)
        return out

    def resolve_scenario(self) -> Scenario:
        """The base scenario, parsed (a file read again at each call), with only the chosen detectors."""
        if is_scenario_file(self.scenario):
            scenario = load_scenario(self.scenario, robot=self.robot or None)
        else:
            scenarios = builtin_scenarios(self.robot)
            if self.scenario not in scenarios:
                raise ConfigError(
                    f"sweep: unknown scenario {self.scenario!r}; choose from {', '.join(scenarios)}, or give a "
                    "scenario file (FILE.toml)"
                )
            scenario = scenarios[self.scenario]
        arm = as_serial_arm(scenario.episode.arm)
        names = [p.name for p in arm.points]
        unknown_points = [p for p in self.points if p not in names]
        if unknown_points:
            raise ConfigError(
                f"sweep: unknown contact point {unknown_points[0]!r}; the arm of {self.scenario} has {', '.join(names)}"
            )
        if self.detectors:
            names = [d.name for d in scenario.detectors]
            unknown = [d for d in self.detectors if d not in names]
            if unknown:
                raise ConfigError(
                    f"sweep: unknown detector {unknown[0]!r}; scenario {self.scenario} has {', '.join(names)}"
                )
            scenario = replace(scenario, detectors=tuple(d for d in scenario.detectors if d.name in self.detectors))
        return scenario


@dataclass(frozen=True)
class SweepPoint:
    """One episode of a sweep. ``index`` is its place in the full grid; ``seed`` follows from its values."""

    index: int
    magnitude_n: float
    onset_s: float
    duration_s: float
    direction_name: str
    direction: tuple[float, float, float]
    k: float | None
    gamma: float | None
    thresholds: float | None
    model_error: float | None
    seed: int
    point: str = EE

    @property
    def force_n(self) -> tuple[float, float, float]:
        return tuple(self.magnitude_n * c for c in self.direction)  # type: ignore[return-value]


def sweep_points(config: SweepConfig) -> list[SweepPoint]:
    """The points of the sweep, in grid order (the sample, if any, sorted by grid index)."""
    axes = (
        config.points,  # outermost: a sweep of the end-effector alone keeps the indices it had without the axis
        config.directions,
        config.durations,
        config.magnitudes,
        config.onsets,
        config.k or (None,),
        config.gamma or (None,),
        config.thresholds or (None,),
        config.model_error or (None,),
    )
    grid = list(itertools.product(*axes))
    chosen = range(len(grid))
    if config.sample and config.sample < len(grid):
        chosen = sorted(np.random.default_rng(config.seed).choice(len(grid), config.sample, replace=False).tolist())
    points = []
    for i in chosen:
        point, (name, vec), dur, mag, onset, k, gamma, thr, err = grid[i]
        key = f"{config.seed}|{name}|{vec}|{dur!r}|{mag!r}|{onset!r}|{k!r}|{gamma!r}|{thr!r}|{err!r}"
        if point != EE:  # the end-effector's points keep the seeds (and so the sensor noise) they had before
            key += f"|{point}"
        seed = zlib.crc32(key.encode()) & 0x7FFFFFFF
        points.append(SweepPoint(i, mag, onset, dur, name, vec, k, gamma, thr, err, seed, point))
    return points


def point_scenario(scenario: Scenario, config: SweepConfig, point: SweepPoint) -> Scenario:
    episode = replace(
        scenario.episode,
        duration_s=config.duration_s,
        pushes=(Push(point.onset_s, point.duration_s, point.force_n, point.point),),
        seed=point.seed,
    )
    detectors = []
    for d in scenario.detectors:
        cfg = d.config
        if point.k is not None and hasattr(cfg, "k"):  # a Python detector has no k of ours
            cfg = replace(cfg, k=point.k)
        if point.gamma is not None and hasattr(cfg, "gamma"):
            cfg = replace(cfg, gamma=point.gamma)
        arm = with_model_error(episode.arm, point.model_error) if point.model_error is not None else d.arm
        thresholds = point.thresholds if point.thresholds is not None else d.thresholds  # one for every joint
        # One detector running away must not cost the point the others' rows: it is recorded instead.
        detectors.append(replace(d, config=cfg, arm=arm, thresholds=thresholds, on_divergence="record"))
    return replace(scenario, episode=episode, detectors=tuple(detectors))


def grid_hash(config: SweepConfig) -> str:
    """A hash of the whole grid (every field of :meth:`SweepConfig.to_dict`): what a point file belongs to."""
    text = json.dumps(config.to_dict(), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def _is_vector(v: Any) -> bool:
    return (
        isinstance(v, list) and len(v) == 3 and all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)
    )


def load_sweep_config(path: str | Path | None = None, overrides: dict[str, Any] | None = None) -> SweepConfig:
    """A :class:`SweepConfig` from a TOML file's ``[sweep]`` table and command-line overrides.

    Keys (all optional): ``scenario``, ``magnitudes``, ``onsets``, ``durations``, ``k``, ``gamma``,
    ``thresholds``, ``model_error`` (each a list of numbers or a ``"start:stop:count"`` string),
    ``directions`` (a set name, a ``"x,y,z;..."`` string or a list of [x, y, z]), ``points`` (contact
    point names: a list or a comma string, ``"ee,link2"``), ``duration_s``,
    ``detectors`` (list of names), ``sample`` and ``seed``. ``overrides`` take the same keys as strings.
    """
    values: dict[str, Any] = {}
    source = "command line"
    if path is not None:
        source = str(path)
        data = read_toml(path, "sweep")
        unknown_top = set(data) - {"sweep"}
        if unknown_top:
            raise ConfigError(f"{source}: key {sorted(unknown_top)[0]!r}: unknown (the sweep goes in a [sweep] table)")
        table = data.get("sweep", {})
        if not isinstance(table, dict):
            raise ConfigError(f"{source}: key 'sweep': must be a table ([sweep] with the keys below it), got {table!r}")
        values = dict(table)
    values.update({k: v for k, v in (overrides or {}).items() if v is not None})
    kwargs: dict[str, Any] = {}
    known = {f for f in SweepConfig.__dataclass_fields__}
    for key, value in values.items():
        where = f"{source}: key 'sweep.{key}'" if path is not None else f"--{key.replace('_', '-')}"
        if key not in known:
            raise ConfigError(f"{where}: unknown key")
        if key in _RANGES:
            minimum, strict = _RANGES[key]
            if isinstance(value, str):
                kwargs[key] = parse_range(value, where, minimum, strict)
            elif isinstance(value, list) and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
                kwargs[key] = parse_range(",".join(repr(float(v)) for v in value), where, minimum, strict)
            else:
                raise ConfigError(f"{where}: must be a list of numbers or 'start:stop:count', got {value!r}")
        elif key == "directions":
            if isinstance(value, str):
                kwargs[key] = parse_directions(value)
            elif isinstance(value, list) and value and all(_is_vector(v) for v in value):
                kwargs[key] = parse_directions(";".join(",".join(repr(float(x)) for x in v) for v in value))
            else:
                raise ConfigError(f"{where}: must be a set name, 'x,y,z;...' or a list of [x, y, z], got {value!r}")
        elif key == "points":
            names = value.split(",") if isinstance(value, str) else value
            if not isinstance(names, list) or not names or not all(isinstance(n, str) and n.strip() for n in names):
                raise ConfigError(f"{where}: must be contact point names (ee, link1 ...), got {value!r}")
            kwargs[key] = tuple(n.strip() for n in names)
        elif key == "detectors":
            names = value.split(",") if isinstance(value, str) else value
            if not isinstance(names, list) or not all(isinstance(n, str) and n.strip() for n in names):
                raise ConfigError(f"{where}: must be detector names, got {value!r}")
            kwargs[key] = tuple(n.strip() for n in names)
        elif key in ("sample", "seed"):
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ConfigError(f"{where}: must be a whole number >= 0, got {value!r}")
            kwargs[key] = value
        elif key == "duration_s":
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ConfigError(f"{where}: must be a number [s], got {value!r}")
            kwargs[key] = float(value)
        elif key in ("scenario", "robot"):
            if not isinstance(value, str):
                raise ConfigError(f"{where}: must be a {key} name, got {value!r}")
            kwargs[key] = value
    config = SweepConfig(**kwargs)
    config.resolve_scenario()  # unknown scenario or detector: say so before any work
    return config
