"""Where a sweep's points run: one point's episode (:func:`run_point`), in this process, on local worker
processes that end with their parent, or on a Dask cluster (:func:`run_points`)."""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from detector.exceptions import ConfigError, TestbedError
from detector.io.scenario import Scenario
from detector.sweep.grid import SweepConfig, SweepPoint, grid_hash, point_scenario, sweep_points
from detector.sweep.store import COMMON, write_point

__all__ = ["Execution", "run_point", "run_points", "check_first_point", "connect"]


@dataclass(frozen=True)
class Execution:
    """How a sweep's points run and what is told as they finish.

    Attributes:
        workers: local processes (1: in this process).
        client: a ``dask.distributed`` Client (:func:`connect`): the tasks go there instead; None: local.
        record_dir: where each point's run directory goes (None: not written).
        progress: called with (done, total, elapsed seconds) after each point.
        on_point: called with each finished point's index (after its rows are on disk).
    """

    workers: int = 1
    client: Any = None
    record_dir: str | None = None
    progress: Callable[[int, int, float], None] | None = None
    on_point: Callable[[int], None] | None = None


def run_point(scenario: Scenario, config: SweepConfig, point: SweepPoint, record_dir: str | None = None) -> list[dict]:
    """Run one point; one row per detector (or one row with the error if the episode failed)."""
    from detector.episode.run import run_episode

    base = {name: getattr(point, name) for name in COMMON}
    base.update(direction_x=point.direction[0], direction_y=point.direction[1], direction_z=point.direction[2])
    base["seed"] = point.seed
    start = time.perf_counter()
    try:
        chosen = point_scenario(scenario, config, point)
        if record_dir is not None:
            from detector.io.runner import run_scenario

            result = run_scenario(chosen, Path(record_dir) / f"point-{point.index:06d}", figures=False).result
        else:
            result = run_episode(chosen.episode, chosen.detectors)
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


def check_first_point(config: SweepConfig) -> None:
    """What every point's episode would refuse (its logs too large for memory, a path out of reach, a
    detector setting), found before any work rather than as every point failing: the first point's
    episode without its push (the push alone differs between points), checked as it would run."""
    from detector.episode.run import validate_episode

    points = sweep_points(config)
    if points:
        scenario = point_scenario(config.resolve_scenario(), config, points[0])
        try:
            validate_episode(replace(scenario.episode, pushes=()), scenario.detectors)
        except TestbedError as exc:
            raise ConfigError(f"sweep: every point would fail: {exc}") from exc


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


def connect(scheduler: str, timeout_s: float):  # returns a dask.distributed Client
    try:
        from distributed import Client
    except ImportError as exc:
        raise ConfigError("--scheduler needs dask.distributed: pip install 'collision-testbed[dask]'") from exc
    try:
        return Client(scheduler, timeout=f"{timeout_s}s")
    except (OSError, TimeoutError) as exc:
        raise ConfigError(f"cannot reach the Dask scheduler at {scheduler!r}: {exc}") from exc


def run_points(
    scenario: Scenario, config: SweepConfig, todo: list[SweepPoint], points_dir: Path, execution: Execution
) -> dict[str, Any]:
    """Run ``todo`` as ``execution`` says, each point's rows written to ``points_dir`` as it finishes; the
    facts (points run, failed, wall time, rate)."""
    grid = grid_hash(config)
    start = time.perf_counter()
    failed = 0

    def finish(point: SweepPoint, rows: list[dict], done: int) -> None:
        nonlocal failed
        failed += any(r["error"] for r in rows)
        write_point(points_dir, point, rows, grid)
        if execution.on_point is not None:
            execution.on_point(point.index)
        if execution.progress is not None:
            execution.progress(done, len(todo), time.perf_counter() - start)

    record_dir = execution.record_dir
    if execution.client is not None:
        from distributed import as_completed

        futures = {execution.client.submit(run_point, scenario, config, p, record_dir, pure=False): p for p in todo}
        for done, future in enumerate(as_completed(futures), 1):
            finish(futures[future], future.result(), done)
    elif execution.workers == 1:
        for done, point in enumerate(todo, 1):
            finish(point, run_point(scenario, config, point, record_dir), done)
    else:
        _run_on_processes(execution.workers, [(p, (scenario, config, p, record_dir)) for p in todo], finish)
    wall = time.perf_counter() - start
    return {
        "run": len(todo),
        "failed": failed,
        "wall_time_s": wall,
        "episodes_per_min": len(todo) / wall * 60.0 if wall > 0 and todo else None,
    }


def _run_on_processes(
    workers: int, tasks: list[tuple[SweepPoint, tuple]], finish: Callable[[SweepPoint, list[dict], int], None]
) -> None:
    """:func:`run_point` of each task's arguments on ``workers`` spawned processes that end with this one."""
    import multiprocessing

    with ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_worker_init,
        initargs=(os.getpid(),),
    ) as pool:
        pending = {pool.submit(run_point, *args): point for point, args in tasks}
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
