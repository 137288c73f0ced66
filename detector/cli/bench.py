"""The benchmark behind ``collision-testbed bench``: our step loop measured against MuJoCo itself.

Every figure is measured in the same process and run, and each is the median of several repetitions;
the first, compiling run is reported apart. What is timed:

(a) ``mujoco_only_s``: 40 000 ``mj_step`` calls from Python on the same model with a constant control;
(b) ``episode_s``: the full paper episode (40 s at 1 kHz, all three detectors, in-memory logging, metrics),
    through :func:`detector.run_episode` with the compiled engine;
(c) ``ratio``: the median over the repetitions of (b) / (a), each pair timed back to back (a, b, a, b,
    ...), so that a slow spell of a shared machine lands on both sides of a pair; ``ratio_spread`` is the
    smallest and largest pair ratio, and ``ratio_trusted`` false when they lie more than
    :data:`SPREAD_LIMIT` of the median apart;
(d) ``detector_update_us`` and ``controller_us``: the median cost of one update, replaying the sensed
    samples of that episode through each detector's compiled kernels alone (each including the kinematics
    and regressors it needs), and through the controller (kinematics + eq. 4.1), plus the desired-motion
    kernel (IK and inverse differential kinematics) as ``trajectory_us``;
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
import numba
import numpy as np

from detector.episode import _legacy_kernels as kernels
from detector.episode.run import DetectorSpec, EpisodeConfig, EpisodeResult, run_episode
from detector.model.dynamics import AnalyticModel
from detector.robot.arm import ArmParams
from detector.sim.simulator import load_model

__all__ = [
    "mujoco_only",
    "replay_costs",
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


def median_time(fn: Callable[[], object], repeats: int) -> tuple[float, list[float]]:
    """Median wall time of ``fn()`` over ``repeats`` calls [s], and all of them."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), times


def mujoco_only(steps: int = 40_000) -> float:
    """Wall time [s] of ``steps`` plain ``mj_step`` calls from Python, constant control, the paper's arm."""
    model = load_model(ArmParams())
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    data.ctrl[:] = (0.5, -1.0, 0.25)
    step = mujoco.mj_step
    start = time.perf_counter()
    for _ in range(steps):
        step(model, data)
    return time.perf_counter() - start


TRAJECTORY, CONTROLLER, MOMENTUM, PAPER, ADAPTIVE = range(5)


