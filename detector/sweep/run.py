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

This module runs a sweep end to end (:func:`run_sweep`) and gathers the sweep's API; the grid is
:mod:`detector.sweep.grid`, the Parquet store and resume :mod:`detector.sweep.store`, and where the
points run (this process, worker processes, Dask) :mod:`detector.sweep.executor`.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from detector.exceptions import ConfigError, TestbedError
from detector.io._atomic import replaced
from detector.io._outdir import claim, read_marker, remove_stale, remove_stale_files, write_marker
from detector.sweep.executor import Execution, check_first_point, connect, run_point, run_points
from detector.sweep.grid import (
    DIRECTION_SETS,
    SweepConfig,
    SweepPoint,
    grid_hash,
    load_sweep_config,
    parse_directions,
    parse_range,
    sweep_points,
)
from detector.sweep.store import (
    check_existing,
    check_sweep_output,
    load_joint_results,
    load_results,
    scan_points,
    warn_stderr,
    write_tables,
)

# The sweep's API in one place (bench.py, the CLI and scripts import it from here); each lives in its module.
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
    "check_first_point",
    "SweepOptions",
]


@dataclass(frozen=True)
class SweepOptions:
    """How :func:`run_sweep` runs a grid (its keyword arguments).

    Attributes:
        workers: local processes (1: in this process).
        scheduler: address of a Dask distributed scheduler; the tasks go there instead (reached before
            anything is written).
        resume: skip the points of this grid already in the output directory.
        record: also write each point's run directory (summary, recording, timeseries) under ``runs/``.
        progress: called with (done, total, elapsed seconds) after each point.
        on_point: called with each finished point's index (after its rows are on disk).
        scheduler_timeout_s: how long to try to reach the scheduler before giving up [s].
        warn: called with one line per point file left out or run again (default: printed on stderr).
        finish: called with the facts while the sweep still holds the directory's lock (to write reports).
    """

    workers: int = 1
    scheduler: str | None = None
    resume: bool = False
    record: bool = False
    progress: Callable[[int, int, float], None] | None = None
    on_point: Callable[[int], None] | None = None
    scheduler_timeout_s: float = 10.0
    warn: Callable[[str], None] | None = warn_stderr
    finish: Callable[[dict[str, Any]], None] | None = None


def run_sweep(config: SweepConfig, out_dir: str | Path, **options: Any) -> dict[str, Any]:
    """Run the sweep into ``out_dir``; returns run facts (points run, skipped, failed, wall time).

    Args:
        config: the grid.
        out_dir: where ``points/`` and ``results.parquet`` go: a new or empty directory, or a sweep of
            this program. With ``resume`` the points of this grid already there are skipped; without it
            a sweep there that holds points is an error, and so is a sweep of another grid either way.
        options: the fields of :class:`SweepOptions`, as keywords.
    """
    known = {f.name for f in fields(SweepOptions)}
    unknown = sorted(set(options) - known)
    if unknown:
        raise TypeError(f"run_sweep() got an unexpected keyword argument {unknown[0]!r}")
    opts = SweepOptions(**options)
    if not isinstance(opts.workers, int) or opts.workers < 1:
        raise ConfigError(f"--workers must be a whole number >= 1, got {opts.workers!r}")
    scenario = config.resolve_scenario()
    points = sweep_points(config)
    check_sweep_output(out_dir, config, opts.resume)  # everything that can refuse it, before anything is written
    client = connect(opts.scheduler, opts.scheduler_timeout_s) if opts.scheduler else None
    try:
        with claim(out_dir, "sweep") as target:
            check_existing(target, config, opts.resume)  # again: another process may have written it meanwhile
            _prepare(target, out_dir, config)
            existing = scan_points(target, config, opts.warn)
            todo = [p for p in points if p.index not in existing]
            record_dir = str(target / "runs") if opts.record else None
            execution = Execution(opts.workers, client, record_dir, opts.progress, opts.on_point)
            facts = run_points(scenario, config, todo, target / "points", execution)
            facts.update(points=len(points), skipped=len(points) - len(todo))
            facts["workers"] = opts.workers if client is None else f"dask {opts.scheduler}"
            facts = {
                k: facts[k]
                for k in ("points", "run", "skipped", "failed", "wall_time_s", "episodes_per_min", "workers")
            }
            if opts.finish is not None:
                opts.finish(facts)
            return facts
    finally:
        if client is not None:
            client.close()


def _prepare(target: Path, out_dir: str | Path, config: SweepConfig) -> None:
    """The sweep's directory, marked as ours, with ``points/`` and ``sweep.json``, and without what a killed
    sweep left half-written."""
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
