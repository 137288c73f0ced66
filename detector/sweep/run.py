"""Parameter sweeps: many episodes over push magnitude, onset, duration, direction and contact point.

A sweep is a grid (or a seeded random sample of it) over

- the push: magnitude [N], onset [s], duration [s], direction (unit vectors or named sets) and the
  contact point it acts at (``points``: named points of the arm, ``ee`` by default, ``link2`` ...);
- optionally the detectors' settings (residual gain k, adaptation rate gamma, thresholds) and the
  detectors' model error;

and every point runs one episode of a base scenario with that single push and all its chosen detectors
side by side. Points run in parallel on local processes (one episode per task, nothing shared) or on a
Dask distributed cluster (``scheduler="tcp://..."``): this module does no scheduling of its own.

Results: one Parquet file per finished point under ``OUT/points/`` (written to a temporary name and
renamed, so an interrupted sweep loses nothing and never leaves a half-written point); each records its
point and a hash of the grid (Parquet metadata), and ``resume`` skips the points already there that are
this grid's (any other file there is reported and left out, a truncated one is run again). ``OUT`` must be
new, empty or a sweep of this program (its marker, :mod:`detector.io._outdir`) and is locked for the whole
sweep; a sweep of another grid there is refused, and so is the same grid without ``resume``. At the end
``OUT/results.parquet`` holds one row per point and detector, sorted, with the point's parameters, the
push metrics (detection, isolation, identification), false alarms, wall time and seed; a failed point is a
row with its error (the sweep goes on). What is per joint is in long format in ``OUT/joints.parquet``: one
row per point, detector and joint (n rows for an n-joint arm), with the point's parameters, the joint's
peak residual in the push window, its threshold, whether it crossed, and its contact-free envelope
(:func:`write_tables`).
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import json
import math
import os
import re
import sys
import threading
import time
import zlib
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from detector.exceptions import ConfigError, TestbedError
from detector.io._atomic import replaced
from detector.io._outdir import check_output, claim, read_marker, remove_stale, remove_stale_files, write_marker
from detector.io.scenario import DEFAULT_ROBOT, DEFAULT_SCENARIO, Scenario, builtin_scenarios, with_model_error
from detector.model.dynamics import as_serial_arm
from detector.robot.description import EE
from detector.sim.pushes import PAPER_PUSHES, Push

__all__ = [
    "DIRECTION_SETS",
    "load_sweep_config",
    "SweepConfig",
    "SweepPoint",
    "parse_range",
    "parse_directions",
    "sweep_points",
    "run_point",
    "run_sweep",
    "load_results",
    "load_joint_results",
    "write_tables",
    "scan_points",
    "check_sweep_output",
    "grid_hash",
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


@dataclass(frozen=True)
class SweepConfig:
    """What to sweep; the defaults are the built-in sweep.

    The default covers the paper's two pushes (its two directions and durations) scaled from 5 to 50 N
    and moved across the whole motion (onsets 2 to 36 s) on the ``paper-collision`` scenario.

    Attributes:
        scenario: the base scenario (its pushes are replaced by each point's).
        robot: the robot it runs on (:func:`detector.robot.registry.load_robot`; the paper's arm by default).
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
    robot: str = DEFAULT_ROBOT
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
        return out

    def resolve_scenario(self) -> Scenario:
        scenarios = builtin_scenarios(self.robot)
        if self.scenario not in scenarios:
            raise ConfigError(f"sweep: unknown scenario {self.scenario!r}; choose from {', '.join(scenarios)}")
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


def _point_scenario(scenario: Scenario, config: SweepConfig, point: SweepPoint) -> Scenario:
    episode = replace(
        scenario.episode,
        duration_s=config.duration_s,
        pushes=(Push(point.onset_s, point.duration_s, point.force_n, point.point),),
        seed=point.seed,
    )
    detectors = []
    for d in scenario.detectors:
        cfg = d.config
        if point.k is not None:
            cfg = replace(cfg, k=point.k)
        if point.gamma is not None and hasattr(cfg, "gamma"):
            cfg = replace(cfg, gamma=point.gamma)
        arm = with_model_error(episode.arm, point.model_error) if point.model_error is not None else d.arm
        thresholds = point.thresholds if point.thresholds is not None else d.thresholds  # one for every joint
        # One detector running away must not cost the point the others' rows: it is recorded instead.
        detectors.append(replace(d, config=cfg, arm=arm, thresholds=thresholds, on_divergence="record"))
    return replace(scenario, episode=episode, detectors=tuple(detectors))


_COMMON = ("index", "magnitude_n", "onset_s", "duration_s", "direction_name", "point")
_COMMON += ("k", "gamma", "thresholds", "model_error")
_PER_JOINT = ("peak_residual", "threshold", "crossed", "contact_free_max_abs_residual")
"""The per-joint quantities: list columns (n entries) of a point file, one row per joint in joints.parquet."""


def run_point(scenario: Scenario, config: SweepConfig, point: SweepPoint, record_dir: str | None = None) -> list[dict]:
    """Run one point; one row per detector (or one row with the error if the episode failed)."""
    from detector.episode.run import run_episode

    base = {name: getattr(point, name) for name in _COMMON}
    base.update(direction_x=point.direction[0], direction_y=point.direction[1], direction_z=point.direction[2])
    base["seed"] = point.seed
    start = time.perf_counter()
    try:
        point_scenario = _point_scenario(scenario, config, point)
        if record_dir is not None:
            from detector.io.runner import run_scenario

            result = run_scenario(point_scenario, Path(record_dir) / f"point-{point.index:06d}", figures=False).result
        else:
            result = run_episode(point_scenario.episode, point_scenario.detectors)
    except (TestbedError, ArithmeticError, ValueError) as exc:
        return [
            {
                **base,
                "detector": None,
                "error": f"{type(exc).__name__}: {exc}",
                "wall_time_s": time.perf_counter() - start,
            }
        ]
    wall = time.perf_counter() - start
    rows = []
    for name, trace in result.detectors.items():
        m = trace.metrics
        push = m.pushes[0]
        rows.append(
            {
                **base,
                "detector": name,
                "error": None,
                "wall_time_s": wall,
                "detected": push.detected,
                "delay_ms": push.delay_ms,
                "alarm_at_onset": push.alarm_at_onset,
                "joints": ",".join(map(str, push.joints)),
                "push_link": push.link,
                "isolated_link": push.isolated_link,
                "isolation_correct": push.isolation_correct,
                "force_estimate_error_n": push.force_estimate_error_N,
                "force_estimate_error_isolated_n": push.force_estimate_error_isolated_N,
                "false_alarms": m.false_alarms.count,
                "false_alarm_time_s": m.false_alarms.total_time_s,
                "armed_at_s": m.armed_at_s,
                "unarmed_alarms": m.unarmed_alarms.count,
                "push_armed": push.armed,
                "diverged_at_s": trace.diverged_at_s,
                "peak_residual": list(push.peak_residual),
                "threshold": list(push.thresholds or m.thresholds),  # at the onset (state thresholds)
                "crossed": [j + 1 in push.joints for j in range(len(push.peak_residual))],
                "contact_free_max_abs_residual": list(m.contact_free_max_abs_residual),
            }
        )
    return rows


_POINT_FILE = re.compile(r"point-([0-9]{6})\.parquet")
_META_KEY = b"collision_testbed"


def check_first_point(config: SweepConfig) -> None:
    """What every point's episode would refuse (its logs too large for memory, a path out of reach, a
    detector setting), found before any work rather than as every point failing: the first point's
    episode without its push (the push alone differs between points), checked as it would run."""
    from detector.episode.run import validate_episode

    points = sweep_points(config)
    if points:
        scenario = _point_scenario(config.resolve_scenario(), config, points[0])
        try:
            validate_episode(replace(scenario.episode, pushes=()), scenario.detectors)
        except TestbedError as exc:
            raise ConfigError(f"sweep: every point would fail: {exc}") from exc


def grid_hash(config: SweepConfig) -> str:
    """A hash of the whole grid (every field of :meth:`SweepConfig.to_dict`): what a point file belongs to."""
    text = json.dumps(config.to_dict(), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def _point_record(point: SweepPoint) -> dict[str, Any]:
    """The point's parameter values as plain JSON (what its file records)."""
    record = {name: getattr(point, name) for name in _COMMON}
    record.update(direction=list(point.direction), seed=point.seed)
    return json.loads(json.dumps(record))


def _write_point(points_dir: Path, point: SweepPoint, rows: list[dict], grid: str) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    meta = json.dumps({"grid": grid, "index": point.index, "point": _point_record(point)})
    table = pa.Table.from_pylist(rows, schema=_schema(with_joints=True).with_metadata({_META_KEY: meta.encode()}))
    with replaced(points_dir / f"point-{point.index:06d}.parquet") as tmp:
        pq.write_table(table, tmp)


def _schema(with_joints: bool = False):
    """results.parquet: one row per point and detector (``with_joints``: a point file, which adds the
    per-joint lists of :data:`_PER_JOINT`)."""
    import pyarrow as pa

    f64, i64, s, b = pa.float64(), pa.int64(), pa.string(), pa.bool_()
    fields = [
        ("index", i64),
        ("magnitude_n", f64),
        ("onset_s", f64),
        ("duration_s", f64),
        ("direction_name", s),
        ("point", s),
        ("k", f64),
        ("gamma", f64),
        ("thresholds", f64),
        ("model_error", f64),
        ("direction_x", f64),
        ("direction_y", f64),
        ("direction_z", f64),
        ("seed", i64),
        ("detector", s),
        ("error", s),
        ("wall_time_s", f64),
        ("detected", b),
        ("delay_ms", f64),
        ("alarm_at_onset", b),
        ("joints", s),
        ("push_link", i64),
        ("isolated_link", i64),
        ("isolation_correct", b),
        ("force_estimate_error_n", f64),
        ("force_estimate_error_isolated_n", f64),
        ("false_alarms", i64),
        ("false_alarm_time_s", f64),
        ("armed_at_s", f64),
        ("unarmed_alarms", i64),
        ("push_armed", b),
        ("diverged_at_s", f64),
    ]
    if with_joints:  # the point files: each per-joint quantity as a list of n
        fields += [(name, pa.list_(b if name == "crossed" else f64)) for name in _PER_JOINT]
    return pa.schema(fields)


def _joint_schema():
    """joints.parquet: the point's parameters, detector and joint (1-based), then one value per quantity."""
    import pyarrow as pa

    wide = {f.name: f.type for f in _schema()}
    fields = [(name, wide[name]) for name in (*_COMMON, "detector")] + [("joint", pa.int64())]
    fields += [(name, pa.bool_() if name == "crossed" else pa.float64()) for name in _PER_JOINT]
    return pa.schema(fields)


def _warn_stderr(message: str) -> None:
    print(f"collision-testbed: warning: {message}", file=sys.stderr)


def _point_files(points_dir: Path) -> list[Path]:
    """Every entry of ``points/`` but the hidden ones (temporary files being written)."""
    try:
        return sorted(p for p in points_dir.iterdir() if not p.name.startswith("."))
    except OSError:
        return []


def scan_points(out_dir: str | Path, config: SweepConfig, warn: Callable[[str], None] | None = None) -> dict[int, Path]:
    """The point files of ``out_dir`` that belong to ``config``'s grid, by point index.

    A file counts if its name is ``point-NNNNNN.parquet`` and it records this grid's hash, the index of
    its name and that point's parameter values. Every other file is left out, with one ``warn`` line each
    (a truncated or unreadable one, or a foreign one under the name of one of this grid's points, is run
    again by a resumed sweep and so overwritten).
    """
    import pyarrow.parquet as pq

    say = warn or (lambda message: None)
    points_dir = Path(out_dir) / "points"
    grid = grid_hash(config)
    by_index = {p.index: p for p in sweep_points(config)}
    good: dict[int, Path] = {}
    for path in _point_files(points_dir):
        where = f"{points_dir.name}/{path.name}"
        m = _POINT_FILE.fullmatch(path.name)
        if m is None or not path.is_file():
            say(f"{where} in {out_dir}: not a point file (point-NNNNNN.parquet); left out")
            continue
        index = int(m[1])
        again = f"point {index} will be run again" if index in by_index else "left out"
        try:
            meta = pq.read_schema(path).metadata or {}
            info = json.loads(meta[_META_KEY]) if _META_KEY in meta else None
        except Exception as exc:  # pyarrow raises ArrowInvalid, OSError and more on a damaged file
            say(f"{where} in {out_dir}: unreadable ({type(exc).__name__}: {exc}); {again}")
            continue
        if not isinstance(info, dict):
            say(f"{where} in {out_dir}: records no sweep point (an older version's, or not this program's); {again}")
        elif info.get("grid") != grid:
            say(f"{where} in {out_dir}: a point of another grid; {again}")
        elif info.get("index") != index:
            say(f"{where} in {out_dir}: holds point {info.get('index')!r}, not the {index} of its name; {again}")
        elif index not in by_index:
            say(f"{where} in {out_dir}: point {index} is not in this grid; left out")
        elif info.get("point") != _point_record(by_index[index]):
            say(f"{where} in {out_dir}: its parameter values are not those of point {index}; {again}")
        else:
            good[index] = path
    return good


def done_points(out_dir: Path, config: SweepConfig | None = None) -> set[int]:
    """Indices of the points already written (for ``resume``): with ``config``, only its grid's."""
    if config is not None:
        return set(scan_points(out_dir, config))
    return {int(m[1]) for p in _point_files(Path(out_dir) / "points") if (m := _POINT_FILE.fullmatch(p.name))}


def _config_from_dict(data: Any) -> SweepConfig | None:
    """The :class:`SweepConfig` of a ``sweep.json`` document, or None if it is not one."""
    if not isinstance(data, dict):
        return None
    try:
        kwargs = {}
        for name, value in data.items():
            if name == "directions":
                value = tuple((str(n), tuple(float(x) for x in v)) for n, v in value)
            elif isinstance(value, list):
                value = tuple(value)
            kwargs[name] = value
        config = SweepConfig(**kwargs)
    except (TypeError, ValueError, TestbedError):
        return None
    return config if config.to_dict() == data else None


def _stored(out_dir: Path) -> dict | None:
    """``sweep.json`` of ``out_dir``, None if there is none; an error if it is not valid JSON."""
    path = out_dir / "sweep.json"
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise ConfigError(f"cannot read {path}: {exc.strerror}") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{path}: not UTF-8 text, so not a sweep.json: cannot tell which grid the points are"
        ) from exc
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{path}: not valid JSON ({exc}): cannot tell which grid the points are") from exc


def _load_points(out_dir: str | Path, config: SweepConfig | None):
    """Every finished point's rows with their per-joint lists, sorted by point index and detector."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    out_dir = Path(out_dir)
    if config is None:
        config = _config_from_dict(_stored(out_dir))
    if config is not None:
        files = sorted(scan_points(out_dir, config).values())
    else:
        files = sorted(p for p in _point_files(out_dir / "points") if _POINT_FILE.fullmatch(p.name))
    schema = _schema(with_joints=True)
    if not files:
        return pa.Table.from_pylist([], schema=schema)
    table = pa.concat_tables([pq.read_table(f, schema=schema) for f in files])
    return table.sort_by([("index", "ascending"), ("detector", "ascending")])


def load_results(out_dir: str | Path, config: SweepConfig | None = None):
    """All finished points' rows (one per point and detector; ``results.parquet``), sorted by point index
    and detector.

    Only the points of ``config``'s grid (by default the grid of ``OUT/sweep.json``) are read; without
    either, every ``point-NNNNNN.parquet`` file.
    """
    return _load_points(out_dir, config).select(_schema().names)


def _joint_rows(table) -> Any:
    """The long table of a point-file table: one row per point, detector and joint (failed points: none)."""
    import pyarrow as pa

    rows = []
    for r in table.to_pylist():
        if r["detector"] is None or r["peak_residual"] is None:
            continue
        key = {name: r[name] for name in (*_COMMON, "detector")}
        for j in range(len(r["peak_residual"])):
            rows.append({**key, "joint": j + 1, **{name: r[name][j] for name in _PER_JOINT}})
    return pa.Table.from_pylist(rows, schema=_joint_schema())


def load_joint_results(out_dir: str | Path, config: SweepConfig | None = None):
    """The per-joint results in long format (``joints.parquet``): one row per point, detector and joint,
    with the point's parameters, ``peak_residual`` [N m] (signed, in the push window), ``threshold`` [N m],
    ``crossed`` and ``contact_free_max_abs_residual`` [N m]; sorted by point index, detector and joint."""
    return _joint_rows(_load_points(out_dir, config))


def write_tables(out_dir: str | Path, config: SweepConfig | None = None):
    """Write ``results.parquet`` and ``joints.parquet`` into ``out_dir`` (each whole or not at all) from its
    finished points; returns the results table (:func:`load_results`)."""
    import pyarrow.parquet as pq

    out_dir = Path(out_dir)
    table = _load_points(out_dir, config)
    results = table.select(_schema().names)
    for name, content in (("results.parquet", results), ("joints.parquet", _joint_rows(table))):
        with replaced(out_dir / name) as tmp:
            pq.write_table(content, tmp)
    return results


def _check_existing(out_dir: Path, config: SweepConfig, resume: bool) -> None:
    """A sweep directory takes only its own grid, and only with ``resume`` once it holds points."""
    if not out_dir.is_dir():
        return
    stored = _stored(out_dir)
    files = done_points(out_dir)
    if stored is None:
        if files:
            raise ConfigError(f"{out_dir} holds sweep points but no sweep.json: cannot tell which grid they are")
        return
    if not isinstance(stored, dict):
        raise ConfigError(f"{out_dir / 'sweep.json'} is not a sweep's grid: cannot tell which grid the points are")
    now = config.to_dict()
    for key in sorted(set(stored) | set(now)):
        was = stored.get(key)
        if was != now.get(key):
            if resume:
                raise ConfigError(
                    f"--resume: {out_dir} is a sweep with {key} = {was!r}, this one has {now.get(key)!r}: "
                    "resume with the same grid, or use another --out"
                )
            raise ConfigError(
                f"{out_dir} holds a sweep of another grid ({key} = {was!r}, this one has {now.get(key)!r}): "
                "it is left untouched; choose another --out"
            )
    if files and not resume:
        raise ConfigError(
            f"{out_dir} already holds {len(files)} points of a sweep: use --resume to continue it, or another --out"
        )


def check_sweep_output(out_dir: str | Path, config: SweepConfig, resume: bool) -> None:
    """Refuse ``out_dir`` for this sweep unless it is new, empty, or a sweep of this grid (with ``resume``
    once it holds points): a :class:`~detector.exceptions.TestbedError` saying why. Writes nothing."""
    _check_existing(check_output(out_dir, "sweep"), config, resume)


# ---------------------------------------------------------------- workers end with their parent
PR_SET_PDEATHSIG = 1


def _watch_parent(parent: int) -> None:
    while True:
        time.sleep(1.0)
        if os.getppid() != parent:
            os._exit(1)


def _worker_init(parent: int) -> None:
    """Initializer of the local pool's processes: end when the sweep's process ends, however it ends.

    On Linux the kernel sends SIGKILL when the parent dies (``prctl(PR_SET_PDEATHSIG)``); everywhere a
    daemon thread checks the parent every second. With the workers gone the multiprocessing resource
    tracker, whose pipe they held, ends too.
    """
    if sys.platform.startswith("linux"):
        try:
            import ctypes
            import signal

            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent:  # the parent is already gone
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent,), name="parent-watchdog", daemon=True).start()


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """End the pool's processes now (on an interrupt they would finish their episodes first)."""
    for process in list((getattr(pool, "_processes", None) or {}).values()):
        with contextlib.suppress(OSError, ValueError, AttributeError):
            process.terminate()


def _connect(scheduler: str, timeout_s: float):  # returns a dask.distributed Client
    try:
        from distributed import Client
    except ImportError as exc:
        raise ConfigError("--scheduler needs dask.distributed: pip install 'collision-testbed[dask]'") from exc
    try:
        return Client(scheduler, timeout=f"{timeout_s}s")
    except (OSError, TimeoutError) as exc:
        raise ConfigError(f"cannot reach the Dask scheduler at {scheduler!r}: {exc}") from exc


def run_sweep(
    config: SweepConfig,
    out_dir: str | Path,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    resume: bool = False,
    record: bool = False,
    progress: Callable[[int, int, float], None] | None = None,
    on_point: Callable[[int], None] | None = None,
    scheduler_timeout_s: float = 10.0,
    warn: Callable[[str], None] | None = _warn_stderr,
    finish: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Run the sweep into ``out_dir``; returns run facts (points run, skipped, failed, wall time).

    Args:
        config: the grid.
        out_dir: where ``points/`` and ``results.parquet`` go: a new or empty directory, or a sweep of
            this program. With ``resume`` the points of this grid already there are skipped; without it
            a sweep there that holds points is an error, and so is a sweep of another grid either way.
        workers: local processes (1: in this process).
        scheduler: address of a Dask distributed scheduler; the tasks go there instead (reached before
            anything is written).
        record: also write each point's run directory (summary, recording, timeseries) under ``runs/``.
        progress: called with (done, total, elapsed seconds) after each point.
        on_point: called with each finished point's index (after its rows are on disk).
        scheduler_timeout_s: how long to try to reach the scheduler before giving up [s].
        warn: called with one line per point file left out or run again (default: printed on stderr).
        finish: called with the facts while the sweep still holds ``out_dir``'s lock (to write reports).
    """
    if not isinstance(workers, int) or workers < 1:
        raise ConfigError(f"--workers must be a whole number >= 1, got {workers!r}")
    scenario = config.resolve_scenario()
    points = sweep_points(config)
    check_sweep_output(out_dir, config, resume)  # everything that can refuse it, before anything is written
    client = _connect(scheduler, scheduler_timeout_s) if scheduler else None
    try:
        with claim(out_dir, "sweep") as target:
            _check_existing(target, config, resume)  # again: another process may have written it meanwhile
            points_dir = target / "points"
            try:
                target.mkdir(parents=True, exist_ok=True)
                if read_marker(target) is None:  # first: a directory with anything in it must say whose it is
                    write_marker(target, "sweep")
                points_dir.mkdir(exist_ok=True)
                with replaced(target / "sweep.json") as tmp:
                    tmp.write_text(json.dumps(config.to_dict(), indent=2) + "\n")
            except OSError as exc:
                raise TestbedError(f"cannot write the output directory {str(out_dir)!r}: {exc.strerror}") from exc
            for directory in (target, points_dir, target / "figures"):
                remove_stale_files(directory)
            remove_stale(target / "runs")  # --record: point runs of a killed sweep
            existing = scan_points(target, config, warn)
            todo = [p for p in points if p.index not in existing]
            record_dir = str(target / "runs") if record else None
            facts = _run_points(scenario, config, todo, points_dir, record_dir, workers, client, progress, on_point)
            facts.update(points=len(points), skipped=len(points) - len(todo))
            facts["workers"] = workers if client is None else f"dask {scheduler}"
            facts = {
                k: facts[k]
                for k in ("points", "run", "skipped", "failed", "wall_time_s", "episodes_per_min", "workers")
            }
            if finish is not None:
                finish(facts)
            return facts
    finally:
        if client is not None:
            client.close()


def _run_points(
    scenario: Scenario,
    config: SweepConfig,
    todo: list[SweepPoint],
    points_dir: Path,
    record_dir: str | None,
    workers: int,
    client: Any,
    progress: Callable[[int, int, float], None] | None,
    on_point: Callable[[int], None] | None,
) -> dict[str, Any]:
    grid = grid_hash(config)
    start = time.perf_counter()
    failed = 0

    def finish(point: SweepPoint, rows: list[dict], done: int) -> None:
        nonlocal failed
        failed += any(r["error"] for r in rows)
        _write_point(points_dir, point, rows, grid)
        if on_point is not None:
            on_point(point.index)
        if progress is not None:
            progress(done, len(todo), time.perf_counter() - start)

    if client is not None:
        from distributed import as_completed

        futures = {client.submit(run_point, scenario, config, p, record_dir, pure=False): p for p in todo}
        for done, future in enumerate(as_completed(futures), 1):
            finish(futures[future], future.result(), done)
    elif workers == 1:
        for done, point in enumerate(todo, 1):
            finish(point, run_point(scenario, config, point, record_dir), done)
    else:
        import multiprocessing

        with ProcessPoolExecutor(
            max_workers=workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_worker_init,
            initargs=(os.getpid(),),
        ) as pool:
            pending = {pool.submit(run_point, scenario, config, p, record_dir): p for p in todo}
            done = 0
            try:
                while pending:
                    finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                    for future in finished:
                        done += 1
                        finish(pending.pop(future), future.result(), done)
            except BaseException:
                # An interrupt, SIGTERM or a failed write: end the workers now instead of waiting for their
                # episodes (the pool then fails the pending futures itself; cancelling them as well would
                # make its manager thread raise InvalidStateError on Python 3.11).
                _stop_workers(pool)
                raise
    wall = time.perf_counter() - start
    return {
        "run": len(todo),
        "failed": failed,
        "wall_time_s": wall,
        "episodes_per_min": len(todo) / wall * 60.0 if wall > 0 and todo else None,
    }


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
    from detector.io.scenario import read_toml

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
