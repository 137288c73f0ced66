"""What a residual's width means: one entry per joint, or one number.

A detector's residual is M x w. Either w = n, one entry per joint of the n-joint arm, an estimate of the
external joint torques (``r -> tau_ext`` [N m]): a joint over its threshold says which joints feel the
contact, the most distal one isolates the link (eq. 2.4), and ``F_hat = (J_c^T)^+ r`` identifies the force.
Or w = 1, one number (the power of the external force in the energy-based residual [W], ``|tau_ext|``
[N m] ...): it detects, and cannot say which link or which force, so isolation and identification are
None for it. A 1-joint arm's residual of width 1 is per joint when its unit is the joint's, ``"N m"``.
Every reader of a residual (the metrics, the thresholds, the figures, the recording, the summary) asks
:func:`is_per_joint`, the one rule.
"""

from __future__ import annotations

from detector.exceptions import InvalidParameterError

__all__ = ["JOINT_UNIT", "is_per_joint", "residual_unit", "refuse_state_thresholds"]

JOINT_UNIT = "N m"
"""The unit of a per-joint residual (an estimate of tau_ext)."""


def residual_unit(trace: object) -> str:
    """The unit of a detector trace's residual: its ``unit`` attribute, ``"N m"`` for a trace without one."""
    return str(getattr(trace, "unit", JOINT_UNIT))


def is_per_joint(detector: str, width: int, n: int, unit: str = JOINT_UNIT) -> bool:
    """Whether a residual of ``width`` entries of an n-joint arm is per joint (True) or one number (False).

    Raises:
        InvalidParameterError: a width that is neither n nor 1, in one line naming the detector.
    """
    if width == n and (n != 1 or unit == JOINT_UNIT):
        return True
    if width == 1:
        return False
    raise InvalidParameterError(
        f"detector {detector!r}: its residual has {width} entries; it must have {n} (one per joint of the "
        f"{n}-joint arm) or 1 (one number)"
    )


def refuse_state_thresholds(detector: str, width: int, n: int, unit: str = JOINT_UNIT) -> None:
    """State-dependent thresholds (:class:`~detector.evaluation.thresholds.StateThresholds`) follow each
    joint's noise and velocity: refused, in one line naming the detector, for a residual of one number.

    Raises:
        InvalidParameterError: the residual is not per joint (:func:`is_per_joint`), or of a wrong width.
    """
    if not is_per_joint(detector, width, n, unit):
        raise InvalidParameterError(
            f"detector {detector!r}: state_thresholds are per joint, and its residual is one number "
            f"[{unit}]; give it fixed thresholds"
        )
