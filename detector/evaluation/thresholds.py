"""Collision thresholds: static ones, the paper's calibration formula (section 5), and thresholds that
follow the arm's state (:class:`StateThresholds`, an option to compare, not in the paper).

Thresholds are per entry of a residual: n per joint [N m], or one for a residual of one number (in its
unit; :mod:`detector.evaluation.residual`), which the calibration (:func:`calibrate_thresholds`,
:func:`residual_noise`, any width) gives one of. State-dependent thresholds are per joint only.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from detector._validate import fail, non_negative, positive, show, vector
from detector.evaluation.residual import refuse_state_thresholds

if TYPE_CHECKING:  # only the annotations need the model
    from detector.model.dynamics import AnalyticModel

__all__ = [
    "PAPER_THRESHOLD",
    "StateThresholds",
    "predicted_noise",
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
model without sensor noise leaves round-off: ``docs/usage.md``, "Runs") the formula gives a threshold that
the next run crosses on round-off alone, or on anything the one calibration run did not contain. 0.1 N m,
5 % of the paper's +-2 N m, is of the order of a joint torque sensor's resolution: below it a real robot's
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
    """Each entry's residual noise, ``sigma_j = sqrt(mean((r_k - r_k-1)^2) / 2)`` [the residual's unit]
    over a record (N x w): white noise of std sigma gives first differences of variance 2 sigma^2, while
    the motion's own change per sample is negligible at 1 kHz (the adaptive residual's on-line estimate,
    as a batch); NaN samples (a diverged detector) are left out."""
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
        max_abs_residual: m_r, the largest |r_i| of each of the w entries of the residual in a
            contact-free run (w = n joints [N m]: one threshold per joint comes back; w = 1 for a residual
            of one number, in its unit: one threshold).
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


def predicted_noise(model: AnalyticModel, k: np.ndarray, q: np.ndarray, velocity_noise_std: float) -> np.ndarray:
    """``K_j sigma_v ||row j of M(q)||`` [N m] (N x n) at the samples q (N x n [rad]): the noise white
    velocity noise of std ``velocity_noise_std`` [rad/s] puts into a momentum residual of gains ``k`` (n)
    [1/s] through ``model``'s inertia matrix (:class:`StateThresholds`)."""
    return model.mass_row_norms(q) * (np.asarray(k, dtype=float) * velocity_noise_std)


@dataclass(frozen=True)
class StateThresholds:
    r"""Thresholds that follow the arm's state, sample by sample (not in the paper; off by default):

    .. math:: T_j(t) = \max\big(T_j,\ \kappa\, K_j\, \sigma_v \lVert M_{j\cdot}(q(t)) \rVert_2\big)
              + c\,|\dot q_j(t)|

    with T_j the detector's fixed thresholds, q and q̇ the sensed state, M the detector's own (nominal)
    inertia matrix and K_j its observer gain.

    - **Noise.** A first-order momentum residual of bandwidth K (all three built-in detectors: the
      paper's ``M(q) q̈`` by differences telescopes into the same momentum difference) passes white velocity
      noise of std ``sigma_v`` into r as ``K M(q) n_qd``, so r_j's noise is ``K_j sigma_v ||row j of M(q)||``.
      M is the detector's nominal model: an adapting detector's estimate drifts from it, towards the arm's
      own (and above the nominal one once a payload is learned), so for it this is an approximation (how
      close, measured: ``docs/scoreboard.md``, "State-dependent thresholds"; for the momentum observer
      ``docs/detectors.md``). Where kappa times the noise exceeds T_j the threshold follows it.
    - **Velocity.** ``c |q̇_j|`` widens the threshold where the friction model is least sure: a viscous
      error ``delta f_v`` gives ``delta f_v |q̇|``, and a Coulomb level is learned only once the joint moves.

    Both are causal (the sensed state of the same sample), so a real robot could compute them too; here
    they are computed after the run, for the evaluation, and the adaptive residual's own gate stays
    relative to the fixed T_j. The metrics, the arming and the scoreboard judge the same residual against
    T_j(t) instead of T_j; a push is owed a detection, and its theory delay computed, with T_j(t) at its
    onset (so a higher threshold owes fewer pushes).

    Attributes:
        noise_sigmas: kappa, in standard deviations of the predicted noise (:data:`NOISE_SIGMAS`, 6, is
            the calibration's floor); 0: no noise term.
        velocity_noise_std: sigma_v of the velocity sensor [rad/s] (a datasheet number); None: the
            episode's ``SensorConfig.velocity_noise_std``.
        velocity_gain: c [N m s/rad], the same on every joint; 0: no velocity term.
    """

    noise_sigmas: float = 0.0
    velocity_noise_std: float | None = None
    velocity_gain: float = 0.0

    def __post_init__(self) -> None:
        owner = "StateThresholds"
        object.__setattr__(self, "noise_sigmas", non_negative(owner, "noise_sigmas", self.noise_sigmas))
        if self.velocity_noise_std is not None:
            object.__setattr__(
                self, "velocity_noise_std", non_negative(owner, "velocity_noise_std", self.velocity_noise_std)
            )
        object.__setattr__(self, "velocity_gain", non_negative(owner, "velocity_gain", self.velocity_gain))

    @property
    def active(self) -> bool:
        """Whether it changes anything (a term with a non-zero factor)."""
        return self.noise_sigmas > 0.0 or self.velocity_gain > 0.0

    def series(
        self,
        thresholds: np.ndarray,
        model: AnalyticModel,
        k: np.ndarray,
        q: np.ndarray,
        qd: np.ndarray | None,
        velocity_noise_std: float,
        detector: str = "detector",
    ) -> np.ndarray:
        """T_j(t) (N x n) [N m] at the samples q (N x n [rad]) and qd (N x n [rad/s]; None only without a
        velocity term), from the fixed ``thresholds`` (n) [N m] and observer gains ``k`` (n) [1/s];
        ``velocity_noise_std`` [rad/s] is used where :attr:`velocity_noise_std` is None.

        Raises:
            InvalidParameterError: ``thresholds`` of a residual of one number (one threshold on an arm of
                n > 1 joints), in one line naming ``detector``
                (:func:`~detector.evaluation.residual.refuse_state_thresholds`).
        """
        q = np.asarray(q, dtype=float)
        if q.ndim == 2:
            refuse_state_thresholds(detector, np.asarray(thresholds).size, q.shape[1])
        out = np.broadcast_to(np.asarray(thresholds, dtype=float), q.shape).copy()
        sigma_v = self.velocity_noise_std if self.velocity_noise_std is not None else velocity_noise_std
        if self.noise_sigmas > 0.0 and sigma_v > 0.0 and len(q):
            np.maximum(out, self.noise_sigmas * predicted_noise(model, k, q, sigma_v), out=out)
        if self.velocity_gain > 0.0:
            if qd is None:
                raise fail("StateThresholds", "velocity_gain", "needs the sensed velocities, got none")
            out += self.velocity_gain * np.abs(np.asarray(qd, dtype=float))
        return out

    def describe(self) -> str:
        """One line for a console or a table: what it adds to the fixed thresholds."""
        parts = []
        if self.noise_sigmas > 0.0:
            sv = "the sensor's" if self.velocity_noise_std is None else f"{self.velocity_noise_std:g} rad/s"
            parts.append(f"at least {self.noise_sigmas:g} sigma of K M(q) x {sv} velocity noise")
        if self.velocity_gain > 0.0:
            parts.append(f"+ {self.velocity_gain:g} N m s/rad x |qd|")
        return ", ".join(parts) if parts else "fixed"
