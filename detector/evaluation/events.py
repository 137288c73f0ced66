"""Collision events from a residual time series: detection, isolation and identification, for n joints."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from detector.exceptions import InvalidParameterError
from detector.model.dynamics import AnalyticModel
from detector.robot.description import SerialArm

__all__ = ["CollisionEvent", "find_events", "estimate_force", "link_contact_point", "RANK_RTOL"]

RANK_RTOL = 1e-9
"""Singular values of J_c below this fraction of its largest are taken as zero in (J_c^T)^+ (not in the paper).

A contact on link k moves only joints 1..k, and on a proximal link J_c (3 x n) has rank 1 or 2: the force
along the directions the link cannot move in leaves no trace in the residual and cannot be identified.
Round-off puts those singular values at the order of machine epsilon (2.2e-16) times the largest, far
below 1e-9; a physical near-singularity of a distal contact stays above it except within about 1e-9 rad
of the singular configuration itself (a singular value vanishes linearly in the distance to it).
"""


@dataclass(frozen=True)
class CollisionEvent:
    """One contiguous run of samples with some ``|r_j| > T_j``.

    Attributes:
        onset_s: first sample over threshold [s].
        end_s: first sample back under every threshold [s] (or the end of the record).
        joints: the entries (1-based) that crossed their threshold during the event: joints for a
            per-joint residual, ``(1,)`` for one number (:mod:`detector.evaluation.residual`).
        peak_residual: per entry (w of them), the residual of largest magnitude during the event, signed
            [the residual's unit; N m per joint].
        per_joint: whether the residual has one entry per joint.
        isolated_link: isolation: the most distal joint that crossed, the last link that can be in contact
            (a force on link k gives ``tau_ext = J_c^T F`` with zeros after joint k, eq. 2.4), 1-based;
            None for a residual of one number, which cannot say.
    """

    onset_s: float
    end_s: float
    joints: tuple[int, ...]
    peak_residual: tuple[float, ...]
    per_joint: bool = True

    @property
    def isolated_link(self) -> int | None:
        return max(self.joints) if self.per_joint else None


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open index ranges [i0, i1) where ``mask`` is true."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist(), strict=True))


def find_events(
    t: np.ndarray,
    residual: np.ndarray,
    thresholds: np.ndarray,
    over: np.ndarray | None = None,
    merge_gap_s: float = 0.0,
    per_joint: bool = True,
) -> list[CollisionEvent]:
    """All collision events of a record (t: N [s], residual: N x w, thresholds: w or one, or N x w, in the
    residual's unit; w = n joints [N m], or 1 number with ``per_joint=False``).

    Runs of samples over threshold separated by less than ``merge_gap_s`` are one event: a residual that
    hovers at its threshold with noise on top crosses it many times within milliseconds, and a user counts
    that as one incident. ``over``, if given, is ``|residual| > thresholds`` already computed.
    """
    if over is None:
        over = np.abs(residual) > np.asarray(thresholds)
    runs: list[tuple[int, int]] = []
    for i0, i1 in _runs(np.any(over, axis=1)):
        if runs and t[i0] - t[runs[-1][1] - 1] <= merge_gap_s:
            runs[-1] = (runs[-1][0], i1)
        else:
            runs.append((i0, i1))
    events = []
    for i0, i1 in runs:
        seg = residual[i0:i1]
        peak_idx = np.argmax(np.abs(seg), axis=0)
        events.append(
            CollisionEvent(
                onset_s=float(t[i0]),
                end_s=float(t[i1]) if i1 < len(t) else float(t[-1]),
                joints=tuple(int(j) + 1 for j in np.flatnonzero(np.any(over[i0:i1], axis=0))),
                peak_residual=tuple(float(seg[peak_idx[j], j]) for j in range(seg.shape[1])),
                per_joint=per_joint,
            )
        )
    return events


def link_contact_point(arm: SerialArm, link: int) -> str:
    """The name of the contact point identification assumes on ``link`` (1-based).

    The last link's is :meth:`~detector.robot.description.SerialArm.last_link_point` (the end-effector, the
    paper's contact, unless it lies on the last joint's axis: then ``linkN``, where the default pushes act);
    link k's is ``linkK`` (for an
    :class:`~detector.robot.ArmParams` arm, a point on the cylinder's surface at mid-length), else the
    first point the description puts on that link.

    Raises:
        InvalidParameterError: ``link`` is not one of 1..n, or the arm names no point on it.
    """
    if isinstance(link, bool) or not isinstance(link, int | np.integer) or not 1 <= link <= arm.n:
        raise InvalidParameterError(
            f"link must be a link of the {arm.n}-joint arm {arm.name!r} (1 to {arm.n}), got {link!r}"
        )
    link = int(link)
    names = [p.name for p in arm.points]
    if link == arm.n:
        return arm.last_link_point()
    if f"link{link}" in names and arm.point(f"link{link}").link == link - 1:
        return f"link{link}"
    on_link = [p.name for p in arm.points if p.link == link - 1]
    if not on_link:
        raise InvalidParameterError(f"the arm {arm.name!r} has no contact point on link {link} to identify a force at")
    return on_link[0]


def estimate_force(model: AnalyticModel, q: np.ndarray, residual: np.ndarray, link: int | None = None) -> np.ndarray:
    r"""Identification: the contact force ``F_hat = (J_c(q)^T)^+ r`` [N], world (eq. 2.4 inverted).

    .. math::

        \tau_{ext} = J_c(q)^T F \quad\Rightarrow\quad \hat F = (J_c^T)^+ r
            = \arg\min_{F} \|J_c^T F - r\|  \text{ (the least-norm one)}

    with ``J_c`` the 3 x n position Jacobian of the contact point of ``link``
    (:func:`link_contact_point`: ``ee`` on the last link, or ``linkN`` where the end-effector is on its axis;
    ``linkK`` on the others). Assumed: the contact
    is a pure force (no moment) at that named point; a force elsewhere on the link gives another
    ``J_c`` and so a biased estimate. The pseudo-inverse (by SVD, singular values under :data:`RANK_RTOL`
    of the largest dropped) is the least-squares solution for n > 3 (more equations than unknowns; the
    residual of joints after ``link`` is ignored, their columns of J_c being zero) and the least-norm one
    where J_c has rank < 3 (a proximal link, n < 3, or a singular configuration): only the part of F
    that does work on the link's motion is identified, the rest comes back as 0.

    Args:
        model: the detector's model (only its kinematics).
        q: sensed joint positions, N x n (or n) [rad].
        residual: residuals, N x n (or n) [N m].
        link: the isolated link (1-based, :attr:`CollisionEvent.isolated_link`); None for the last link
            (the end-effector, the paper's assumption).

    Returns:
        N x 3 [N].

    Raises:
        InvalidParameterError: q or residual not N x n, or a link the arm does not have.
    """
    n = model.n
    q = np.asarray(q, dtype=float)
    residual = np.asarray(residual, dtype=float)
    q2, r2 = np.atleast_2d(q), np.atleast_2d(residual)
    for name, value in (("q", q2), ("residual", r2)):
        if value.ndim != 2 or value.shape[1] != n:
            raise InvalidParameterError(
                f"estimate_force: {name} must be N x {n} for the {n}-joint arm, got shape {np.shape(value)}"
            )
    if len(q2) != len(r2):
        raise InvalidParameterError(f"estimate_force: q has {len(q2)} rows but residual {len(r2)}")
    link = n if link is None else link
    point = link_contact_point(model.arm, link)
    k = model.arm.point(point).link + 1  # joints after the point's link have zero columns: left out exactly
    jac_t = np.swapaxes(model.point_jacobians(q2, point)[:, :, :k], 1, 2)  # N x k x 3
    if len(jac_t) == 0:
        return np.zeros((0, 3))
    u, s, vt = np.linalg.svd(jac_t, full_matrices=False)  # jac_t = u diag(s) vt, s sorted descending
    keep = s > RANK_RTOL * s[:, :1]
    s_inv = np.where(keep, 1.0 / np.where(keep, s, 1.0), 0.0)
    coeff = np.einsum("nki,nk->ni", u, r2[:, :k]) * s_inv  # u^T r / s
    return np.einsum("nij,ni->nj", vt, coeff)
