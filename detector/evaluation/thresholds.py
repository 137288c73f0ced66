"""Static collision thresholds and the paper's calibration formula (section 5)."""

from __future__ import annotations

import numpy as np

from detector._validate import fail, non_negative, positive, show, vector

__all__ = [
    "PAPER_THRESHOLD",
    "PAPER_THRESHOLDS",
    "THRESHOLD_FLOOR",
    "NOISE_SIGMAS",
    "calibrate_thresholds",
    "residual_noise",
    "paper_thresholds",
    "validate_thresholds",
]

PAPER_THRESHOLD = 2.0
"""Section 5: the upper and lower thresholds, +-2 N m on every joint [N m]."""

PAPER_THRESHOLDS: tuple[float, ...] = (PAPER_THRESHOLD,) * 3
"""The paper's thresholds of its 3R arm [N m] (:func:`paper_thresholds` for an arm of n joints)."""

THRESHOLD_FLOOR = 0.1
"""The smallest threshold a calibration gives [N m] (not in the paper).

The paper's formula scales the largest contact-free residual m_r. Where a residual is near zero (an exact
model without sensor noise gives m_r of 1e-15 N m, round-off) the formula gives a threshold that the next
run crosses on round-off alone, or on anything the one calibration run did not contain. 0.1 N m, 5 % of
the paper's +-2 N m, is of the order of a joint torque sensor's resolution: below it a real robot's
residual cannot tell a contact from its sensor. ``calibrate --floor`` changes it.
"""


def paper_thresholds(n: int) -> tuple[float, ...]:
    """The paper's +-2 N m on each of n joints [N m] (section 5)."""
    return (PAPER_THRESHOLD,) * n


def validate_thresholds(owner: str, value: object, n: int = 3) -> tuple[float, ...]:
    """Per-joint thresholds T_j [N m] of an n-joint arm from one number (the same on every joint) or n,
    each > 0.

    Raises:
        InvalidParameterError: not one number nor n of them, or one that is not > 0, naming it.
    """
    thresholds = vector(owner, "thresholds", value, n=n, broadcast=True)
    for i, v in enumerate(thresholds):
        if v <= 0.0:
            raise fail(owner, f"thresholds[{i}]", f"must be > 0, got {show(v)}")
    return thresholds  # type: ignore[return-value]


NOISE_SIGMAS = 6.0
"""A calibrated threshold is at least this many standard deviations of the residual's own noise (not in
the paper). For Gaussian noise one sample exceeds 6 sigma with probability 2e-9, so an hour at 1 kHz on 7
joints expects 0.05 crossings: a threshold below that is crossed by the sensor alone, whatever the
calibration run happened to contain. ``calibrate --noise-sigmas`` changes it (0: no noise floor)."""


def residual_noise(residual: np.ndarray) -> np.ndarray:
    """Each joint's residual noise, ``sigma_j = sqrt(mean((r_k - r_k-1)^2) / 2)`` [N m] over a record
    (N x n): white noise of std sigma gives first differences of variance 2 sigma^2, while the motion's own
    change per sample is negligible at 1 kHz (the adaptive residual's on-line estimate, as a batch);
    NaN samples (a diverged detector) are left out."""
    r = np.asarray(residual, dtype=float)
    if r.ndim != 2 or len(r) < 2:
        return np.zeros(r.shape[-1] if r.ndim == 2 else 0)
    step = np.diff(r, axis=0)
    return np.sqrt(np.nanmean(step * step, axis=0) / 2.0)


def calibrate_thresholds(
    max_abs_residual: np.ndarray,
    margin: float = 0.1,
    floor: float = THRESHOLD_FLOOR,
    noise_std: np.ndarray | None = None,
    noise_sigmas: float = NOISE_SIGMAS,
) -> tuple[float, ...]:
    """The paper's ``T_i = 2 m_r,i + eps`` with ``eps = margin * 2 m_r,i`` (section 5: 10%), at least
    ``floor`` and ``noise_sigmas`` standard deviations of the residual's noise.

    Args:
        max_abs_residual: m_r, the largest |r_i| of each of the n joints in a contact-free run [N m]
            (n numbers: one threshold per joint comes back).
        margin: the safety margin as a fraction of ``2 m_r``.
        floor: the smallest threshold returned [N m] (:data:`THRESHOLD_FLOOR`; not in the paper).
        noise_std: sigma_j of the same run (:func:`residual_noise`) [N m]; None: no noise floor.
        noise_sigmas: the noise floor in sigmas (:data:`NOISE_SIGMAS`; 0: none).

    Raises:
        InvalidParameterError: a negative or non-finite m_r or sigma, a negative margin or noise_sigmas, or
            a floor that is not > 0.
    """
    margin = non_negative("calibrate_thresholds", "margin", margin)
    floor = positive("calibrate_thresholds", "floor", floor)
    noise_sigmas = non_negative("calibrate_thresholds", "noise_sigmas", noise_sigmas)
    values = list(np.ravel(max_abs_residual))
    if not values:
        raise fail("calibrate_thresholds", "max_abs_residual", "must have one entry per joint, got none")
    m_r = np.asarray(vector("calibrate_thresholds", "max_abs_residual", values, n=len(values)))
    if np.any(m_r < 0.0):
        raise fail("calibrate_thresholds", "max_abs_residual", f"must be >= 0, got {show(m_r)}")
    noise = np.zeros_like(m_r)
    if noise_std is not None:
        noise = np.asarray(vector("calibrate_thresholds", "noise_std", list(np.ravel(noise_std)), n=len(m_r)))
        if np.any(noise < 0.0):
            raise fail("calibrate_thresholds", "noise_std", f"must be >= 0, got {show(noise)}")
    paper = 2.0 * m_r * (1.0 + margin)
    return tuple(max(float(v), floor, noise_sigmas * float(s)) for v, s in zip(paper, noise, strict=True))
