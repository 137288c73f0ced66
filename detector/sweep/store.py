"""The Parquet store of a sweep: one file per finished point (with its grid's hash), what ``resume`` finds
there, the output directory's checks, and the tables of all points (``results.parquet``, ``joints.parquet``)."""

from __future__ import annotations

import json
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from detector.exceptions import ConfigError, TestbedError
from detector.io._atomic import replaced
from detector.io._outdir import check_output
from detector.sweep.grid import SCENARIO_DIGEST, SweepConfig, SweepPoint, grid_hash, sweep_points

__all__ = [
    "COMMON",
    "PER_JOINT",
    "write_point",
    "scan_points",
    "done_points",
    "config_from_dict",
    "load_results",
    "load_joint_results",
    "write_tables",
    "check_existing",
    "check_sweep_output",
    "warn_stderr",
]

COMMON = ("index", "magnitude_n", "onset_s", "duration_s", "direction_name", "point")
COMMON += ("k", "gamma", "thresholds", "model_error")

PER_JOINT = ("peak_residual", "threshold", "crossed", "contact_free_max_abs_residual")
"""The per-joint quantities: list columns (n entries) of a point file, one row per joint in joints.parquet."""


_POINT_FILE = re.compile(r"point-([0-9]{6})\.parquet")

_META_KEY = b"collision_testbed"


def _point_record(point: SweepPoint) -> dict[str, Any]:
    """The point's parameter values as plain JSON (what its file records)."""
    record = {name: getattr(point, name) for name in COMMON}
    record.update(direction=list(point.direction), seed=point.seed)
    return json.loads(json.dumps(record))


def write_point(points_dir: Path, point: SweepPoint, rows: list[dict], grid: str) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    meta = json.dumps({"grid": grid, "index": point.index, "point": _point_record(point)})
    table = pa.Table.from_pylist(rows, schema=_schema(with_joints=True).with_metadata({_META_KEY: meta.encode()}))
    with replaced(points_dir / f"point-{point.index:06d}.parquet") as tmp:
        pq.write_table(table, tmp)


def _schema(with_joints: bool = False):
    """results.parquet: one row per point and detector (``with_joints``: a point file, which adds the
    per-joint lists of :data:`PER_JOINT`)."""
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
        fields += [(name, pa.list_(b if name == "crossed" else f64)) for name in PER_JOINT]
    return pa.schema(fields)


def _joint_schema():
    """joints.parquet: the point's parameters, detector and joint (1-based), then one value per quantity."""
    import pyarrow as pa

    wide = {f.name: f.type for f in _schema()}
    fields = [(name, wide[name]) for name in (*COMMON, "detector")] + [("joint", pa.int64())]
    fields += [(name, pa.bool_() if name == "crossed" else pa.float64()) for name in PER_JOINT]
    return pa.schema(fields)


def warn_stderr(message: str) -> None:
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


def config_from_dict(data: Any) -> SweepConfig | None:
    """The :class:`SweepConfig` of a ``sweep.json`` document, or None if it is not one."""
    if not isinstance(data, dict):
        return None
    try:
        kwargs = {}
        for name, value in data.items():
            if name == SCENARIO_DIGEST:  # not a field: to_dict recomputes it, compared below
                continue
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
        config = config_from_dict(_stored(out_dir))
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
        key = {name: r[name] for name in (*COMMON, "detector")}
        for j in range(len(r["peak_residual"])):
            rows.append({**key, "joint": j + 1, **{name: r[name][j] for name in PER_JOINT}})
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


def check_existing(out_dir: Path, config: SweepConfig, resume: bool) -> None:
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
    check_existing(check_output(out_dir, "sweep"), config, resume)
