"""Collision events from a residual time series: detection, isolation and identification."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from detector.model.dynamics import AnalyticModel

__all__ = ["CollisionEvent", "find_events", "estimate_force"]


@dataclass(frozen=True)
class CollisionEvent:
    """One contiguous run of samples with some ``|r_j| > T_j``.

    Attributes:
        onset_s: first sample over threshold [s].
        end_s: first sample back under every threshold [s] (or the end of the record).
        joints: the joints (1-based) that crossed their threshold during the event.
        peak_residual: per joint, the residual of largest magnitude during the event, signed [N m].
        isolated_link: isolation: the most distal joint that crossed, the last link that can be in contact.
    """

    onset_s: float
    end_s: float
    joints: tuple[int, ...]
    peak_residual: tuple[float, float, float]

    @property
    def isolated_link(self) -> int:
        return max(self.joints)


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
) -> list[CollisionEvent]:
    """All collision events of a record (t: N [s], residual: N x 3 [N m], thresholds: 3 [N m]).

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
                peak_residual=tuple(float(seg[peak_idx[j], j]) for j in range(seg.shape[1])),  # type: ignore[arg-type]
            )
        )
    return events


def estimate_force(model: AnalyticModel, q: np.ndarray, residual: np.ndarray) -> np.ndarray:
    """Identification: the end-effector force ``F_hat = (J(q)^T)^+ r`` [N], world (eq. 2.4 inverted).

    Args:
        model: the detector's model (only its kinematics).
        q: sensed joint positions, N x 3 [rad].
        residual: residuals, N x 3 [N m].
    """
    q = np.asarray(q, dtype=float).reshape(-1, 3)
    residual = np.asarray(residual, dtype=float).reshape(-1, 3)
    jac_t = np.swapaxes(model.ee_jacobians(q), 1, 2)
    try:  # J is square: (J^T)^+ r is the solution wherever J is invertible
        return np.linalg.solve(jac_t, residual[:, :, None])[:, :, 0]
    except np.linalg.LinAlgError:
        return np.einsum("nij,nj->ni", np.linalg.pinv(jac_t), residual)
