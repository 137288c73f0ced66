"""External pushes at a named point of a link, the end-effector by default (paper section 4.3)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from detector._validate import finite, non_negative, positive, vector
from detector.exceptions import InvalidParameterError

__all__ = ["Push", "PAPER_PUSHES", "PAPER_CODE_PUSHES", "force_rows"]


@dataclass(frozen=True)
class Push:
    """A constant force at a contact point over ``[onset_s, onset_s + duration_s)``.

    Attributes:
        onset_s: start time [s].
        duration_s: how long it acts [s], > 0.
        force_world: F_ext [N], world coordinates.
        point: the contact point it acts at, by name (:attr:`detector.robot.SerialArm.points`): ``ee``
            (the end-effector, the paper's), or ``link1`` ... ``linkN`` (a point on that link's surface).
    """

    onset_s: float
    duration_s: float
    force_world: tuple[float, float, float]
    point: str = "ee"

    def __post_init__(self) -> None:
        object.__setattr__(self, "onset_s", non_negative("Push", "onset_s", self.onset_s))
        object.__setattr__(self, "duration_s", positive("Push", "duration_s", self.duration_s))
        object.__setattr__(self, "force_world", vector("Push", "force_world", self.force_world))
        if not isinstance(self.point, str) or not self.point:
            raise InvalidParameterError(f"Push.point must be the name of a contact point, got {self.point!r}")

    @property
    def end_s(self) -> float:
        return self.onset_s + self.duration_s

    @property
    def magnitude_n(self) -> float:
        return float(np.linalg.norm(self.force_world))

    def window_steps(self, dt_s: float) -> tuple[int, int]:
        """The half-open range of physics steps [k0, k1) during which the push acts."""
        finite("Push", "dt_s", dt_s)
        return round(self.onset_s / dt_s), round(self.end_s / dt_s)


PAPER_PUSHES: tuple[Push, ...] = (
    Push(4.0, 1.0, (-25.0, 5.0, 0.0)),
    Push(33.0, 0.35, (0.0, -15.0, 5.0)),
)
"""Section 4.3: [-25, 5, 0] N at 4 s for 1 s, and [0, -15, 5] N at 33 s for 0.35 s."""

PAPER_CODE_PUSHES: tuple[Push, ...] = (
    Push(4.0, 1.0, (-35.0, 5.0, 0.0)),
    Push(33.0, 0.35, (0.0, -20.0, 5.0)),
)
"""The pushes of the paper's published code, stronger than its text says."""


def force_rows(pushes: tuple[Push, ...], k0: int, k1: int, dt_s: float) -> np.ndarray:
    """The summed push force of each physics step in [k0, k1) [N], world, one row per step."""
    rows = np.zeros((k1 - k0, 3))
    for push in pushes:
        a, b = push.window_steps(dt_s)
        lo, hi = max(a, k0), min(b, k1)
        if lo < hi:
            rows[lo - k0 : hi - k0] += push.force_world
    return rows
