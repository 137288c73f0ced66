r"""The scoreboard: how a detector does under unknown dynamics, in the numbers its targets are stated in.

For one episode and one detector (:func:`score`), from its metrics and the ground truth:

- **time to arm** (:mod:`detector.evaluation.arming`; None: never armed, and then it has no false alarm
  to count, which the scoreboard must show next to its zero);
- **false alarms per hour** after arming (events that begin outside every push window, over the time it
  was armed; :class:`~detector.evaluation.metrics.FalseAlarms`), and apart from them the **unexpected loads**
  (alarms at a load change nobody announced: what a collision detector is for);
- **missed pushes**: of the pushes strong enough to be owed a detection, those not detected within
  :data:`DELAY_TOLERANCE` times the first-order theory's delay plus one detector step, or that began
  before the detector was armed or while it was in alarm (its detection then says nothing). A push is owed
  one when its true ``|tau_ext,j|`` at the onset exceeds :data:`OWED_RATIO` times ``T_j`` on some joint
  (with state-dependent thresholds, T_j at the onset, as for the theory delay);
- **delay / theory**: the largest ratio of a detected push's delay to its theory delay (:func:`theory_delay_s`);
- **identification error**: the largest ``|F_hat - F|`` (RMS over the second half of the push) with the
  isolated link's contact Jacobian, over the detected pushes.

A detector whose residual is one number (:mod:`detector.evaluation.residual`) has no ``tau_ext,j`` to hold
to the theory: it is owed no push, and its cell has false alarms, unexpected loads and time to arm only.

The theory (eqs. 3.6-3.7): after a step ``tau_ext`` a residual with gain K follows
``r_j(t) = tau_ext,j (1 - e^{-k_j t})``, so it crosses ``T_j`` at

.. math::

    t_j = -\ln(1 - T_j / |\tau_{ext,j}|) / k_j \qquad (|\tau_{ext,j}| > T_j)

and the theory delay is the smallest ``t_j``, on the first joint to cross.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # the episode imports the evaluation: only the annotation needs it
    from detector.episode.run import DetectorTrace, EpisodeResult

__all__ = ["DELAY_TOLERANCE", "OWED_RATIO", "Score", "score", "theory_delay_s"]

OWED_RATIO = 2.0
"""A push is owed a detection when its true ``|tau_ext,j|`` exceeds this many times ``T_j`` on some joint:
then the theory's delay is at most ``ln 2 / k_j`` (0.7 / k), short against a push."""

DELAY_TOLERANCE = 1.2
"""An owed push counts as caught when detected within this many times the theory delay, plus one step."""


def theory_delay_s(tau_ext: np.ndarray, thresholds: np.ndarray, k: np.ndarray) -> float | None:
    """The first-order theory's detection delay [s]: the smallest ``-ln(1 - T_j/|tau_j|)/k_j`` over the
    joints whose ``|tau_ext,j|`` [N m] exceeds ``T_j`` [N m] (``k_j`` [1/s]); None when none does."""
    times = [
        -math.log(1.0 - t / abs(tau)) / kj
        for tau, t, kj in zip(np.asarray(tau_ext), np.asarray(thresholds), np.asarray(k), strict=True)
        if abs(tau) > t
    ]
    return min(times) if times else None


@dataclass(frozen=True)
class Score:
    """One detector over one episode (the scoreboard's cell).

    Attributes:
        detector: its name.
        hours: the simulated time it was armed for [h] (0: never armed).
        armed_at_s: time to arm [s] (None: never armed).
        false_alarms: false alarms after arming (outside every push window).
        false_alarms_per_hour: ``false_alarms / hours`` [1/h], per hour armed (NaN: never armed).
        unexpected_loads: alarms at an unannounced load change (not false alarms).
        owed: pushes owed a detection (:data:`OWED_RATIO`); 0 for a residual of one number.
        missed: owed pushes not caught within :data:`DELAY_TOLERANCE` x theory + one step.
        worst_delay_ratio: the largest delay / theory delay over the detected pushes (None: none).
        worst_identification_N: the largest identification error over the detected pushes [N] (None: none).
        diverged_at_s: when its adaptation diverged [s] (None: it did not).
    """

    detector: str
    hours: float
    armed_at_s: float | None
    false_alarms: int
    false_alarms_per_hour: float
    unexpected_loads: int
    owed: int
    missed: int
    worst_delay_ratio: float | None
    worst_identification_N: float | None
    diverged_at_s: float | None


