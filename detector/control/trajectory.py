"""The desired motion: an end-effector path and its joint-space image (paper section 4.2).

The paper shows its path only as a figure (Figure 1); its published implementation
(github SwellPoem/Adaptive_Collision_Detection, ``library/excitation_trajectory.m``) uses, with
``theta = 2 pi t / 20``::

    x = 0.6 cos(2 theta) sin(theta),  y = 0.5 + 0.2 sin(2 theta),  z = 0.7 + 0.2 cos(2 theta)   [m]

two laps in 40 s from (0, 0.5, 0.9). That path starts at 0.23 m/s while the arm starts at rest, so by
default the path parameter is time-scaled: its rate rises from 0 to 1 over ``ramp_s`` along a quintic
smoothstep, so that the desired velocity *and* acceleration start at zero and stay continuous
(``ramp_s = 0`` gives the paper's code exactly, with its velocity step at t = 0). After the ramp the path
runs at its nominal speed, ``ramp_s / 2`` behind the unscaled one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from detector._validate import non_negative, positive, vector
from detector.exceptions import InvalidParameterError, TrajectoryError
from detector.model.dynamics import AnalyticModel

__all__ = ["CartesianPath", "EllipsePath", "HoldPath", "JointTrajectory", "ik_elbow", "sample_path"]


class CartesianPath(Protocol):
    """Any end-effector path: ``path(t) -> (p, p_dot, p_ddot)`` in world coordinates [m, m/s, m/s^2]."""

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


def _smooth_time(t: np.ndarray, ramp: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """s(t), s_dot, s_ddot with s_dot a quintic smoothstep 0 -> 1 over [0, ramp], then s_dot = 1."""
    if ramp <= 0.0:
        return t.copy(), np.ones_like(t), np.zeros_like(t)
    u = np.clip(t / ramp, 0.0, 1.0)
    on_ramp = t < ramp
    s = np.where(on_ramp, ramp * (2.5 * u**4 - 3.0 * u**5 + u**6), t - ramp / 2.0)
    s_dot = np.where(on_ramp, 10.0 * u**3 - 15.0 * u**4 + 6.0 * u**5, 1.0)
    s_ddot = np.where(on_ramp, (30.0 * u**2 - 60.0 * u**3 + 30.0 * u**4) / ramp, 0.0)
    return s, s_dot, s_ddot


@dataclass(frozen=True)
class EllipsePath:
    """The paper's ellipse-shaped excitation path, with a smooth start.

    Attributes:
        period_s: time of one lap [s] (20: two laps in the paper's 40 s).
        ramp_s: duration of the smooth start [s]; 0 reproduces the paper's code (velocity step at t = 0).
        center_m: (c_x, c_y, c_z) [m].
        amplitude_m: (A_x, A_y, A_z) [m] of ``x = c_x + A_x cos 2θ sin θ``, ``y = c_y + A_y sin 2θ``,
            ``z = c_z + A_z cos 2θ``.
    """

    period_s: float = 20.0
    ramp_s: float = 1.0
    center_m: tuple[float, float, float] = (0.0, 0.5, 0.7)
    amplitude_m: tuple[float, float, float] = (0.6, 0.2, 0.2)

    def __post_init__(self) -> None:
        object.__setattr__(self, "period_s", positive("EllipsePath", "period_s", self.period_s))
        object.__setattr__(self, "ramp_s", non_negative("EllipsePath", "ramp_s", self.ramp_s))
        for name in ("center_m", "amplitude_m"):
            object.__setattr__(self, name, vector("EllipsePath", name, getattr(self, name)))

    def sample(self, times: np.ndarray) -> np.ndarray:
        """The path at many times at once: n x 9 rows ``[p, p_dot, p_ddot]`` [m, m/s, m/s^2]."""
        t = np.asarray(times, dtype=float)
        s, s_dot, s_ddot = _smooth_time(np.maximum(t, 0.0), self.ramp_s)
        w = 2.0 * math.pi / self.period_s
        th, th_dot, th_ddot = w * s, w * s_dot, w * s_ddot
        ax, ay, az = self.amplitude_m
        s1, c1, s2, c2 = np.sin(th), np.cos(th), np.sin(2 * th), np.cos(2 * th)
        out = np.empty((t.size, 9))
        out[:, 0] = self.center_m[0] + ax * c2 * s1
        out[:, 1] = self.center_m[1] + ay * s2
        out[:, 2] = self.center_m[2] + az * c2
        dp = (ax * (c1 * c2 - 2.0 * s1 * s2), 2.0 * ay * c2, -2.0 * az * s2)  # d p / d theta
        ddp = (ax * (-5.0 * s1 * c2 - 4.0 * c1 * s2), -4.0 * ay * s2, -4.0 * az * c2)
        for i in range(3):
            out[:, 3 + i] = dp[i] * th_dot
            out[:, 6 + i] = ddp[i] * th_dot**2 + dp[i] * th_ddot
        return out

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        row = self.sample(np.array([t]))[0]
        return row[0:3], row[3:6], row[6:9]


@dataclass(frozen=True)
class HoldPath:
    """Hold the end-effector still at ``point_m`` [m] (for static experiments such as a constant push)."""

    point_m: tuple[float, float, float] = (0.0, 0.5, 0.9)

    def __post_init__(self) -> None:
        object.__setattr__(self, "point_m", vector("HoldPath", "point_m", self.point_m))

    def sample(self, times: np.ndarray) -> np.ndarray:
        out = np.zeros((np.asarray(times).size, 9))
        out[:, :3] = self.point_m
        return out

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return np.array(self.point_m, dtype=float), np.zeros(3), np.zeros(3)


def non_finite_path(t: float, row: np.ndarray) -> str:
    """The message for a path whose point, velocity or acceleration at ``t`` is NaN or infinite."""
    return f"path at {t:.3f} s is not finite: p, p_dot, p_ddot = {np.round(row, 4).tolist()}"


def sample_path(path: CartesianPath, times: np.ndarray) -> np.ndarray:
    """``path`` at many times, n x 9 rows ``[p, p_dot, p_ddot]``: its own ``sample`` if it has one."""
    sample = getattr(path, "sample", None)
    if sample is not None:
        return np.asarray(sample(times), dtype=float)
    return np.array([np.concatenate([np.asarray(v, dtype=float) for v in path(float(t))]) for t in times])


def ik_elbow(model: AnalyticModel, p: np.ndarray, shoulder: float, elbow: float) -> np.ndarray | None:
    """Closed-form inverse kinematics of the elbow arm (alpha = (±pi/2, 0, any), a_1 = 0).

    With ``sigma = sign(alpha_1)``, ``D = d_2 + d_3`` (lateral offset), ``R = a_2 c_2 + a_3 c_23`` and
    ``Z = a_2 s_2 + a_3 s_23``, the forward kinematics is
    ``x = R c_1 + sigma D s_1``, ``y = R s_1 - sigma D c_1``, ``z = d_1 + sigma Z``.

    Args:
        model: supplies the DH values.
        p: end-effector position [m], world.
        shoulder: +1 or -1, the sign of R (which side of the base axis the arm reaches over).
        elbow: +1 or -1, the sign of sin(q_3).

    Returns:
        q [rad] with each angle in (-pi, pi], or None when p is out of reach.
    """
    prm = model.params
    sigma = math.copysign(1.0, prm.dh_alpha[0])
    a2, a3 = prm.dh_a[1], prm.dh_a[2]
    lateral = prm.dh_d[1] + prm.dh_d[2]
    x, y, z = p
    rr = x * x + y * y - lateral * lateral
    if rr < 0.0:
        return None
    r = shoulder * math.sqrt(rr)
    q1 = math.atan2(y, x) - math.atan2(-sigma * lateral, r)
    zz = sigma * (z - prm.dh_d[0])
    c3 = (r * r + zz * zz - a2 * a2 - a3 * a3) / (2.0 * a2 * a3)
    if abs(c3) > 1.0:
        return None
    q3 = elbow * math.acos(c3)
    q2 = math.atan2(zz, r) - math.atan2(a3 * math.sin(q3), a2 + a3 * math.cos(q3))
    return np.array([math.remainder(q1, 2 * math.pi), math.remainder(q2, 2 * math.pi), q3])


class JointTrajectory:
    """Desired joint motion (q_d, qd_d, qdd_d) from an end-effector path (paper section 4.5).

    ``q_d`` by closed-form inverse kinematics on the branch that contains ``q0``; ``qd_d = J^-1 p_dot``
    and ``qdd_d = J^-1 (p_ddot - J_dot qd_d)`` by inverse differential kinematics from the path's analytic
    derivatives. Calls must come in time order (as a control loop makes them): each angle is taken as the
    2 pi multiple nearest the previous one, so joints may turn beyond ±pi without a jump.

    Args:
        model: the kinematic model (the controller's; only DH values are used).
        path: the end-effector path; it must start at the end-effector position of ``q0``.
        q0: the initial joint configuration [rad] (the paper's (pi/2, 0, pi/2)).
        min_singular_value: smallest singular value of J [m] accepted before the point counts as singular.

    Raises:
        InvalidParameterError: the DH structure is not the elbow arm's (closed-form IK does not apply).
        TrajectoryError: the path does not start at the end-effector of ``q0``, or a point is out of reach
            or singular (from :meth:`__call__` and :meth:`check`), naming the time and the point.
    """

    def __init__(
        self, model: AnalyticModel, path: CartesianPath, q0: np.ndarray, min_singular_value: float = 1e-3
    ) -> None:
        prm = model.params
        if abs(abs(prm.dh_alpha[0]) - math.pi / 2) > 1e-12 or prm.dh_alpha[1] != 0.0 or prm.dh_a[0] != 0.0:
            raise InvalidParameterError(
                "closed-form IK needs an elbow arm with |dh_alpha[0]| = pi/2, dh_alpha[1] = 0 and dh_a[0] = 0, "
                f"got dh_alpha={prm.dh_alpha}, dh_a={prm.dh_a}"
            )
        if not (math.isfinite(min_singular_value) and min_singular_value > 0.0):
            raise InvalidParameterError(f"min_singular_value must be > 0, got {min_singular_value!r}")
        self.model = model
        self.path = path
        self.q0 = np.asarray(q0, dtype=float).copy()
        self.min_singular_value = min_singular_value
        p0 = np.asarray(path(0.0)[0], dtype=float)
        ee0 = model.ee_position(self.q0)
        if np.linalg.norm(p0 - ee0) > 1e-6:
            raise TrajectoryError(
                f"the path starts at p(0) = {np.round(p0, 6).tolist()} m but q0 = {np.round(self.q0, 6).tolist()} "
                f"puts the end-effector at {np.round(ee0, 6).tolist()} m; the arm starts at rest at q0"
            )
        _, q2, q3 = self.q0
        # The branch of q0: the sign of R = a_2 c_2 + a_3 c_23 and of sin q_3.
        reach = prm.dh_a[1] * math.cos(q2) + prm.dh_a[2] * math.cos(q2 + q3)
        self.shoulder = 1.0 if reach >= 0.0 else -1.0
        self.elbow = 1.0 if math.sin(q3) >= 0.0 else -1.0
        self._q_prev = self.q0.copy()

    def reset(self) -> None:
        """Start again from q0 (before a new episode)."""
        self._q_prev = self.q0.copy()

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p, p_dot, p_ddot = (np.asarray(v, dtype=float) for v in self.path(t))
        if not (np.isfinite(p).all() and np.isfinite(p_dot).all() and np.isfinite(p_ddot).all()):
            raise TrajectoryError(non_finite_path(t, np.concatenate([p, p_dot, p_ddot])))
        q = ik_elbow(self.model, p, self.shoulder, self.elbow)
        if q is None:
            raise TrajectoryError(f"path point p({t:.3f} s) = {np.round(p, 4).tolist()} m is out of the arm's reach")
        q = q + 2 * math.pi * np.round((self._q_prev - q) / (2 * math.pi))
        jac = self.model.ee_jacobian(q)
        sv_min = np.linalg.svd(jac, compute_uv=False)[-1]
        if sv_min < self.min_singular_value:
            raise TrajectoryError(
                f"path point p({t:.3f} s) = {np.round(p, 4).tolist()} m is singular for the arm "
                f"(smallest singular value of J = {sv_min:.2e} m < {self.min_singular_value:g})"
            )
        qd = np.linalg.solve(jac, p_dot)
        qdd = np.linalg.solve(jac, p_ddot - self.model.ee_jacobian_dot(q, qd) @ qd)
        self._q_prev = q
        return q, qd, qdd

    def check(self, duration_s: float, dt_s: float = 0.01) -> None:
        """Walk the path over [0, duration_s] every ``dt_s`` and raise on the first bad point, then reset."""
        try:
            for k in range(math.floor(duration_s / dt_s) + 1):
                self(k * dt_s)
            self(duration_s)
        finally:
            self.reset()
