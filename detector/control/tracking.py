"""What the controller must achieve for an episode to be a result: tracking and effort bounds.

A detector's numbers mean something only while the arm does what the scenario asks. An episode whose arm
loses its path when nothing pushes it, whose command sits on an effort limit (the controller no longer
linearizes the arm, eq. 4.1 fails) or whose own geometry touches (a contact no ground truth holds) is
stopped with :class:`~detector.exceptions.TrackingError`, like broken physics, unless the scenario allows
it; then the episode runs on and its summary says what happened and when.
"""

from __future__ import annotations

from dataclasses import dataclass

from detector._validate import flag, positive

__all__ = ["TrackingBounds"]


@dataclass(frozen=True)
class TrackingBounds:
    """Bounds an episode's arm must keep.

    Attributes:
        max_error_rad: the largest true tracking error ``|q_j - q_d,j|`` [rad] of any joint on a contact-free
            step (no push acting, none ended less than ``settle_s`` before). The default, 0.5 rad (29 deg),
            is more than twice the largest contact-free error of a controller whose model is wrong but
            whose arm still follows its path (docs/robots.md: the built-in model-error scenarios); a joint
            that runs away or sticks beyond it is no longer tracking. Scenarios whose changes the
            controller is never told of (a payload, friction drift) raise it in their files.
        max_saturation_s: the longest a joint's command may stay on its effort limit [s] in one stretch
            (0.5 s: half the longest push the scenarios make; a push that holds a joint on its limit longer
            pushes the arm away rather than being resisted).
        allow: run on past a failure (the summary's ``failures`` say which and when) instead of stopping.
    """

    max_error_rad: float = 0.5
    max_saturation_s: float = 0.5
    allow: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "max_error_rad", positive("TrackingBounds", "max_error_rad", self.max_error_rad))
        object.__setattr__(
            self, "max_saturation_s", positive("TrackingBounds", "max_saturation_s", self.max_saturation_s)
        )
        object.__setattr__(self, "allow", flag("TrackingBounds", "allow", self.allow))