def _pushes(result: EpisodeResult, trace: DetectorTrace, step_s: float) -> tuple[int, int, list[float], list[float]]:
    """Of one detector's pushes: how many are owed a detection, how many of those were missed, and the
    delay / theory ratios and identification errors [N] of the fairly detected ones.

    A residual of one number (:mod:`detector.evaluation.residual`) estimates no ``tau_ext,j``, so the
    first-order theory owes it nothing: it is scored on its false alarms and arming only (0 owed, 0 missed,
    no ratio, no identification)."""
    m = trace.metrics
    if not getattr(m, "per_joint", True):
        return 0, 0, [], []
    t = result.t  # the log's clock (tau_ext is on it)
    thr = np.asarray(m.thresholds)
    k = np.broadcast_to(np.asarray(trace.spec.config.k, dtype=float), thr.shape)
    owed = missed = 0
    ratios, errors = [], []
    for push in m.pushes:
        tau = result.tau_ext[int(np.searchsorted(t, push.onset_s))]
        at = np.asarray(push.thresholds) if push.thresholds else thr  # T_j at the onset
        theory = theory_delay_s(tau, at, k)
        # Else the detection says nothing of this push: not armed, already in alarm, or an alarm on the
        # onset sample itself (the push's torque reaches the sensors a step later: a noise hit).
        fair = push.armed and not push.alarm_at_onset and (push.delay_ms is None or push.delay_ms > 1e-9)
        if push.detected and fair:
            if theory:
                ratios.append(float(push.delay_ms / 1e3 / theory))
            if push.force_estimate_error_isolated_N is not None:
                errors.append(float(push.force_estimate_error_isolated_N))
        if np.max(np.abs(tau) / at) <= OWED_RATIO:
            continue
        owed += 1
        caught = (
            push.detected
            and fair
            and theory is not None
            and push.delay_ms / 1e3 <= DELAY_TOLERANCE * theory + step_s + 1e-9
        )
        missed += not caught
    return owed, missed, ratios, errors


def score(result: EpisodeResult) -> list[Score]:
    """A :class:`Score` per detector of the episode ``result``: one cell of the scoreboard per detector, for a
    sweep's point as for the scoreboard's own runs."""
    scores = []
    for name, trace in result.detectors.items():
        m = trace.metrics
        td = trace.t  # the detector's clock: its step, and the time it was armed for
        step_s = float(td[1] - td[0]) if len(td) > 1 else 0.0
        end_s = float(td[-1]) + step_s if len(td) else 0.0
        armed_from = None if m.armed_at_s is None else float(td[0]) + m.armed_at_s
        hours = max(end_s - armed_from, 0.0) / 3600.0 if armed_from is not None else 0.0
        owed, missed, ratios, errors = _pushes(result, trace, step_s)
        count = m.false_alarms.count
        scores.append(
            Score(
                detector=name,
                hours=hours,
                armed_at_s=m.armed_at_s,
                false_alarms=count,
                false_alarms_per_hour=count / hours if hours > 0 else math.nan,
                unexpected_loads=m.unexpected_loads.count,
                owed=owed,
                missed=missed,
                worst_delay_ratio=max(ratios) if ratios else None,
                worst_identification_N=max(errors) if errors else None,
                diverged_at_s=trace.diverged_at_s,
            )
        )
    return scores
