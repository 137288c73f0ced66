r"""A joint-space excitation trajectory for any arm: a finite Fourier series per joint (Swevers et al. 1997).

Swevers, Ganseman, Tukel, De Schutter and Van Brussel, "Optimal robot excitation and identification",
IEEE Trans. Robotics and Automation 13(5), 1997, eq. 7: each joint moves as a sum of L harmonics of one
base frequency ``omega = 2 pi f``,

.. math:: \dot q_i(t) = \sum_{l=1}^{L} a_{il} \cos(l \omega t) + b_{il} \sin(l \omega t),

periodic (so that a measurement can be averaged over periods) and band-limited (so that it excites no
unmodelled resonance), with q, qd and qdd analytic. This module starts that motion **at rest at q0**:
``qd(0) = sum_l a_l = 0`` and ``qdd(0) = omega sum_l l b_l = 0``. Eliminating ``a_1`` and ``b_1`` with
those two constraints leaves the free coefficients ``alpha_l, beta_l`` (l = 2 .. L) of

.. math::

    q_i(t)      &= q_{0,i} + \sum_{l=2}^{L} \alpha_{il}\Big(\frac{\sin l\omega t}{l\omega}
                   - \frac{\sin \omega t}{\omega}\Big)
                   + \beta_{il}\Big(\frac{1 - \cos l\omega t}{l\omega} - l\,\frac{1 - \cos\omega t}{\omega}\Big) \\
    \dot q_i    &= \sum_{l=2}^{L} \alpha_{il}(\cos l\omega t - \cos\omega t)
                   + \beta_{il}(\sin l\omega t - l\sin\omega t) \\
    \ddot q_i   &= \sum_{l=2}^{L} \alpha_{il}(\omega \sin\omega t - l\omega \sin l\omega t)
                   + \beta_{il}\, l\omega (\cos l\omega t - \cos\omega t)

(Swevers' series with ``a_1 = -sum alpha_l``, ``b_1 = -sum l beta_l`` and the position offset chosen so
that ``q(0) = q0``). Every term vanishes at t = 0 on its own, so the start is at rest to the bit, not to
round-off. The coefficients are drawn from a seeded normal distribution (Swevers optimizes them for the
condition of the regressor; a random draw excites every base parameter of a generic arm and needs no
optimizer), then each joint's are scaled by one factor so that over a period (sampled densely) the
joint's largest excursion from q0 is ``amplitude_rad`` and it stays within ``limit_fraction`` of the way
to each position limit and of its velocity limit (:attr:`detector.robot.Joint.limits`,
:attr:`~detector.robot.Joint.velocity_limit`); then all joints' by one more factor, so that the torque
the motion takes (the model's inverse dynamics) stays within ``limit_fraction`` of each effort limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from detector._validate import fail, non_negative_int, positive, positive_int, show, vector
from detector.control.trajectory import SampledMotion, check_times
from detector.exceptions import TrajectoryError
from detector.model.dynamics import AnalyticModel
from detector.model.kernels import jit

__all__ = ["FourierExcitation", "ExcitationTrajectory", "fourier_sample", "fourier_rows"]

_GRID_PER_HARMONIC = 256
"""Samples per period and per harmonic on which the scale is set: the sampled peak of the highest harmonic
is within ``(pi / 256)^2 / 2 ~ 8e-5`` (relative) of the true one, so a joint goes at most that much past
``limit_fraction`` of the way to a limit: inside the limit itself for any limit_fraction below 0.9999."""


@dataclass(frozen=True)
class FourierExcitation:
    """A finite Fourier series per joint, starting at rest at q0 (Swevers et al. 1997, eq. 7).

    Attributes:
        base_frequency_hz: f [Hz]; the motion repeats every 1/f s (0.1: four periods in the paper's 40 s,
            Swevers' choice).
        harmonics: L, the number of harmonics of f (>= 2: starting at rest takes two constraints).
        amplitude_rad: each joint's largest excursion from q0 [rad] where its limits allow.
        limit_fraction: at most this fraction of the way from q0 to a position limit, and of the velocity
            limit, in (0, 0.99] (a margin for the sampled peak, see ``_GRID_PER_HARMONIC``).
        seed: the seed of the coefficients.
    """

    base_frequency_hz: float = 0.1
    harmonics: int = 5
    amplitude_rad: float = 0.5
    limit_fraction: float = 0.9
    seed: int = 0

    def __post_init__(self) -> None:
        owner = "FourierExcitation"
        object.__setattr__(self, "base_frequency_hz", positive(owner, "base_frequency_hz", self.base_frequency_hz))
        harmonics = positive_int(owner, "harmonics", self.harmonics)
        if harmonics < 2:
            raise fail(owner, "harmonics", f"must be >= 2 (starting at rest takes two), got {show(self.harmonics)}")
        object.__setattr__(self, "harmonics", harmonics)
        object.__setattr__(self, "amplitude_rad", positive(owner, "amplitude_rad", self.amplitude_rad))
        fraction = positive(owner, "limit_fraction", self.limit_fraction)
        if fraction > 0.99:
            raise fail(owner, "limit_fraction", f"must be <= 0.99, got {show(self.limit_fraction)}")
        object.__setattr__(self, "limit_fraction", fraction)
        object.__setattr__(self, "seed", non_negative_int(owner, "seed", self.seed))

    @property
    def omega(self) -> float:
        """The base angular frequency 2 pi f [rad/s]."""
        return 2.0 * math.pi * self.base_frequency_hz

    @property
    def period_s(self) -> float:
        return 1.0 / self.base_frequency_hz

    def unit_coefficients(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The seeded, unscaled ``alpha, beta`` [rad/s], each (n, L - 1) for harmonics 2 .. L."""
        rng = np.random.default_rng(self.seed)
        return rng.standard_normal((n, self.harmonics - 1)), rng.standard_normal((n, self.harmonics - 1))


@jit
def fourier_sample(alpha, beta, omega, q0, t, out):
    """``out = [q, qd, qdd]`` (3n) of the series at time t [s] (the module's equations)."""
    n, m = alpha.shape
    s1, c1 = math.sin(omega * t), math.cos(omega * t)
    for i in range(n):
        out[i] = q0[i]
        out[n + i] = 0.0
        out[2 * n + i] = 0.0
    for h in range(m):
        el = h + 2.0
        wl = el * omega
        sl, cl = math.sin(wl * t), math.cos(wl * t)
        fq = sl / wl - s1 / omega
        gq = (1.0 - cl) / wl - el * (1.0 - c1) / omega
        fv, gv = cl - c1, sl - el * s1
        fa, ga = omega * s1 - wl * sl, wl * cl - wl * c1
        for i in range(n):
            a, b = alpha[i, h], beta[i, h]
            out[i] += a * fq + b * gq
            out[n + i] += a * fv + b * gv
            out[2 * n + i] += a * fa + b * ga


@jit
def fourier_rows(alpha, beta, omega, q0, times, out):
    """:func:`fourier_sample` at each of ``times`` (N) into ``out`` (N, 3n)."""
    for k in range(times.shape[0]):
        fourier_sample(alpha, beta, omega, q0, times[k], out[k])


def _ratio(room: np.ndarray, peak: np.ndarray) -> np.ndarray:
    """``room / peak``, infinite where the series never goes that way (peak 0): that side bounds nothing."""
    out = np.full(room.shape, np.inf)
    np.divide(room, peak, out=out, where=peak > 0.0)
    return out


class ExcitationTrajectory(SampledMotion):
    """The desired motion of a :class:`FourierExcitation` for ``model``'s arm from ``q0`` (any n).

    Same interface as :class:`detector.control.trajectory.JointTrajectory`; the motion is a closed form of
    time, so calls need not come in order and :meth:`reset` has nothing to do.

    Raises:
        TrajectoryError: q0 is outside a joint's position limits.
    """

    def __init__(self, model: AnalyticModel, excitation: FourierExcitation, q0: np.ndarray) -> None:
        self.model = model
        self.n = model.n
        self.excitation = excitation
        self.q0 = np.array(vector("ExcitationTrajectory", "q0", q0, n=model.n), dtype=float)
        joints = model.arm.joints
        self.limits = np.array([j.limits for j in joints], dtype=float)
        self.velocity_limits = np.array([j.velocity_limit for j in joints], dtype=float)
        for i, (lo, hi) in enumerate(self.limits):
            if not lo <= self.q0[i] <= hi:
                raise TrajectoryError(
                    f"q0[{i}] = {self.q0[i]:.6g} rad is outside {joints[i].name}'s limits [{lo:g}, {hi:g}] rad"
                )
        self.omega = excitation.omega
        alpha, beta = excitation.unit_coefficients(self.n)
        scale = self._scale(alpha, beta)
        alpha, beta = alpha * scale[:, None], beta * scale[:, None]
        shrink = self._torque_scale(alpha, beta)
        self.alpha = np.ascontiguousarray(alpha * shrink)
        self.beta = np.ascontiguousarray(beta * shrink)

    def _scale(self, alpha: np.ndarray, beta: np.ndarray) -> np.ndarray:
        """Per joint, the largest factor on the unit series that keeps it inside amplitude and limits."""
        ex, n = self.excitation, self.n
        grid = np.arange(_GRID_PER_HARMONIC * ex.harmonics) * (ex.period_s / (_GRID_PER_HARMONIC * ex.harmonics))
        unit = np.empty((grid.size, 3 * n))
        fourier_rows(alpha, beta, self.omega, np.zeros(n), grid, unit)
        dq, qd = unit[:, :n], unit[:, n : 2 * n]
        up, down, speed = dq.max(axis=0), -dq.min(axis=0), np.abs(qd).max(axis=0)
        f = ex.limit_fraction
        bounds = [
            _ratio(np.full(n, ex.amplitude_rad), np.maximum(up, down)),
            _ratio(f * (self.limits[:, 1] - self.q0), up),
            _ratio(f * (self.q0 - self.limits[:, 0]), down),
            _ratio(f * self.velocity_limits, speed),
        ]
        return np.min(bounds, axis=0)

    def _torque_scale(self, alpha: np.ndarray, beta: np.ndarray) -> float:
        """One factor (<= 1) on every joint's series so that the torque the motion takes, by the model's
        inverse dynamics over a period, stays within ``limit_fraction`` of each joint's effort limit.

        The torque is not linear in the factor (gravity at q0 does not scale), so the factor is found by
        bisection; joints without an effort limit bound nothing.

        Raises:
            TrajectoryError: holding q0 still already takes more than that (no motion fits).
        """
        ex, n = self.excitation, self.n
        effort = np.array([j.effort_limit for j in self.model.arm.joints], dtype=float)
        if not np.isfinite(effort).any():
            return 1.0
        allowed = ex.limit_fraction * effort
        samples = _GRID_PER_HARMONIC * ex.harmonics // 8
        grid = np.arange(samples) * (ex.period_s / samples)
        rows = np.empty((grid.size, 3 * n))

        def peak(factor: float) -> np.ndarray:
            fourier_rows(alpha * factor, beta * factor, self.omega, self.q0, grid, rows)
            tau = np.array([self.model.inverse_dynamics(r[:n], r[n : 2 * n], r[2 * n :]) for r in rows])
            return np.abs(tau).max(axis=0) / allowed

        still = peak(0.0)
        if np.any(still > 1.0):
            j = int(np.argmax(still))
            raise TrajectoryError(
                f"holding q0 still takes {still[j] * allowed[j]:.4g} N m at {self.model.arm.joints[j].name}, more "
                f"than {ex.limit_fraction:g} of its effort limit {effort[j]:g} N m: no excitation fits"
            )
        if np.all(peak(1.0) <= 1.0):
            return 1.0
        low, high = 0.0, 1.0
        for _ in range(30):
            mid = 0.5 * (low + high)
            low, high = (mid, high) if np.all(peak(mid) <= 1.0) else (low, mid)
        return low

    def reset(self) -> None:
        """Nothing to reset: the motion is a function of time alone."""

    def rows(self, times: np.ndarray) -> np.ndarray:
        """``(len(times), 3n)`` rows ``[q_d, qd_d, qdd_d]`` [rad, rad/s, rad/s^2]."""
        times = np.ascontiguousarray(times, dtype=float).reshape(-1)
        out = np.empty((times.size, 3 * self.n))
        fourier_rows(self.alpha, self.beta, self.omega, self.q0, times, out)
        return out

    def ee_rows(self, times: np.ndarray) -> np.ndarray:
        """The end-effector position of q_d at ``times``: ``(len(times), 3)`` [m], world."""
        return self.sample(times)[1]

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`rows` and :meth:`ee_rows` at once, the series evaluated once."""
        rows = self.rows(times)
        return rows, self.model.ee_positions(rows[:, : self.n])

    def check(self, duration_s: float, dt_s: float = 0.01) -> None:
        """Walk the motion every dt_s; raise TrajectoryError where it is not finite or leaves a limit."""
        times = check_times(duration_s, dt_s)
        rows = self.rows(times)
        n = self.n
        finite = np.isfinite(rows).all(axis=1)
        if not finite.all():
            k = int(np.flatnonzero(~finite)[0])
            raise TrajectoryError(f"the excitation at {times[k]:.3f} s is not finite: {np.round(rows[k], 4).tolist()}")
        q, qd = rows[:, :n], rows[:, n : 2 * n]
        outside = (q < self.limits[:, 0]) | (q > self.limits[:, 1]) | (np.abs(qd) > self.velocity_limits)
        if outside.any():
            k, i = (int(v) for v in np.argwhere(outside)[0])
            name = self.model.arm.joints[i].name
            raise TrajectoryError(
                f"the excitation at {times[k]:.3f} s leaves {name}'s limits: q = {q[k, i]:.6g} rad in "
                f"[{self.limits[i, 0]:g}, {self.limits[i, 1]:g}], |qd| = {abs(qd[k, i]):.6g} rad/s "
                f"<= {self.velocity_limits[i]:g}"
            )
