"""When a detector is *armed*: from when on its alarms count (the evaluation's view, not the detector's).

A detector started with a wrong model (every link parameter +30 %, say) alarms until it has adapted; those
alarms say nothing about how it does once it runs, and a push during them cannot be told from them. The
evaluation therefore scores alarms and pushes only from the moment t_a the detector is armed:

    t_a is the end of the first window of ``window_s`` seconds, beginning at or after the record's start
    and holding no sample of any push window ([onset, end + settle), :func:`push_windows`), over which
    every joint's residual, averaged over the last ``smoothing_s``, stayed inside ``fraction`` of its
    threshold, ``|mean(r_j)| < fraction * T_j``.

A detector that never gets there is never armed (t_a = None): none of its alarms is then a false alarm,
and the console summary says ``never`` for it so that this is seen rather than taken for a quiet detector.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from detector._validate import fail, finite, non_negative

__all__ = ["ArmingConfig", "ARMED_FROM_START", "armed_at"]

# Half a sample, for comparing sample times with window lengths computed from them.
_EPS_S = 1e-9


@dataclass(frozen=True)
class ArmingConfig:
    """How long, and how far inside its thresholds, a residual must stay before its alarms count.

    The default (0.5 s at half the thresholds) is on: a start-up transient of a wrong model is not a false
    alarm of the running detector. ``ArmingConfig(window_s=0.0)`` (or ``arming=None`` in
    :func:`~detector.evaluation.metrics.evaluate`) arms every detector at the first sample, which is the
    paper's counting (every alarm outside a push window is false). Why these defaults, and what they do on
    the built-in scenarios: ``docs/detectors.md``, "Arming".

    Attributes:
        window_s: length [s] of the quiet window that arms; 0 = armed from the first sample. Default 0.5 s,
            25 time constants 1/K of a residual of gain K = 50 1/s (the momentum observer's and the
            adaptive residual's), so that a residual inside the band that long is settled, not passing
            through it.
        fraction: the band, a fraction of each entry's threshold T_j, ``|r_j| < fraction * T_j``
            (dimensionless, in (0, 1]). Default 0.5: a residual parked just under T_j would alarm on the
            next small disturbance, so "inside the thresholds" is not yet "settled". (The adaptive
            residual's gate, eta = 0.8, is a different band: where adaptation stops, not where alarms start
            to count.)
        smoothing_s: the residual is averaged over this trailing window [s] before the test (0: the raw
            samples), since settling is about the residual's slow part (a model still wrong), not its
            sensor noise. Default 20 ms, one time constant 1/K at K = 50 1/s: over k samples the mean divides
            white noise by sqrt(k) (4.5 at 1 kHz) and delays the arming by about half the window.
    """

    window_s: float = 0.5
    fraction: float = 0.5
    smoothing_s: float = 0.02

    def __post_init__(self) -> None:
        object.__setattr__(self, "window_s", non_negative("ArmingConfig", "window_s", self.window_s))
        object.__setattr__(self, "smoothing_s", non_negative("ArmingConfig", "smoothing_s", self.smoothing_s))
        fraction = finite("ArmingConfig", "fraction", self.fraction)
        if not 0.0 < fraction <= 1.0:
            raise fail("ArmingConfig", "fraction", f"must be in (0, 1], got {fraction:g}")
        object.__setattr__(self, "fraction", fraction)

    @property
    def enabled(self) -> bool:
        """Whether arming waits for anything (window_s > 0); else every detector is armed from the start."""
        return self.window_s > 0.0


ARMED_FROM_START = ArmingConfig(window_s=0.0)


def _trailing_mean(residual: np.ndarray, t: np.ndarray, window_s: float) -> np.ndarray:
    """Each sample's mean over the trailing ``window_s`` (its own and the earlier samples; NaN where the
    record is shorter than the window, or a NaN is in it)."""
    k = int(np.rint(window_s / (t[1] - t[0]))) if len(t) > 1 and window_s > 0.0 else 1
    if k <= 1:
        return residual
    sums = np.cumsum(np.vstack([np.zeros((1, residual.shape[1])), residual]), axis=0)
    out = np.full_like(residual, np.nan)
    out[k - 1 :] = (sums[k:] - sums[:-k]) / k
    return out


def armed_at(
    t: np.ndarray,
    residual: np.ndarray,
    thresholds: np.ndarray,
    in_push_window: np.ndarray,
    arming: ArmingConfig | None,
) -> float | None:
    """The time t_a [s, on the clock of ``t``] a residual record is armed from; None if it never is.

    Args:
        t: N sorted sample times [s].
        residual: N x n residuals [N m] (NaN, a diverged detector: never inside the band).
        thresholds: the n thresholds T_j [N m], or N x n of them (state-dependent thresholds).
        in_push_window: N booleans, the samples inside some push window (:func:`push_windows`).
        arming: the window and band; None or ``window_s = 0``: ``t[0]`` (armed from the start).

    The window is sampled: it begins at a quiet sample t_s (every trailing mean ``|mean r_j| < fraction T_j``,
    not in a push window)
    and t_a = t_s + window_s is reached when every sample of [t_s, t_s + window_s] is quiet. The record
    ending first: never armed.
    """
    t = np.asarray(t, dtype=float)
    if len(t) == 0:
        return None
    if arming is None or not arming.enabled:
        return float(t[0])
    level = _trailing_mean(np.asarray(residual, dtype=float), t, arming.smoothing_s)
    with np.errstate(invalid="ignore"):  # NaN compares False: a diverged residual is never quiet
        quiet = np.all(np.abs(level) < arming.fraction * np.asarray(thresholds, dtype=float), axis=1)
    quiet &= ~np.asarray(in_push_window, dtype=bool)
    # For every sample, the first sample of the quiet run it belongs to (the sample after the last loud one).
    idx = np.arange(len(t))
    last_loud = np.maximum.accumulate(np.where(quiet, -1, idx))
    run_start = t[np.minimum(last_loud + 1, len(t) - 1)]
    long_enough = np.flatnonzero(quiet & (t - run_start >= arming.window_s - _EPS_S))
    if long_enough.size == 0:
        return None
    first = long_enough[0]
    return float(run_start[first] + arming.window_s)
