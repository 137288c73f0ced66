"""How well a detector did, against the ground truth the detectors never see (any number n of joints).

A residual is per joint (n entries, an estimate of tau_ext [N m]) or one number (width 1, in its own unit):
:mod:`detector.evaluation.residual`. Both are detected, scored for delay, false alarms and arming, and give
their peaks and contact-free envelope; only a per-joint residual is isolated and identified (the fields are
None for one number).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import NamedTuple

import numpy as np

from detector.evaluation.arming import ArmingConfig, armed_at
from detector.evaluation.events import CollisionEvent, estimate_force, find_events
from detector.evaluation.residual import JOINT_UNIT, is_per_joint, refuse_state_thresholds
from detector.exceptions import InvalidParameterError
from detector.model.dynamics import AnalyticModel
from detector.sim.pushes import Push

__all__ = [
    "PushMetrics",
    "FalseAlarms",
    "DetectorMetrics",
    "ResidualRecord",
    "EpisodeTruth",
    "evaluate",
    "push_windows",
    "recovery_time",
]


@dataclass(frozen=True)
class PushMetrics:
    """Detection, isolation and identification of one push, for an arm of n joints and a residual of w
    entries (w = n per joint, or 1: :mod:`detector.evaluation.residual`).

    Attributes:
        onset_s, duration_s, force_N: the push (its force [N], world).
        point: the contact point it acted at (``ee``, ``link2`` ...).
        link: the link that point is on, 1-based (what a right isolation names); 0 when the detector has
            no model to place the point on.
        detected: some ``|r_j| > T_j`` within [onset, end + settle].
        delay_ms: first such sample minus the onset [ms]; None when not detected.
        joints: the entries (1-based) over threshold in that window: joints for a per-joint residual,
            ``(1,)`` for one number that crossed.
        peak_residual: per entry (w), the residual of largest magnitude in the window, signed [the
            residual's unit; N m per joint].
        isolated_link: isolation: the most distal joint over threshold in the window (a force on link k
            moves no joint after k, eq. 2.4), 1-based; None when not detected, or the residual is one number.
        isolation_correct: ``isolated_link == link``; None when ``isolated_link`` is None or ``link`` unknown.
        force_estimate_error_N: RMS over the second half of the push of ``|F_hat - F|`` [N], with
            ``F_hat = (J_c^T)^+ r`` at the contact point of the push's own link
            (:func:`~detector.evaluation.events.estimate_force`): identification given the right link. For
            a push at the end-effector this is the paper's ``F_hat = (J^T)^+ r`` (eq. 2.4). NaN for a push
            too short to have a second half; None for a residual of one number or a detector without a model.
        force_estimate_error_isolated_N: the same with J_c of ``isolated_link``'s contact point: what a
            robot that isolates and then identifies gets; None when not isolated (or no model). It equals
            ``force_estimate_error_N`` whenever the isolation is right.
        alarm_at_onset: the detector was already in alarm just before the onset, so "detected" and the
            delay of 0 say nothing about this push.
        armed: the detector was armed (:mod:`detector.evaluation.arming`) at the onset. A push before
            arming is still scored (detected, delay ...), but it fell into the start-up transient of the
            detector, so its detection says little; summaries keep it apart.
        thresholds: T_j at the onset (w): the detector's fixed thresholds, or with state-dependent ones
            (:class:`~detector.evaluation.thresholds.StateThresholds`) their value at that sample.
    """

    onset_s: float
    duration_s: float
    force_N: tuple[float, float, float]
    detected: bool
    delay_ms: float | None
    joints: tuple[int, ...]
    peak_residual: tuple[float, ...]
    force_estimate_error_N: float | None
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
        thresholds: T_j of the w entries of the residual (n joints [N m], or 1 number [``unit``]).
        contact_free_max_abs_residual: per entry (w), the largest |r_j| outside every push window (the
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
        unit: the residual's unit (``"N m"`` per joint).
        per_joint: whether the residual has one entry per joint (False: one number, never isolated nor
            identified).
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
    unit: str = JOINT_UNIT
    per_joint: bool = True

    def to_dict(self) -> dict:
        out = asdict(self)
        events = []
        for e in self.events:
            entry = dict(asdict(e), isolated_link=e.isolated_link)
            del entry["per_joint"]  # the detector's own ``per_joint`` says it once
            events.append(entry)
        out["events"] = events
        return out


@dataclass(frozen=True)
class ResidualRecord:
    """What one detector gave, as :func:`evaluate` scores it.

    Attributes:
        t: detector sample times, M [s] (sorted).
        residual: M x w: w = n, per joint [N m] in the reported convention (r -> tau_ext), or w = 1, one
            number [``unit``] (:mod:`detector.evaluation.residual`).
        thresholds: T_j [``unit``], w of them or one for every entry.
        q_sensed: M x n sensed positions at the samples [rad] (for identification).
        model: the detector's model (its kinematics for F_hat, its arm for the pushes' links); None: a
            detector without one (no push's link, no identification).
        name: the detector's name, in errors.
        unit: the residual's unit (``"N m"`` per joint).
        threshold_series: T_j(t), M x n [N m], judged against instead of ``thresholds`` sample by sample
            (state-dependent thresholds: :class:`~detector.evaluation.thresholds.StateThresholds`, per joint
            only); the arming too. ``thresholds`` stays what the metrics report as the detector's own.
    """

    t: np.ndarray
    residual: np.ndarray
    thresholds: float | tuple[float, ...]
    q_sensed: np.ndarray
    model: AnalyticModel | None
    name: str = "detector"
    unit: str = JOINT_UNIT
    threshold_series: np.ndarray | None = None


@dataclass(frozen=True)
class EpisodeTruth:
    """What really happened in the episode, and how it counts the alarms.

    Attributes:
        pushes: the ground-truth pushes (each at a named contact point of the model's arm).
        settle_s: margin after each push still counted as its window [s].
        merge_gap_s: alarms this close [s] are one event (:func:`detector.evaluation.events.find_events`).
        arming: when the detector's alarms start to count (:class:`~detector.evaluation.arming.ArmingConfig`);
            None (the default, for callers scoring a record as a whole) arms it at ``t[0]``, the paper's
            counting. Episodes pass their ``EpisodeConfig.arming`` (:meth:`of`), which is on by default.
            Events beginning before t_a are ``unarmed_alarms``, not false alarms; pushes beginning before
            it are ``armed=False``. The contact-free envelope covers the whole record either way (the
            calibration scales it).
        load_changes: ``(time [s], window [s], announced)`` of each change of the arm's load; events that
            begin within ``window`` of an announced one, or ``settle_s`` of an unannounced one, are
            ``announced_loads`` or ``unexpected_loads``, not false alarms.
    """

    pushes: tuple[Push, ...]
    settle_s: float
    merge_gap_s: float = 0.0
    arming: ArmingConfig | None = None
    load_changes: tuple[tuple[float, float, bool], ...] = ()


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


class _Series(NamedTuple):
    """A record made ready to score: validated arrays and the per-sample judgements."""

    t: np.ndarray  # M [s]
    residual: np.ndarray  # M x w, NaN of a diverged detector as 0
    magnitude: np.ndarray  # |residual|
    q: np.ndarray  # M x n [rad]
    thr: np.ndarray  # w fixed thresholds
    level: np.ndarray  # what each sample is judged against: w, or M x w
    over: np.ndarray  # M x w, |r_j| > level
    alarm: np.ndarray  # M, some entry over
    inside: np.ndarray  # M, in a push window
    t_armed: float | None  # [s]
    per_joint: bool


def _thresholds(rec: ResidualRecord, width: int, per_joint: bool) -> np.ndarray:
    """The w fixed thresholds from one number or w of them, or one clear line."""
    thr = np.asarray(rec.thresholds, dtype=float)
    if thr.ndim == 0 or thr.shape == (1,):
        return np.full(width, float(thr.reshape(-1)[0]))
    if thr.shape != (width,):
        what = f"one number or {width} (one per joint)" if per_joint else "one number (its residual is one number)"
        raise InvalidParameterError(f"evaluate: detector {rec.name!r}: thresholds must be {what}, got {thr.tolist()}")
    return thr


def _series(rec: ResidualRecord, truth: EpisodeTruth) -> _Series:
    """Check the record's shapes (they come from a user's detector too) and judge every sample."""
    t = np.asarray(rec.t, dtype=float)
    residual = np.asarray(rec.residual, dtype=float)
    q = np.asarray(rec.q_sensed, dtype=float)
    if residual.ndim != 2 or q.ndim != 2:
        raise InvalidParameterError(
            f"evaluate: detector {rec.name!r}: residual and q_sensed must be M x w and M x n, "
            f"got {residual.shape} and {q.shape}"
        )
    n = rec.model.n if rec.model is not None else q.shape[1]
    if q.shape[1] != n:
        raise InvalidParameterError(f"evaluate: q_sensed must be M x {n} for the {n}-joint model, got {q.shape}")
    per_joint = is_per_joint(rec.name, residual.shape[1], n, rec.unit)
    if len(q) != len(residual):
        raise InvalidParameterError(f"evaluate: q_sensed has {len(q)} rows for {len(residual)} residual rows")
    if len(t) != len(residual):
        raise InvalidParameterError(f"evaluate: {len(t)} sample times for {len(residual)} residual rows")
    thr = _thresholds(rec, residual.shape[1], per_joint)
    level = thr
    if rec.threshold_series is not None:
        refuse_state_thresholds(rec.name, residual.shape[1], n, rec.unit)
        level = np.asarray(rec.threshold_series, dtype=float)
        if level.shape != residual.shape:
            raise InvalidParameterError(
                f"evaluate: threshold_series must have the residual's shape {residual.shape}, got {level.shape}"
            )
    raw = residual  # with its NaN: a diverged detector is never quiet enough to arm
    # A detector that diverged (on_divergence = "record") has NaN residuals from then to the end.
    if len(residual) and np.isnan(residual[-1]).any():
        residual = np.nan_to_num(residual, nan=0.0)
    magnitude = np.abs(residual)
    over = magnitude > level
    inside = push_windows(t, truth.pushes, truth.settle_s)
    t_armed = armed_at(t, raw, level, inside, truth.arming)
    return _Series(t, residual, magnitude, q, thr, level, over, np.any(over, axis=1), inside, t_armed, per_joint)


def _identification(
    s: _Series, rec: ResidualRecord, push: Push, link: int, isolated: int | None
) -> tuple[float | None, float | None]:
    """RMS ``|F_hat - F|`` [N] over the push's second half at its own link and at the isolated one (None
    where there is nothing to identify with: one number, no model, no isolation; NaN: no second half)."""
    if not s.per_joint or rec.model is None:
        return None, None
    late = _span(s.t, push.onset_s + push.duration_s / 2, push.end_s)
    if late.stop <= late.start:
        return float("nan"), None
    force = np.asarray(push.force_world)
    err = _rms_error(rec.model, s.q[late], s.residual[late], force, link)
    if isolated is None:
        return err, None
    same = isolated == link  # the same J_c: the same number, not computed twice
    return err, err if same else _rms_error(rec.model, s.q[late], s.residual[late], force, isolated)


def _push_metrics(s: _Series, rec: ResidualRecord, push: Push, settle_s: float) -> PushMetrics:
    """Detection, delay, peaks, isolation and identification of one push."""
    t, width = s.t, s.residual.shape[1]
    link = rec.model.arm.point(push.point).link + 1 if rec.model is not None else 0  # unknown point: one line
    window = _span(t, push.onset_s, push.end_s + settle_s)
    idx = np.flatnonzero(s.alarm[window])
    detected = idx.size > 0
    before = window.start - 1
    at_onset = s.level[min(window.start, len(t) - 1)] if s.level.ndim == 2 and len(t) else s.level
    seg = s.residual[window]
    if seg.size:
        peak_idx = np.argmax(s.magnitude[window], axis=0)
        peaks = tuple(float(seg[peak_idx[j], j]) for j in range(width))
    else:
        peaks = (0.0,) * width
    joints = tuple(int(j) + 1 for j in np.flatnonzero(np.any(s.over[window], axis=0)))
    isolated = max(joints) if joints and s.per_joint else None
    err, err_isolated = _identification(s, rec, push, link, isolated)
    return PushMetrics(
        onset_s=push.onset_s,
        duration_s=push.duration_s,
        force_N=push.force_world,
        detected=bool(detected),
        delay_ms=float((t[window.start + idx[0]] - push.onset_s) * 1e3) if detected else None,
        joints=joints,
        peak_residual=peaks,
        force_estimate_error_N=err,
        alarm_at_onset=bool(before >= 0 and s.alarm[before]),
        point=push.point,
        link=link,
        isolated_link=isolated,
        isolation_correct=None if isolated is None or link == 0 else isolated == link,
        force_estimate_error_isolated_N=err_isolated,
        armed=s.t_armed is not None and push.onset_s >= s.t_armed - 1e-12,
        thresholds=tuple(float(v) for v in np.broadcast_to(at_onset, (width,))),
    )


def _event_groups(s: _Series, events: list[CollisionEvent], truth: EpisodeTruth) -> dict[str, list[CollisionEvent]]:
    """Each event that begins outside every push window is one of four kinds, by where its onset falls:
    ``unarmed`` (before arming), ``announced`` or ``unexpected`` (at a load change), else ``false``."""
    t = s.t
    # Never armed: every sample is before arming.
    before_arming = t < s.t_armed - 1e-12 if s.t_armed is not None else np.ones(len(t), dtype=bool)
    onset_idx = np.searchsorted(t, [e.onset_s for e in events])
    groups: dict[str, list[CollisionEvent]] = {"false": [], "unarmed": [], "unexpected": [], "announced": []}
    for e, i in zip(events, onset_idx, strict=True):
        if s.inside[i]:
            continue
        if before_arming[i]:
            groups["unarmed"].append(e)
            continue
        load = next(
            (
                told
                for at, window, told in truth.load_changes
                if at - 1e-12 <= e.onset_s < at + (window if told else truth.settle_s) - 1e-12
            ),
            None,
        )
        groups["false" if load is None else "announced" if load else "unexpected"].append(e)
    return groups


def _alarm_record(s: _Series, group: list[CollisionEvent]) -> FalseAlarms:
    """Count, onsets, and the time in alarm of these events outside the push windows [s]."""
    t = s.t
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    mask = np.zeros(len(t), dtype=bool)
    for e in group:
        mask[_span(t, e.onset_s, e.end_s)] = True
    return FalseAlarms(
        len(group), tuple(e.onset_s for e in group), float(np.count_nonzero(s.alarm & mask & ~s.inside) * dt)
    )


def evaluate(record: ResidualRecord, truth: EpisodeTruth) -> DetectorMetrics:
    """Score a residual record against the pushes that really happened (any n; pushes at any named point;
    a residual per joint or one number, :mod:`detector.evaluation.residual`).

    An alarm is a sample with some ``|r_j| > T_j`` (``T_j(t)`` with a ``threshold_series``); a run of
    alarms is an event (:func:`~detector.evaluation.events.find_events`); a push is detected by an alarm in
    [onset, end + settle_s); an event beginning outside every push window is a false alarm once the
    detector is armed (:class:`EpisodeTruth`).

    Raises:
        InvalidParameterError: arrays that do not fit the n-joint model, a residual neither n nor 1 wide,
            state-dependent thresholds for one number, or a push at a point the arm does not have.
    """
    s = _series(record, truth)
    pushes = tuple(_push_metrics(s, record, push, truth.settle_s) for push in truth.pushes)
    events = find_events(s.t, s.residual, s.level, s.over, truth.merge_gap_s, per_joint=s.per_joint)
    groups = _event_groups(s, events, truth)
    envelope = np.max(s.magnitude, axis=0, where=~s.inside[:, None], initial=0.0)
    return DetectorMetrics(
        thresholds=tuple(float(v) for v in s.thr),
        contact_free_max_abs_residual=tuple(float(v) for v in envelope),
        false_alarms=_alarm_record(s, groups["false"]),
        pushes=pushes,
        events=tuple(events),
        armed_at_s=None if s.t_armed is None else s.t_armed - float(s.t[0]),
        unarmed_alarms=_alarm_record(s, groups["unarmed"]),
        unexpected_loads=_alarm_record(s, groups["unexpected"]),
        announced_loads=_alarm_record(s, groups["announced"]),
        unit=record.unit,
        per_joint=s.per_joint,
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
