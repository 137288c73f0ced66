"""What each stage of one physics step costs: the step loop's own compiled code, replayed stage by stage.

Each stage runs alone over the sensed samples of an episode, through the very functions the step loop
calls (no copy of them): the sensing of :mod:`detector.episode.loop` on the episode's own MuJoCo views,
the desired motion (sampled per chunk, vectorized, in Python), the kinematics pass
(:func:`detector.model.kernels.chain`), the controller's eq. 4.1 without its kinematics pass, and each
compiled detector's step on a kinematics pass already computed, through the generated per-kind loop of
the step loop (:func:`detector.episode.loop.replay`). A stage's cost is the median over repetitions of
its replay time per sample [us]; the controller's and the detectors' are what they cost beyond the
kinematics replay, timed in pairs with it, since the loop computes that pass once per step for all of
them. The replays are compiled as the loop is, without numba's reference counts, so that a stage costs
here what it costs in the loop. A cost below the machine's noise can come out near zero or, rarely,
below it.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import numpy as np

from detector.control.controller import computed_torque, control_law, control_work
from detector.detectors import KINDS, CompiledDetector
from detector.episode import detect, loop
from detector.episode.loop import Geometry
from detector.episode.plan import Plan
from detector.episode.result import EpisodeResult
from detector.episode.run import loop_records
from detector.episode.spec import DetectorSpec, build_detector
from detector.model import kernels

__all__ = ["median_time", "stage_costs"]


@kernels.jit
def _sensing(mj, cfg, st, noise, m):
    n = st.q_s.shape[0]
    for k in range(m):
        loop.sense_state(mj, cfg, st, noise, k % noise.shape[0], n, k)
        loop.sense_torque(mj, cfg, st, noise, k % noise.shape[0], n, k)


@kernels.jit
def _kinematics(kin, q, qd, rot, org, ch):
    for k in range(q.shape[0]):
        kernels.chain(kin, q[k], qd[k], rot, org, ch)


@kernels.jit
def _controller(law, work, q, qd, desired, tau):
    for k in range(q.shape[0]):
        computed_torque(law, work, q[k], qd[k], desired, k, tau)


@kernels.counted  # it takes typed lists, which need the counts; replay itself is compiled without them
def _detectors(dets, q, qd, tau):
    loop.replay(dets, q, qd, tau)


def _desired_motion(plan: Plan) -> None:
    """The desired motion of every step, sampled chunk by chunk as the episode samples it."""
    plan.trajectory.reset()
    for k0 in range(0, plan.n_steps, loop.CHUNK_STEPS):
        plan.trajectory.sample(np.arange(k0, min(k0 + loop.CHUNK_STEPS, plan.n_steps)) * plan.dt)


def median_time(fn: Callable[[], object], repeats: int) -> tuple[float, list[float]]:
    """Median wall time of ``fn()`` over ``repeats`` calls [s], and all of them."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), times


def _per_sample(fn: Callable[[], object], m: int, repeats: int) -> float:
    """Median time of ``fn`` [us per sample] over ``repeats`` calls, after one untimed call (loading)."""
    fn()
    return median_time(fn, repeats)[0] / m * 1e6


def _nothing() -> None:
    pass


def _beyond(
    fn: Callable[[], object], base: Callable[[], object], m: int, repeats: int, setup: Callable[[], object] = _nothing
) -> float:
    """What ``fn`` costs beyond ``base`` [us per sample]: the median over ``repeats`` pairs, each timed back
    to back, so that a slow spell of the machine lands on both sides of a pair; ``setup`` runs untimed
    before each pair (and before the untimed first call)."""
    setup()
    fn(), base()
    differences = []
    for _ in range(repeats):
        setup()
        differences.append(median_time(fn, 1)[0] - median_time(base, 1)[0])
    return statistics.median(differences) / m * 1e6


def _detector_cost(plan: Plan, spec: DetectorSpec, samples: tuple, kinematics: Callable, repeats: int) -> float | None:
    """One compiled detector's step per sample [us], on a kinematics pass it does not pay for; None if its
    parameters diverged on these samples (it stopped, and what it costs then is no figure).

    Each repetition replays a freshly built detector over the episode's samples, so that every one does
    the work the episode's detector did (an adaptive one continued from where the last replay left its
    parameters would adapt, or not, at other samples)."""
    q, qd, tau = samples
    m = q.shape[0]
    index = plan.specs.index(spec)
    det = plan.detectors[index]
    current: dict = {}

    def setup() -> None:
        out = detect.output(det.width, m, 0, plan.thresholds[index])
        lists = {name: detect.empty_list(name) for name, k in KINDS.items() if k.compiled}
        fresh = build_detector(spec, det.dt_s, plan.config.changes.announcements())
        detect.append(lists[spec.kind], fresh.slot(out, m + 1, False))
        geometries = detect.empty_geometries()
        a = fresh.arrays
        detect.append(geometries, Geometry(a.kinematics, a.rot, a.org, a.chain))
        current["dets"], current["out"] = detect.loop_detectors(geometries, lists), out

    def run() -> None:
        _detectors(current["dets"], q, qd, tau)

    cost = _beyond(run, kinematics, m, repeats, setup)
    return cost if current["out"].stopped[0] < 0 else None


def stage_costs(result: EpisodeResult, specs: tuple[DetectorSpec, ...], repeats: int = 5) -> dict[str, float | None]:
    """The cost of each stage of a step [us per sample] on ``result``'s episode and its sensed samples:
    ``sensing``, ``desired_motion``, ``kinematics``, ``controller`` and one entry per compiled detector
    (None for one that diverged on them)."""
    plan = Plan(result.config, specs)
    q, qd = (np.ascontiguousarray(a) for a in (result.q_sensed, result.qd_sensed))
    tau = np.ascontiguousarray(result.tau[:: plan.decimation][: q.shape[0]])
    m = q.shape[0]
    mj, cfg, st = loop_records(plan)
    noise = plan.sensors.noise(loop.CHUNK_STEPS)
    costs: dict[str, float | None] = {"sensing": _per_sample(lambda: _sensing(mj, cfg, st, noise, m), m, repeats)}
    costs["desired_motion"] = _per_sample(lambda: _desired_motion(plan), plan.n_steps, repeats)
    law, work = control_law(plan.controller_model, result.config.gains), control_work(plan.n)
    kin = law.kin

    def kinematics() -> None:
        _kinematics(kin, q, qd, work.rot, work.org, work.chain)

    costs["kinematics"] = _per_sample(kinematics, m, repeats)
    desired = np.ascontiguousarray(np.column_stack([result.q_des, result.qd_des, result.qdd_des])[:: plan.decimation])

    def control() -> None:
        _controller(law, work, q, qd, desired, np.zeros(plan.n))

    costs["controller"] = _beyond(control, kinematics, m, repeats)
    for spec, det in zip(plan.specs, plan.detectors, strict=True):
        if isinstance(det, CompiledDetector):
            costs[spec.name] = _detector_cost(plan, spec, (q, qd, tau), kinematics, repeats)
    return costs
