"""The desired motion of an episode, whatever its kind: one interface and the factory that builds it.

Two kinds, both giving joint rows ``[q_d, qd_d, qdd_d]`` for an arm of any n:

- a task-space path of the end-effector through inverse kinematics,
  :class:`detector.control.trajectory.JointTrajectory` (the paper's ellipse, section 4.2);
- a joint-space excitation, :class:`detector.control.excitation.ExcitationTrajectory` (a finite Fourier
  series per joint, the usual choice for identification).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from detector.control.excitation import ExcitationTrajectory, FourierExcitation
from detector.control.trajectory import JointTrajectory
from detector.exceptions import InvalidParameterError
from detector.model.dynamics import AnalyticModel

__all__ = ["DesiredMotion", "desired_motion"]


class DesiredMotion(Protocol):
    """What the episode asks of a desired motion: joint rows ``[q_d, qd_d, qdd_d]`` chunk by chunk.

    Built from the controller's model and the initial configuration q0 (:func:`desired_motion`).
    """

    n: int

    def rows(self, times: np.ndarray) -> np.ndarray:
        """``(len(times), 3n)`` rows ``[q_d, qd_d, qdd_d]`` [rad, rad/s, rad/s^2]; calls in time order."""
        ...

    def reset(self) -> None:
        """Start again from q0 (before a new episode)."""
        ...

    def check(self, duration_s: float, dt_s: float = 0.01) -> None:
        """Walk the motion over [0, duration_s] every dt_s; raise TrajectoryError at the first bad sample."""
        ...

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`rows` and :meth:`ee_rows` of the same times at once (computing what they share once)."""
        ...

    def ee_rows(self, times: np.ndarray) -> np.ndarray:
        """``(len(times), 3)`` desired end-effector positions [m], world (for the logs)."""
        ...

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_d, qd_d, qdd_d) at one time, continuing from the previous call."""
        ...


def desired_motion(model: AnalyticModel, motion: object, q0: np.ndarray) -> DesiredMotion:
    """The desired motion of an episode: a task-space path through IK, or a joint-space excitation.

    Args:
        model: the controller's model.
        motion: a :class:`CartesianPath` (:class:`EllipsePath`, :class:`HoldPath`, any callable path) or a
            :class:`detector.control.excitation.FourierExcitation`.
        q0: the initial configuration [rad].
    """
    if isinstance(motion, FourierExcitation):
        return ExcitationTrajectory(model, motion, q0)
    if not callable(motion):
        raise InvalidParameterError(
            f"a desired motion must be a path (p(t) -> (p, p_dot, p_ddot)) or a FourierExcitation, "
            f"got {type(motion).__name__}"
        )
    return JointTrajectory(model, motion, q0)  # type: ignore[arg-type]