@numba.njit(cache=True)
def _replay(kind, q, qd, tau, rows, q0, kin, min_sv, pi, cols, x0, cfg, thr, dt):
    """Feed every sample through one component; returns a checksum, so that nothing is optimized away.

    ``rows``: the path samples (p, p_dot, p_ddot) for TRAJECTORY, else the desired (q, qd, qdd) of the
    episode (the controller's commanded acceleration is its qdd part).
    """
    off_pos, off_rot, gvec, ee_off, dh_ik, branch = kin
    n, c = q.shape[0], cols.shape[0]
    rot, org = np.zeros((3, 3, 3)), np.zeros((3, 3))
    chain, chain_prev = np.zeros((3, kernels.CHAIN_ROWS, 6)), np.zeros((3, kernels.CHAIN_ROWS, 6))
    y_p, y_b, y_pp, y_bp, y_id = (
        np.zeros((3, 33)),
        np.zeros((3, 33)),
        np.zeros((3, 33)),
        np.zeros((3, 33)),
        np.zeros((3, 33)),
    )
    jac, jac_dot, pe, work, gram = np.zeros((3, 3)), np.zeros((3, 3)), np.zeros(3), np.zeros((6, 3)), np.zeros((3, 3))
    out9, v = np.zeros(9), np.zeros((3, 3))
    p0, integral, r_hat = np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3))
    x, xs0 = x0.copy().reshape(1, c), x0.copy().reshape(1, c)
    phi, z, noise, timers = np.zeros((1, 3, c)), np.zeros((1, 3)), np.zeros((1, 6)), np.array([[-np.inf, np.nan]])
    q_prev = q0.copy()
    total = 0.0
    for i in range(n):
        if kind == TRAJECTORY:
            kernels.desired_kernel(
                dh_ik, off_pos, off_rot, ee_off, branch, min_sv, rows, i, q_prev, out9, rot, org, jac, jac_dot, pe, work
            )
            total += out9[0]
            continue
        kernels.chain_kernel(off_pos, off_rot, gvec, q[i], qd[i], rot, org, chain)
        if kind == CONTROLLER:
            kernels.rnea_kernel(chain, pi, 0, qd[i], rows[i, 6:9], v[0])
        elif kind == MOMENTUM:
            kernels.momentum_update(cfg, pi, 0, dt, chain, qd[i], tau[i], i == 0, p0, integral, v[0], v[1], v[2])
        elif kind == PAPER:
            if i > 0:
                for j in range(3):
                    v[1, j] = (qd[i, j] - qd[i - 1, j]) / dt
                kernels.id_regressor_kernel(chain_prev, qd[i - 1], v[1], y_id)
                kernels.paper_update(cfg, 0, dt, y_id, cols, tau[i - 1], x, r_hat, v[0])
            chain_prev[:, :, :] = chain
        else:
            kernels.momentum_regressor_kernel(chain, y_p)
            kernels.beta_regressor_kernel(chain, qd[i], y_b)
            if i > 0:
                kernels.adaptive_update(
                    cfg,
                    thr,
                    0,
                    dt,
                    (i + 1) * dt,
                    y_p,
                    y_pp,
                    y_bp,
                    tau[i - 1],
                    cols,
                    x,
                    xs0,
                    phi,
                    z,
                    noise,
                    timers,
                    v[0],
                    gram,
                )
            y_pp[:, :] = y_p
            y_bp[:, :] = y_b
        total += v[0, 0]
    return total


def replay_costs(result: EpisodeResult, repeats: int = 5) -> dict[str, float]:
    """Median cost [us per sample] of each component alone, replaying ``result``'s sensed samples.

    Returns ``{"trajectory", "controller", "momentum", "paper", "adaptive"}``; each detector's figure
    includes the kinematics and regressors it needs by itself (in an episode the detectors share them), so
    the momentum figure is that of the observer run alone, not its share of a paper episode. Settings and
    thresholds are those of ``result``'s first detector of each kind (the defaults where it has none).
    """
    from detector.control.trajectory import JointTrajectory, sample_path
    from detector.episode.loop import _kinematics, adaptive_row, paper_row

    model = AnalyticModel(result.config.controller_arm)
    trajectory = JointTrajectory(model, result.config.path, np.array(result.config.arm.q_home))
    off_pos, off_rot, gvec, ee_off, dh_ik = _kinematics(model)
    kin = (off_pos, off_rot, gvec, ee_off, dh_ik, np.array([float(trajectory.shoulder), float(trajectory.elbow)]))
    specs = {}
    for trace in result.detectors.values():
        specs.setdefault(trace.spec.kind, trace.spec)
    q, qd, tau = result.q_sensed, result.qd_sensed, result.tau
    path_rows = sample_path(result.config.path, result.t)
    desired = np.column_stack([result.q_des, result.qd_des, result.qdd_des])
    q0 = np.array(result.config.arm.q_home)
    pi = model.standard_parameters()[None, :]
    cols = np.array(model.base.columns, dtype=np.int64)
    x0 = model.parameters()
    dt = float(result.t[1] - result.t[0])
    adaptive = specs.get("adaptive", DetectorSpec("adaptive"))
    thr = np.array([adaptive.thresholds])
    configs = {
        TRAJECTORY: np.zeros((1, 3)),
        CONTROLLER: np.zeros((1, 3)),
        MOMENTUM: np.array([specs.get("momentum", DetectorSpec("momentum")).config.k]),
        PAPER: paper_row(specs.get("paper", DetectorSpec("paper")).config)[None, :],
        ADAPTIVE: adaptive_row(adaptive.config)[None, :],
    }
    names = {
        TRAJECTORY: "trajectory",
        CONTROLLER: "controller",
        MOMENTUM: "momentum",
        PAPER: "paper",
        ADAPTIVE: "adaptive",
    }
    out = {}
    for kind, name in names.items():
        rows = path_rows if kind == TRAJECTORY else desired
        cfg = configs[kind]

        def once(kind: int = kind, rows: np.ndarray = rows, cfg: np.ndarray = cfg) -> float:
            return _replay(kind, q, qd, tau, rows, q0, kin, trajectory.min_singular_value, pi, cols, x0, cfg, thr, dt)

        once()  # compile or load, outside the timing
        out[name] = median_time(once, repeats)[0] / len(q) * 1e6
    return out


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


