"""External pushes at a named point of a link, the end-effector by default (paper section 4.3)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from detector._validate import finite, non_negative, positive, vector
from detector.exceptions import InvalidParameterError
from detector.robot.arm import ArmParams
from detector.robot.description import SerialArm

__all__ = [
    "Push",
    "PAPER_PUSHES",
    "PAPER_CODE_PUSHES",
    "force_rows",
    "default_pushes",
    "PUSH_TORQUE_FACTOR",
    "PUSH_FORCE_CAP_N",
    "PUSH_EFFORT_FRACTION",
]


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


PUSH_TORQUE_FACTOR = 2.5
"""The least torque a default push gives its own link's joint, in thresholds of that joint (5 N m at the
default 2 N m): so that isolation by thresholds can name the pushed link (a push its link's joint does not
feel above the threshold is isolated to an earlier link, whatever the detector)."""

PUSH_FORCE_CAP_N = 100.0
"""The largest force [N] a default push is raised to: what gives 5 N m at the shortest lever a link's
contact point has (:data:`~detector.robot.tree.LINK_RADIUS_M`, 5 cm off its joint's axis). A firm push of a
hand, four times the paper's 25.5 N; a lever shorter than 5 cm (a point of a DH arm near its axis) gets no
more than this."""

PUSH_EFFORT_FRACTION = 0.5
"""A default push gives no joint more than this fraction of its effort limit (``|J_c^T F|_j <= 0.5 E_j`` at
its onset's desired pose): the controller has the other half to hold the arm against gravity and motion,
and resists the push without sitting on a limit."""


def default_pushes(
    arm: ArmParams | SerialArm, thresholds: Sequence[float], poses: np.ndarray | None = None
) -> tuple[Push, ...]:
    """The paper's two pushes for another arm: the first at its end-effector, the second on its middle link.

    Onsets and durations are the paper's (section 4.3: at 4 s for 1 s, at 33 s for 0.35 s), so that results
    compare across arms. The paper's directions were chosen for its arm; here each push points where, at
    the pose ``poses[i]`` of its onset, it turns the joint of its own link the most (along that joint's
    column of the contact Jacobian, ``z_L x (p - o_L)``), with the paper's magnitude (25.5 N, 15.8 N) or
    more, up to :data:`PUSH_FORCE_CAP_N`, where the lever arm ``|z_L x (p - o_L)|`` is too short for that
    force to give the joint :data:`PUSH_TORQUE_FACTOR` times its threshold; and never more than gives a
    joint :data:`PUSH_EFFORT_FRACTION` of its effort limit. Where the end-effector lies on the last joint's
    axis (a flange or tool centre point), no force there turns that joint, and the first push acts at the
    last link's contact point instead (off its axis: :meth:`SerialArm.last_link_point`, where
    identification assumes it too).

    Args:
        arm: the true arm.
        thresholds: each joint's detection threshold [N m] (n).
        poses: the desired joint positions at the two onsets [rad] (2 x n); None: the home pose.
    """
    from detector.model.dynamics import AnalyticModel  # a model of the true arm, only for the directions

    model = AnalyticModel(arm)
    description = model.arm
    n = description.n
    effort = np.array(description.effort_limits)
    if poses is None:
        poses = np.tile(description.q_home, (len(PAPER_PUSHES), 1))
    points = [description.last_link_point(), f"link{-(-n // 2)}" if n > 1 else description.last_link_point()]
    pushes = []
    for paper, point, q0 in zip(PAPER_PUSHES, points, poses, strict=True):
        link = description.point(point).link
        jacobian = model.point_jacobian(q0, point)
        column = jacobian[:, link]
        lever = float(np.linalg.norm(column))
        direction = column / lever if lever > 1e-9 else np.array([1.0, 0.0, 0.0])
        wanted = PUSH_TORQUE_FACTOR * thresholds[link]
        magnitude = _push_magnitude(paper.magnitude_n, jacobian, direction, link, wanted, effort)
        force = tuple(float(v) for v in np.round(direction * magnitude, 6))
        pushes.append(replace(paper, force_world=force, point=point))
    return tuple(pushes)


def _effort_bound(jacobian: np.ndarray, direction: np.ndarray, effort: np.ndarray) -> float:
    """The largest force [N] along ``direction`` that gives no joint more than
    :data:`PUSH_EFFORT_FRACTION` of its effort limit."""
    per_newton = np.abs(jacobian.T @ direction)  # |J_c^T F|_j of 1 N along the direction [N m]
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = np.where(per_newton > 1e-12, PUSH_EFFORT_FRACTION * effort / per_newton, np.inf)
    return float(bound.min())


def _push_magnitude(
    paper_n: float, jacobian: np.ndarray, direction: np.ndarray, link: int, wanted_nm: float, effort: np.ndarray
) -> float:
    """The paper's magnitude [N], raised (up to :data:`PUSH_FORCE_CAP_N`) until the own joint feels
    ``wanted_nm``, and lowered to the effort bound."""
    lever = abs(float(jacobian[:, link] @ direction))
    magnitude = paper_n
    if lever > 1e-9:
        magnitude = min(max(paper_n, wanted_nm / lever), max(paper_n, PUSH_FORCE_CAP_N))
    return min(magnitude, _effort_bound(jacobian, direction, effort))
