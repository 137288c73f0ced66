"""Run a scenario into an output directory: summary, recording, time series and figures, all or nothing.

Everything is written into a temporary directory beside the target and renamed into place at the end,
so that a failed or interrupted run leaves no partial output (and an earlier run's directory is replaced
only by a complete new one).
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from detector.episode import EpisodeResult, run_episode
from detector.exceptions import TestbedError
from detector.scenario import Scenario
from detector.summary import summarize

__all__ = ["RunOutput", "run_scenario", "save_timeseries"]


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
    parent = out_dir.resolve().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp = parent / f".{out_dir.name}.tmp-{os.getpid()}"
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir()
    except OSError as exc:
        raise TestbedError(f"cannot write the output directory {str(out_dir)!r}: {exc.strerror}") from exc
    return tmp


def _commit(tmp: Path, out_dir: Path) -> None:
    old = None
    if out_dir.exists():
        old = out_dir.with_name(f".{out_dir.name}.old-{os.getpid()}")
        os.replace(out_dir, old)
    os.replace(tmp, out_dir)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def run_scenario(
    scenario: Scenario,
    out_dir: str | Path,
    *,
    record: bool = True,
    figures: bool = True,
    spawn: bool = False,
    engine: str = "auto",
    progress: Callable[[float], None] | None = None,
) -> RunOutput:
    """Run ``scenario`` and write its outputs into ``out_dir`` (replaced whole, or left untouched).

    Files: ``summary.json``, ``timeseries.npz``, ``recording.rrd`` (unless ``record`` is off or ``spawn``
    streams to a viewer instead) and ``figures/*.png`` (unless ``figures`` is off).
    """
    out_dir = Path(out_dir)
    tmp = _prepare(out_dir)
    try:
        result = run_episode(scenario.episode, scenario.detectors, progress=progress, engine=engine)
        summary = summarize(scenario, result, result.engine)
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        save_timeseries(result, tmp / "timeseries.npz")
        if record or spawn:
            from detector.recording import write_recording

            write_recording(result, tmp / "recording.rrd", scenario.name, spawn=spawn)
        if figures:
            from detector.figures import write_figures

            write_figures(result, tmp / "figures", scenario.name)
        _commit(tmp, out_dir)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return RunOutput(out_dir=out_dir, summary=summary, result=result)