def sweep_throughput(workers: int, episodes_per_worker: int = 12) -> float:
    """Steady-state episodes per minute of a sweep of paper episodes on ``workers`` local processes.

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
    )
    stamps: list[float] = []
    with tempfile.TemporaryDirectory() as tmp:
        run_sweep(config, tmp, workers=workers, on_point=lambda _: stamps.append(time.perf_counter()))
    span = stamps[-1] - stamps[0]
    return (len(stamps) - 1) / span * 60.0 if span > 0 else float("nan")


def run_bench(repeats: int = 5, workers: tuple[int, ...] | None = None, out: Callable | None = None) -> dict:
    """Every figure of the benchmark, measured in this process (see the module docstring)."""
    import os
    import tempfile
    from pathlib import Path

    from detector.episode import loop as fast_episode
    from detector.io.figures import write_figures
    from detector.io.recording import write_recording

    say = out if out is not None else (lambda *a: None)
    compiled_before = fast_episode.is_compiled()
    config = EpisodeConfig()
    start = time.perf_counter()
    result = run_episode(config, PAPER_DETECTORS, engine="compiled")
    first = time.perf_counter() - start
    say(f"first episode (loading{'' if compiled_before else ' and compiling'} the step loop): {first:.2f} s")
    paired = paired_ratio(mujoco_only, lambda: run_episode(config, PAPER_DETECTORS, engine="compiled"), repeats)
    mujoco_s, episode_s = paired["a_s"], paired["b_s"]
    say(f"(a) MuJoCo only, 40000 mj_step from Python: {mujoco_s:.3f} s")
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
    costs = replay_costs(result, repeats)
    say("(d) per update, each alone: " + ", ".join(f"{k} {v:.2f} us" for k, v in costs.items()))
    with tempfile.TemporaryDirectory() as tmp:
        rerun_s, _ = median_time(lambda: write_recording(result, Path(tmp) / "r.rrd", "bench"), repeats)
        figures_s, _ = median_time(lambda: write_figures(result, Path(tmp) / "figures"), max(1, repeats // 2))
    say(f"(e) Rerun recording of the 40 s run: {rerun_s:.3f} s; figures: {figures_s:.2f} s")
    counts = workers if workers is not None else tuple(sorted({1, os.cpu_count() or 1}))
    throughput = {}
    for n in counts:
        throughput[str(n)] = sweep_throughput(n)
        say(f"(f) sweep on {n} worker(s): {throughput[str(n)]:.0f} episodes per minute")
    return {
        "machine": machine(),
        "repeats": repeats,
        "compiled_before": compiled_before,
        "first_episode_s": first,
        "mujoco_only_s": mujoco_s,
        "episode_s": episode_s,
        "ratio": paired["ratio"],
        "ratio_spread": list(paired["spread"]),
        "ratio_trusted": paired["trusted"],
        "detector_update_us": {k: costs[k] for k in ("momentum", "paper", "adaptive")},
        "controller_us": costs["controller"],
        "trajectory_us": costs["trajectory"],
        "rerun_write_s": rerun_s,
        "figures_s": figures_s,
        "sweep_episodes_per_min": throughput,
    }
