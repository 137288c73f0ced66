"""The benchmark behind ``collision-testbed bench``: our step loop measured against MuJoCo itself.

Every figure is measured in the same process and run, and each is the median of several repetitions;
the first, compiling run is reported apart. For the robot given (``--robot``, the paper's arm by
default), what is timed:

(a) ``mujoco_only_s``: as many ``mj_step`` calls from Python as the episode has steps (40 000 at 1 kHz),
    on the same robot's simulated model (a file's with its collision geometry), holding the gravity torque
    of its home pose as a constant control;
(b) ``episode_s``: the robot's ``paper-collision`` episode (40 s, all three detectors, in-memory logging,
    metrics), through :func:`detector.run_episode`;
(c) ``ratio``: the median over the repetitions of (b) / (a), each pair timed back to back (a, b, a, b,
    ...), so that a slow spell of a shared machine lands on both sides of a pair; ``ratio_spread`` is the
    smallest and largest pair ratio, and ``ratio_trusted`` false when they lie more than
    :data:`SPREAD_LIMIT` of the median apart;
(d) ``stage_us``: what each stage of a step costs [us per step], each replayed alone through the step
    loop's own code on that episode's sensed samples (:mod:`detector.cli.bench_stages`): ``sensing``,
    ``desired_motion`` (inverse kinematics and inverse differential kinematics, or the excitation;
    also ``trajectory_us``), ``kinematics`` (the pass computed once per step), ``controller`` (eq. 4.1
    without that pass; also ``controller_us``) and each compiled detector's update on that pass (also
    ``detector_update_us``);
(e) ``rerun_write_s`` and ``figures_s``: writing the Rerun recording and the figures of that episode;
(f) ``sweep_episodes_per_min``: steady-state episodes per minute of a sweep on 1 and on all local
    workers (keyed by worker count).

The first episode of the run (which loads the compiled step loop from numba's cache, or compiles it on
the first run after installation) is timed apart as ``first_episode_s``.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import mujoco
import numpy as np

from detector.cli.bench_stages import median_time, stage_costs
from detector.episode.run import DetectorSpec, run_episode
from detector.model.dynamics import AnalyticModel, as_serial_arm
from detector.sim.simulator import load_model

__all__ = [
    "mujoco_only",
    "median_time",
    "paired_ratio",
    "SPREAD_LIMIT",
    "PAPER_DETECTORS",
    "machine",
    "sweep_throughput",
    "run_bench",
]

PAPER_DETECTORS = (DetectorSpec("momentum"), DetectorSpec("paper"), DetectorSpec("adaptive"))
"""The three detectors at their defaults, as in the paper episode of the benchmark."""


SPREAD_LIMIT = 0.25
"""Pair ratios spread wider than this fraction of their median say that the machine was busy."""


def paired_ratio(a: Callable[[], object], b: Callable[[], object], repeats: int) -> dict:
    """Time ``a`` and ``b`` back to back ``repeats`` times: their medians [s], the median of the per-pair
    ratios b / a, its spread (smallest, largest) and whether that spread is narrow enough to trust."""
    pairs = []
    for _ in range(repeats):
        pairs.append((median_time(a, 1)[0], median_time(b, 1)[0]))
    ratios = [tb / ta for ta, tb in pairs]
    ratio = statistics.median(ratios)
    spread = (min(ratios), max(ratios))
    return {
        "a_s": statistics.median(ta for ta, _ in pairs),
        "b_s": statistics.median(tb for _, tb in pairs),
        "ratio": ratio,
        "spread": spread,
        "trusted": (spread[1] - spread[0]) <= SPREAD_LIMIT * ratio,
    }


def mujoco_only(arm=None, steps: int | None = None) -> float:
    """Wall time [s] of ``steps`` plain ``mj_step`` calls from Python on ``arm``'s simulated model (default
    the paper's arm; default steps: 40 s of its physics step), at rest at its home pose with the gravity
    torque there as a constant control."""
    model = load_model(arm)
    data = mujoco.MjData(model)
    q_home = np.array(as_serial_arm(arm).q_home)
    data.qpos[:] = q_home
    data.ctrl[:] = AnalyticModel(arm).gravity(q_home)
    steps = round(40.0 / model.opt.timestep) if steps is None else steps
    step = mujoco.mj_step
    start = time.perf_counter()
    for _ in range(steps):
        step(model, data)
    return time.perf_counter() - start


def machine() -> dict[str, str | int]:
    """What the figures were measured on."""
    import platform

    model = platform.processor() or "unknown"
    try:
        for line in open("/proc/cpuinfo"):  # noqa: SIM115 - read a few lines of a virtual file
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import os

    return {
        "cpu": model,
        "cores": os.cpu_count() or 1,
        "python": platform.python_version(),
        "system": platform.system(),
    }


def sweep_throughput(workers: int, episodes_per_worker: int = 12, robot: str = "arm3r") -> float:
    """Steady-state episodes per minute of a sweep of ``robot``'s paper episodes on ``workers`` processes.

    Timed from the first finished episode to the last, so that starting the worker processes (and loading
    the compiled loop in each) is not counted: that is paid once per sweep, not per episode.
    """
    import tempfile

    from detector.sweep.run import SweepConfig, run_sweep

    n = workers * episodes_per_worker
    config = SweepConfig(
        magnitudes=(25.0,),
        onsets=tuple(float(v) for v in np.linspace(2.0, 36.0, n)),
        durations=(1.0,),
        directions=SweepConfig().directions[:1],
        robot=robot,
    )
    stamps: list[float] = []
    with tempfile.TemporaryDirectory() as tmp:
        run_sweep(config, tmp, workers=workers, on_point=lambda _: stamps.append(time.perf_counter()))
    span = stamps[-1] - stamps[0]
    return (len(stamps) - 1) / span * 60.0 if span > 0 else float("nan")


def run_bench(
    repeats: int = 5, workers: tuple[int, ...] | None = None, out: Callable | None = None, robot: str = "arm3r"
) -> dict:
    """Every figure of the benchmark for ``robot``, measured in this process (see the module docstring)."""
    import os
    import tempfile
    from pathlib import Path

    from detector.episode import loop
    from detector.io.figures import write_figures
    from detector.io.recording import write_recording
    from detector.io.scenario import builtin_scenarios

    say = out if out is not None else (lambda *a: None)
    scenario = builtin_scenarios(robot)["paper-collision"]
    config, specs = scenario.episode, scenario.detectors
    arm = config.arm
    n = as_serial_arm(arm).n
    misses = sum(loop.run_chunk.stats.cache_misses.values())
    start = time.perf_counter()
    result = run_episode(config, specs)
    first = time.perf_counter() - start
    # Whether this robot's step loop was in the cache: the cache may hold only another robot's types.
    compiled_before = sum(loop.run_chunk.stats.cache_misses.values()) == misses
    say(f"robot {robot} ({n} joints)")
    say(f"first episode (loading{'' if compiled_before else ' and compiling'} the step loop): {first:.2f} s")
    mujoco_only(arm, 4000)  # warm up what the first timing would otherwise carry (model, caches)
    paired = paired_ratio(lambda: mujoco_only(arm), lambda: run_episode(config, specs), repeats)
    mujoco_s, episode_s = paired["a_s"], paired["b_s"]
    steps = result.t.size * config.log_every
    say(f"(a) MuJoCo only, {steps} mj_step from Python: {mujoco_s:.3f} s")
    say(f"(b) full paper episode, three detectors: {episode_s:.3f} s")
    low, high = paired["spread"]
    say(
        f"(c) ratio: {paired['ratio']:.2f} (median of {repeats} pairs (a, b) timed back to back; "
        f"spread {low:.2f} to {high:.2f})"
        + (
            ""
            if paired["trusted"]
            else f"; the spread is wider than {SPREAD_LIMIT:.0%} of the median: the "
            "machine was busy, do not trust this ratio"
        )
    )
    costs = stage_costs(result, specs, repeats)
    shown = (f"{k} {v:.2f}" if v is not None else f"{k} - (its parameters diverged)" for k, v in costs.items())
    say("(d) per step, each stage alone [us]: " + ", ".join(shown))
    with tempfile.TemporaryDirectory() as tmp:
        rerun_s, _ = median_time(lambda: write_recording(result, Path(tmp) / "r.rrd", "bench"), repeats)
        figures_s, _ = median_time(lambda: write_figures(result, Path(tmp) / "figures"), max(1, repeats // 2))
    say(f"(e) Rerun recording of the 40 s run: {rerun_s:.3f} s; figures: {figures_s:.2f} s")
    counts = workers if workers is not None else tuple(sorted({1, os.cpu_count() or 1}))
    throughput = {}
    for w in counts:
        throughput[str(w)] = sweep_throughput(w, robot=robot)
        say(f"(f) sweep on {w} worker(s): {throughput[str(w)]:.0f} episodes per minute")
    return {
        "machine": machine(),
        "robot": robot,
        "joints": n,
        "repeats": repeats,
        "compiled_before": compiled_before,
        "first_episode_s": first,
        "mujoco_only_s": mujoco_s,
        "episode_s": episode_s,
        "ratio": paired["ratio"],
        "ratio_spread": list(paired["spread"]),
        "ratio_trusted": paired["trusted"],
        "stage_us": costs,
        "detector_update_us": {s.name: costs[s.name] for s in specs if s.name in costs},
        "controller_us": costs["controller"],
        "kinematics_us": costs["kinematics"],
        "sensing_us": costs["sensing"],
        "trajectory_us": costs["desired_motion"],
        "rerun_write_s": rerun_s,
        "figures_s": figures_s,
        "sweep_episodes_per_min": throughput,
    }
