"""How well a detector did, against the ground truth the detectors never see (any number n of joints)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from detector.evaluation.arming import ArmingConfig, armed_at
from detector.evaluation.events import CollisionEvent, estimate_force, find_events
from detector.exceptions import InvalidParameterError
from detector.model.dynamics import AnalyticModel
from detector.sim.pushes import Push

__all__ = ["PushMetrics", "FalseAlarms", "DetectorMetrics", "evaluate", "push_windows", "recovery_time"]


@dataclass(frozen=True)
class PushMetrics:
    """Detection, isolation and identification of one push, for an arm of n joints.

    Attributes:
        onset_s, duration_s, force_N: the push (its force [N], world).
        point: the contact point it acted at (``ee``, ``link2`` ...).
        link: the link that point is on, 1-based (what a right isolation names).
        detected: some ``|r_j| > T_j`` within [onset, end + settle].
        delay_ms: first such sample minus the onset [ms]; None when not detected.
        joints: joints (1-based) over threshold in that window.
        peak_residual: per joint (n), the residual of largest magnitude in the window, signed [N m].
        isolated_link: isolation: the most distal joint over threshold in the window (a force on link k
            moves no joint after k, eq. 2.4), 1-based; None when not detected.
        isolation_correct: ``isolated_link == link``; None when not detected.
        force_estimate_error_N: RMS over the second half of the push of ``|F_hat - F|`` [N], with
            ``F_hat = (J_c^T)^+ r`` at the contact point of the push's own link
            (:func:`~detector.evaluation.events.estimate_force`): identification given the right link. For
            a push at the end-effector this is the paper's ``F_hat = (J^T)^+ r`` (eq. 2.4).
        force_estimate_error_isolated_N: the same with J_c of ``isolated_link``'s contact point: what a
            robot that isolates and then identifies gets; None when not detected. It equals
            ``force_estimate_error_N`` whenever the isolation is right.
        alarm_at_onset: the detector was already in alarm just before the onset, so "detected" and the
            delay of 0 say nothing about this push.
        armed: the detector was armed (:mod:`detector.evaluation.arming`) at the onset. A push before
            arming is still scored (detected, delay ...), but it fell into the start-up transient of the
            detector, so its detection says little; summaries keep it apart.
        thresholds: T_j at the onset [N m] (n): the detector's fixed thresholds, or with state-dependent
            ones (:class:`~detector.evaluation.thresholds.StateThresholds`) their value at that sample.
    """

    onset_s: float
    duration_s: float
    force_N: tuple[float, float, float]
    detected: bool
    delay_ms: float | None
    joints: tuple[int, ...]
    peak_residual: tuple[float, ...]
    force_estimate_error_N: float
    alarm_at_onset: bool
    point: str = "ee"
    link: int = 0
    isolated_link: int | None = None
    isolation_correct: bool | None = None
    force_estimate_error_isolated_N: float | None = None
    armed: bool = True
    thresholds: tuple[float, ...] = ()


@dataclass(frozen=True)
class FalseAlarms:
    """Alarm events that begin outside every push window (and after arming, or before it: see
    :class:`DetectorMetrics`).

    Attributes:
        count: how many.
        times_s: their onsets [s].
        total_time_s: time in alarm of these events outside the push windows [s] (an event that began
            inside a push window is the push's, whatever its length).
    """

    count: int
    times_s: tuple[float, ...]
    total_time_s: float


@dataclass(frozen=True)
class DetectorMetrics:
    """The metrics of one detector over one episode (the ``summary.json`` shape).

    Attributes:
        thresholds: T_j of the n joints [N m].
        contact_free_max_abs_residual: per joint, the largest |r_j| outside every push window [N m] (the
            envelope the paper's calibration scales, section 5).
        false_alarms: events that begin outside every push window once the detector is armed.
        pushes: one per push, in the order given.
        events: every collision event of the record.
        armed_at_s: time to arm, t_a - t[0] [s] (:mod:`detector.evaluation.arming`); 0 with arming off;
            None: never armed, and then no alarm of the record is a false alarm.
        unarmed_alarms: events that begin outside every push window before arming: the start-up
            transient. ``false_alarms`` plus these are the false alarms counted without arming.
        unexpected_loads: events (after arming, outside the push windows) that begin within ``settle_s``
            of a load change nobody announced: what a collision detector is for, so neither a false alarm
            nor a push's detection.
        announced_loads: events that begin in the window of an announced load change
            (:class:`~detector.sim.changes.ArmChanges`): expected, not false alarms.
    """

    thresholds: tuple[float, ...]
    contact_free_max_abs_residual: tuple[float, ...]
    false_alarms: FalseAlarms
    pushes: tuple[PushMetrics, ...]
    events: tuple[CollisionEvent, ...]
    armed_at_s: float | None = 0.0
    unarmed_alarms: FalseAlarms = FalseAlarms(0, (), 0.0)
    unexpected_loads: FalseAlarms = FalseAlarms(0, (), 0.0)
    announced_loads: FalseAlarms = FalseAlarms(0, (), 0.0)

    def to_dict(self) -> dict:
        out = asdict(self)
        out["events"] = [dict(asdict(e), isolated_link=e.isolated_link) for e in self.events]
        return out


def _span(t: np.ndarray, start_s: float, end_s: float) -> slice:
    """The samples of the sorted times ``t`` in [start_s, end_s), as a slice."""
    return slice(int(np.searchsorted(t, start_s - 1e-12)), int(np.searchsorted(t, end_s - 1e-12)))


def push_windows(t: np.ndarray, pushes: tuple[Push, ...], settle_s: float) -> np.ndarray:
    """Per sample, whether it lies in some push window [onset, end + settle_s)."""
    inside = np.zeros(len(t), dtype=bool)
    for push in pushes:
        inside[_span(t, push.onset_s, push.end_s + settle_s)] = True
    return inside


def _rms_error(model: AnalyticModel, q: np.ndarray, residual: np.ndarray, force: np.ndarray, link: int) -> float:
    """RMS over the samples of ``|F_hat - F|`` [N], F_hat identified at ``link``'s contact point."""
    f_hat = estimate_force(model, q, residual, link)
    return float(np.sqrt(np.mean(np.sum((f_hat - force) ** 2, axis=1))))


def _check_shapes(residual: np.ndarray, q_sensed: np.ndarray, t: np.ndarray, thr: np.ndarray, n: int) -> None:
    """One line naming what does not fit the n-joint model (the arrays come from a user's detector too)."""
    if residual.ndim != 2 or residual.shape[1] != n:
        raise InvalidParameterError(f"evaluate: residual must be N x {n} for the {n}-joint model, got {residual.shape}")
    if q_sensed.shape != residual.shape:
        raise InvalidParameterError(
            f"evaluate: q_sensed must have the residual's shape {residual.shape}, got {q_sensed.shape}"
        )
    if len(t) != len(residual):
        raise InvalidParameterError(f"evaluate: {len(t)} sample times for {len(residual)} residual rows")
    if thr.shape != (n,):
        raise InvalidParameterError(
            f"evaluate: thresholds must be one number or {n} (one per joint), got {thr.tolist()}"
        )


def evaluate(
    t: np.ndarray,
    residual: np.ndarray,
    thresholds: float | tuple[float, ...],
    pushes: tuple[Push, ...],
    q_sensed: np.ndarray,
    model: AnalyticModel,
    settle_s: float,
    merge_gap_s: float = 0.0,
    arming: ArmingConfig | None = None,
    load_changes: tuple[tuple[float, float, bool], ...] = (),
    threshold_series: np.ndarray | None = None,
) -> DetectorMetrics:
    """Score a residual record against the pushes that really happened (any n; pushes at any named point).

    Args:
        t: detector sample times, N [s] (sorted).
        residual: N x n [N m], in the reported convention (r -> tau_ext).
        thresholds: T_j [N m], n of them or one for every joint.
        pushes: the ground-truth pushes (each at a named contact point of ``model.arm``).
        q_sensed: N x n sensed positions at the samples [rad] (for identification).
        model: the detector's model (its kinematics for F_hat, its arm for the pushes' links).
        settle_s: margin after each push still counted as its window [s].
        merge_gap_s: alarms this close [s] are one event (:func:`detector.evaluation.events.find_events`).
        arming: when the detector's alarms start to count (:class:`~detector.evaluation.arming.ArmingConfig`);
            None (this function's default, for callers scoring a record as a whole) arms it at ``t[0]``,
            the paper's counting. Episodes pass their ``EpisodeConfig.arming``, which is on by default.
            Events beginning before t_a are ``unarmed_alarms``, not false alarms; pushes beginning before
            it are ``armed=False``. The contact-free envelope covers the whole record either way (the
            calibration scales it).
        load_changes: ``(time [s], window [s], announced)`` of each change of the arm's load; events that
            begin within ``window`` of an announced one, or ``settle_s`` of an unannounced one, are
            ``announced_loads`` or ``unexpected_loads``, not false alarms.
        threshold_series: T_j(t), N x n [N m], judged against instead of ``thresholds`` sample by sample
            (state-dependent thresholds: :class:`~detector.evaluation.thresholds.StateThresholds`); the
            arming too. ``thresholds`` stays what the metrics report as the detector's own.

    Raises:
        InvalidParameterError: arrays that do not fit the n-joint model, or a push at a point the arm
            does not have.
    """
    n = model.n
    t = np.asarray(t, dtype=float)
    residual = np.asarray(residual, dtype=float)
    residual_raw = residual  # with its NaN: a diverged detector is never quiet enough to arm
    q_sensed = np.asarray(q_sensed, dtype=float)
    thr = np.asarray(thresholds, dtype=float)
    if thr.ndim == 0 or thr.shape == (1,):
        thr = np.full(n, float(thr.reshape(-1)[0]))
    _check_shapes(residual, q_sensed, t, thr, n)
    level = thr  # what each sample is judged against
    if threshold_series is not None:
        level = np.asarray(threshold_series, dtype=float)
        if level.shape != residual.shape:
            raise InvalidParameterError(
                f"evaluate: threshold_series must have the residual's shape {residual.shape}, got {level.shape}"
            )
    links = [model.arm.point(push.point).link + 1 for push in pushes]  # an unknown point: one clear line
    magnitude = np.abs(residual)
    # A detector that diverged (on_divergence = "record") has NaN residuals from then to the end.
    if len(residual) and np.isnan(residual[-1]).any():
        magnitude = np.nan_to_num(magnitude, nan=0.0)
        residual = np.nan_to_num(residual, nan=0.0)
    over = magnitude > level
    alarm = np.any(over, axis=1)
    inside = push_windows(t, pushes, settle_s)
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    t_armed = armed_at(t, residual_raw, level, inside, arming)
    # Never armed: every sample is before arming.
    before_arming = t < t_armed - 1e-12 if t_armed is not None else np.ones(len(t), dtype=bool)

    push_metrics = []
    for push, link in zip(pushes, links, strict=True):
        window = _span(t, push.onset_s, push.end_s + settle_s)
        idx = np.flatnonzero(alarm[window])
        detected = idx.size > 0
        before = window.start - 1
        at_onset = level[min(window.start, len(t) - 1)] if level.ndim == 2 and len(t) else level
        alarm_at_onset = bool(before >= 0 and alarm[before])
        seg = residual[window]
        if seg.size:
            peak_idx = np.argmax(magnitude[window], axis=0)
            peaks = tuple(float(seg[peak_idx[j], j]) for j in range(n))
        else:
            peaks = (0.0,) * n
        joints = tuple(int(j) + 1 for j in np.flatnonzero(np.any(over[window], axis=0)))
        isolated = max(joints) if joints else None
        late = _span(t, push.onset_s + push.duration_s / 2, push.end_s)
        force = np.asarray(push.force_world)
        err, err_isolated = float("nan"), None
        if late.stop > late.start:
            err = _rms_error(model, q_sensed[late], residual[late], force, link)
            if isolated is not None:
                same = isolated == link  # the same J_c: the same number, not computed twice
                err_isolated = err if same else _rms_error(model, q_sensed[late], residual[late], force, isolated)
        push_metrics.append(
            PushMetrics(
                onset_s=push.onset_s,
                duration_s=push.duration_s,
                force_N=push.force_world,
                detected=bool(detected),
                delay_ms=float((t[window.start + idx[0]] - push.onset_s) * 1e3) if detected else None,
                joints=joints,
                peak_residual=peaks,
                force_estimate_error_N=err,
                alarm_at_onset=alarm_at_onset,
                point=push.point,
                link=link,
                isolated_link=isolated,
                isolation_correct=None if isolated is None else isolated == link,
                force_estimate_error_isolated_N=err_isolated,
                armed=t_armed is not None and push.onset_s >= t_armed - 1e-12,
                thresholds=tuple(float(v) for v in np.broadcast_to(at_onset, (n,))),
            )
        )

    events = find_events(t, residual, level, over, merge_gap_s)
    onset_idx = np.searchsorted(t, [e.onset_s for e in events])
    outside = ~inside
    # Each event that begins outside every push window is one of four kinds, by where its onset falls.
    groups: dict[str, list[CollisionEvent]] = {"false": [], "unarmed": [], "unexpected": [], "announced": []}
    for e, i in zip(events, onset_idx, strict=True):
        if inside[i]:
            continue
        if before_arming[i]:
            groups["unarmed"].append(e)
            continue
        load = next(
            (
                told
                for at, window, told in load_changes
                if at - 1e-12 <= e.onset_s < at + (window if told else settle_s) - 1e-12
            ),
            None,
        )
        groups["false" if load is None else "announced" if load else "unexpected"].append(e)

    def record(group: list[CollisionEvent]) -> FalseAlarms:
        """Count, onsets, and the time in alarm of these events outside the push windows [s]."""
        mask = np.zeros(len(t), dtype=bool)
        for e in group:
            mask[_span(t, e.onset_s, e.end_s)] = True
        return FalseAlarms(
            len(group), tuple(e.onset_s for e in group), float(np.count_nonzero(alarm & mask & outside) * dt)
        )

    envelope = np.max(magnitude, axis=0, where=outside[:, None], initial=0.0)
    return DetectorMetrics(
        thresholds=tuple(float(v) for v in thr),
        contact_free_max_abs_residual=tuple(float(v) for v in envelope),
        false_alarms=record(groups["false"]),
        pushes=tuple(push_metrics),
        events=tuple(events),
        armed_at_s=None if t_armed is None else t_armed - float(t[0]),
        unarmed_alarms=record(groups["unarmed"]),
        unexpected_loads=record(groups["unexpected"]),
        announced_loads=record(groups["announced"]),
    )


def recovery_time(
    t: np.ndarray,
    residual: np.ndarray,
    thresholds: float | tuple[float, ...],
    start_s: float,
    end_s: float,
    ratio: float = 0.5,
) -> float | None:
    """How long after ``start_s`` (a change of the arm) the residual stays under ``ratio * T`` for good.

    Looks at [start_s, end_s) (up to the next push, say): the time from ``start_s`` to the sample after the
    last one with some ``|r_j| > ratio T_j``; 0 if there is none, None if the residual is still above at
    ``end_s`` (or the detector stopped: NaN).
    """
    window = (t >= start_s - 1e-12) & (t < end_s - 1e-12)
    if not np.any(window):
        return None
    seg = residual[window]
    if np.any(np.isnan(seg)):
        return None
    high = np.flatnonzero(np.any(np.abs(seg) > ratio * np.asarray(thresholds), axis=1))
    if high.size == 0:
        return 0.0
    tw = t[window]
    if high[-1] == len(tw) - 1:
        return None
    return float(tw[high[-1] + 1] - start_s)
