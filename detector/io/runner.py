"""Run a scenario into an output directory: summary, recording, time series and figures, all or nothing.

Everything is written into a temporary directory ``.NAME.tmp-PID`` beside the target and renamed into
place at the end, so that a failed or interrupted run leaves no partial output (and an earlier run's
directory is replaced only by a complete new one). The target must be new, empty or an earlier run of
this program (its marker, :mod:`detector.io._outdir`), is locked against a second writer for the whole run,
and is checked before anything is simulated.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from detector.episode.run import EpisodeResult, run_episode
from detector.exceptions import TestbedError
from detector.io._atomic import temporary_path
from detector.io._outdir import MARKER, claim, write_marker
from detector.io.scenario import Scenario
from detector.io.summary import summarize

__all__ = ["RunOutput", "run_scenario", "save_timeseries"]


RUN_FILES = frozenset({MARKER, "summary.json", "timeseries.npz", "recording.rrd", "figures", "figures/fig*.png"})
"""What a run directory holds (patterns of paths in it): one holding anything else, at any depth, is not
replaced (it would be deleted)."""


@dataclass
class RunOutput:
    """What a run produced: the directory, the summary document and the episode itself."""

    out_dir: Path
    summary: dict[str, Any]
    result: EpisodeResult


def save_timeseries(result: EpisodeResult, path: Path) -> None:
    """The episode's arrays as ``.npz``: the logged physics steps by name (``t`` their times), and per
    detector ``<name>/t``, ``<name>/residual``, ``<name>/adapting`` and, for adaptive detectors,
    ``<name>/parameters`` at the times ``<name>/parameters_t`` (every ``log_every``-th sample)."""
    arrays = {name: getattr(result, name) for name in ("t", "q", "qd", "q_sensed", "qd_sensed", "q_des")}
    for name in ("qd_des", "qdd_des", "tau", "tau_ext", "force", "ee", "ee_des"):
        arrays[name] = getattr(result, name)
    for name, trace in result.detectors.items():
        arrays[f"{name}/t"] = trace.t
        arrays[f"{name}/residual"] = trace.residual
        arrays[f"{name}/adapting"] = trace.adapting
        if trace.parameters is not None:
            arrays[f"{name}/parameters"] = trace.parameters
            arrays[f"{name}/parameters_t"] = trace.parameters_t
    with open(path, "wb") as f:
        np.savez(f, **arrays)


def _prepare(out_dir: Path) -> Path:
    """A fresh temporary directory ``.NAME.tmp-PID`` beside ``out_dir`` (absolute), with the run marker."""
    tmp = temporary_path(out_dir)
    try:
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir()
        write_marker(tmp, "run")
    except OSError as exc:
        raise TestbedError(f"cannot write the output directory {str(out_dir)!r}: {exc.strerror}") from exc
    return tmp


@contextlib.contextmanager
def _signals_deferred() -> Iterator[None]:
    """Ctrl-C, SIGTERM and SIGHUP wait until the block has run (they are delivered right after it)."""
    signals = {getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name)}
    try:
        previous = signal.pthread_sigmask(signal.SIG_BLOCK, signals)
    except (AttributeError, OSError, ValueError):  # no pthread_sigmask on this platform
        previous = None
    try:
        yield
    finally:
        if previous is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, previous)


class _SwapFailedError(Exception):
    """The finished run could not be put in place; ``kept`` is where its results are now."""

    def __init__(self, kept: Path, reason: str) -> None:
        super().__init__(reason)
        self.kept = kept


def _commit(tmp: Path, out_dir: Path) -> None:
    """Put ``tmp`` in place of ``out_dir`` (absolute): rename the old one away, the new one in, drop the old.

    If a rename fails, the old output stays (or is put back) and the new results are moved to
    ``NAME.new-TIME`` beside it (or stay in ``tmp``): :class:`_SwapFailedError` says where.
    """
    # Ctrl-C or SIGTERM now would leave the old output renamed away and the new one not yet in place.
    with _signals_deferred():
        old = None
        try:
            if out_dir.exists():
                old = out_dir.with_name(f".{out_dir.name}.old-{os.getpid()}")
                os.replace(out_dir, old)
            os.replace(tmp, out_dir)
        except OSError as exc:
            if old is not None and not out_dir.exists():
                with contextlib.suppress(OSError):
                    os.replace(old, out_dir)
            stamp = time.strftime("%Y%m%d-%H%M%S")
            kept = out_dir.with_name(f"{out_dir.name}.new-{stamp}-{os.getpid()}")
            try:
                os.replace(tmp, kept)
            except OSError:
                kept = tmp
            moved = old is not None and old.exists()
            before = f"the earlier output is in {str(old)!r}" if moved else "it is unchanged"
            reason = f"{exc.strerror or exc}: {before}, and this run's results are in {str(kept)!r}"
            raise _SwapFailedError(kept, reason) from exc
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)


def run_scenario(
    scenario: Scenario,
    out_dir: str | Path,
    *,
    record: bool = True,
    figures: bool = True,
    spawn: bool = False,
    progress: Callable[[float], None] | None = None,
) -> RunOutput:
    """Run ``scenario`` and write its outputs into ``out_dir`` (replaced whole, or left untouched).

    Files: ``summary.json``, ``timeseries.npz``, ``recording.rrd`` (unless ``record`` is off or ``spawn``
    streams to a viewer instead) and ``figures/*.png`` (unless ``figures`` is off).
    """
    out_dir = Path(out_dir)
    # Checked before anything runs: out_dir must be new, empty or an earlier run; one writer at a time.
    with claim(out_dir, "run", RUN_FILES) as target:
        tmp = _prepare(target)
        keep_tmp = False
        try:
            result = run_episode(scenario.episode, scenario.detectors, progress=progress)
            summary = summarize(scenario, result, result.engine)
            (tmp / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
            save_timeseries(result, tmp / "timeseries.npz")
            if record or spawn:
                from detector.io.recording import write_recording

                write_recording(result, tmp / "recording.rrd", scenario.name, spawn=spawn)
            if figures:
                from detector.io.figures import write_figures

                write_figures(result, tmp / "figures", scenario.name)
            try:
                _commit(tmp, target)
            except _SwapFailedError as exc:
                keep_tmp = exc.kept == tmp
                raise TestbedError(f"cannot replace the output directory {str(out_dir)!r}: {exc}") from exc
        finally:
            if tmp.exists() and not keep_tmp:
                shutil.rmtree(tmp, ignore_errors=True)
    return RunOutput(out_dir=out_dir, summary=summary, result=result)
