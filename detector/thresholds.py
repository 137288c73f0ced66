"""Static collision thresholds and the paper's calibration formula (section 5)."""

from __future__ import annotations

import numpy as np

from detector._validate import fail, non_negative, show, vector
from detector.exceptions import InvalidParameterError

__all__ = ["PAPER_THRESHOLDS", "calibrate_thresholds", "validate_thresholds"]

PAPER_THRESHOLDS: tuple[float, float, float] = (2.0, 2.0, 2.0)
"""Section 5: the upper and lower thresholds, +-2 on every joint [N m]."""


def validate_thresholds(owner: str, value: object) -> tuple[float, float, float]:
    """Per-joint thresholds from one number or three, each > 0 [N m]."""
    thresholds = vector(owner, "thresholds", value, broadcast=True)
    for i, v in enumerate(thresholds):
        if v <= 0.0:
            raise fail(owner, f"thresholds[{i}]", f"must be > 0, got {show(v)}")
    return thresholds  # type: ignore[return-value]


def calibrate_thresholds(max_abs_residual: np.ndarray, margin: float = 0.1) -> tuple[float, float, float]:
    """The paper's ``T_i = 2 m_r,i + eps`` with ``eps = margin * 2 m_r,i`` (section 5: 10%).

    Args:
        max_abs_residual: m_r, the largest |r_i| of each joint in a contact-free run [N m].
        margin: the safety margin as a fraction of ``2 m_r``.

    Raises:
        InvalidParameterError: a negative or non-finite m_r, or an m_r of 0 (a threshold of 0 would flag
            every sample).
    """
    margin = non_negative("calibrate_thresholds", "margin", margin)
    m_r = np.asarray(vector("calibrate_thresholds", "max_abs_residual", list(np.ravel(max_abs_residual))))
    if np.any(m_r <= 0.0):
        raise InvalidParameterError(f"calibrate_thresholds: max_abs_residual must be > 0, got {m_r.tolist()}")
    return tuple(float(v) for v in 2.0 * m_r * (1.0 + margin))  # type: ignore[return-value]
