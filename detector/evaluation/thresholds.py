"""Static collision thresholds and the paper's calibration formula (section 5)."""

from __future__ import annotations

import numpy as np

from detector._validate import fail, non_negative, positive, show, vector

__all__ = [
    "PAPER_THRESHOLD",
    "PAPER_THRESHOLDS",
    "THRESHOLD_FLOOR",
    "calibrate_thresholds",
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


def calibrate_thresholds(
    max_abs_residual: np.ndarray, margin: float = 0.1, floor: float = THRESHOLD_FLOOR
) -> tuple[float, ...]:
    """The paper's ``T_i = max(2 m_r,i + eps, floor)`` with ``eps = margin * 2 m_r,i`` (section 5: 10%).

    Args:
        max_abs_residual: m_r, the largest |r_i| of each of the n joints in a contact-free run [N m]
            (n numbers: one threshold per joint comes back).
        margin: the safety margin as a fraction of ``2 m_r``.
        floor: the smallest threshold returned [N m] (:data:`THRESHOLD_FLOOR`; not in the paper).

    Raises:
        InvalidParameterError: a negative or non-finite m_r, a negative margin or a floor that is not > 0.
    """
    margin = non_negative("calibrate_thresholds", "margin", margin)
    floor = positive("calibrate_thresholds", "floor", floor)
    values = list(np.ravel(max_abs_residual))
    if not values:
        raise fail("calibrate_thresholds", "max_abs_residual", "must have one entry per joint, got none")
    m_r = np.asarray(vector("calibrate_thresholds", "max_abs_residual", values, n=len(values)))
    if np.any(m_r < 0.0):
        raise fail("calibrate_thresholds", "max_abs_residual", f"must be >= 0, got {show(m_r)}")
    return tuple(max(float(v), floor) for v in 2.0 * m_r * (1.0 + margin))  # type: ignore[return-value]
