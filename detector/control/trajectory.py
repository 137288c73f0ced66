"""The desired motion along an end-effector path: the path, and its joint-space image for any n (section 4.2).

A path gives ``[p, p_dot, p_ddot]`` rows (world [m, m/s, m/s^2]) at any times; :class:`JointTrajectory`
turns them into ``[q_d, qd_d, qdd_d]`` by inverse kinematics, compiled once in
:mod:`detector.control.ik`: the closed form of the paper's elbow arm where the arm has that structure
(the paper's results unchanged), damped least squares for any other arm, and ``J^+`` (the
pseudo-inverse: right for n != 3) for the velocity and the acceleration.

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

from detector._validate import non_negative, positive, positive_int, vector
from detector.control import ik
from detector.exceptions import InvalidParameterError, TrajectoryError
from detector.model.dynamics import AnalyticModel
from detector.robot.arm import ArmParams

__all__ = [
    "CartesianPath",
    "EllipsePath",
    "HoldPath",
    "JointTrajectory",
    "METHODS",
    "check_times",
    "elbow_geometry",
    "ik_elbow",
    "non_finite_path",
    "sample_path",
]


class CartesianPath(Protocol):
    """Any end-effector path: ``path(t) -> (p, p_dot, p_ddot)`` in world coordinates [m, m/s, m/s^2]."""

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


def _smooth_time(t: np.ndarray, ramp: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """s(t), s_dot, s_ddot with s_dot a quintic smoothstep 0 -> 1 over [0, ramp], then s_dot = 1."""
    if ramp <= 0.0:
        return t.copy(), np.ones_like(t), np.zeros_like(t)
    s, s_dot, s_ddot = t - ramp / 2.0, np.ones_like(t), np.zeros_like(t)
    on_ramp = t < ramp
    if np.any(on_ramp):  # the powers only where they are used: a chunk after the ramp needs none
        u = np.clip(t[on_ramp] / ramp, 0.0, 1.0)
        s[on_ramp] = ramp * (2.5 * u**4 - 3.0 * u**5 + u**6)
        s_dot[on_ramp] = 10.0 * u**3 - 15.0 * u**4 + 6.0 * u**5
        s_ddot[on_ramp] = (30.0 * u**2 - 60.0 * u**3 + 30.0 * u**4) / ramp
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


def elbow_geometry(params: object) -> np.ndarray | None:
    """``[sigma, a_2, a_3, d_2 + d_3, d_1]`` of an elbow arm for :func:`detector.control.ik.elbow_ik`, else None.

    The elbow arm is the paper's structure: a 3-joint DH arm (:class:`ArmParams`) with
    ``|alpha_1| = pi/2``, ``alpha_2 = 0``, ``a_1 = 0`` and non-zero ``a_2``, ``a_3``.
    """
    if not isinstance(params, ArmParams) or params.n != 3:
        return None
    alpha, a, d = params.dh_alpha, params.dh_a, params.dh_d
    if abs(abs(alpha[0]) - math.pi / 2) > 1e-12 or alpha[1] != 0.0 or a[0] != 0.0 or a[1] == 0.0 or a[2] == 0.0:
        return None
    return np.array([math.copysign(1.0, alpha[0]), a[1], a[2], d[1] + d[2], d[0]])


def _elbow_or_raise(model: AnalyticModel) -> np.ndarray:
    geom = elbow_geometry(model.params)
    if geom is None:
        prm = model.params
        got = f"dh_alpha={prm.dh_alpha}, dh_a={prm.dh_a}" if isinstance(prm, ArmParams) else f"the arm {prm.name!r}"
        raise InvalidParameterError(
            "closed-form IK needs an elbow arm (3 DH joints) with |dh_alpha[0]| = pi/2, dh_alpha[1] = 0, "
            f"dh_a[0] = 0 and dh_a[1], dh_a[2] != 0, got {got}"
        )
    return geom


def ik_elbow(model: AnalyticModel, p: np.ndarray, shoulder: float, elbow: float) -> np.ndarray | None:
    """Closed-form inverse kinematics of the elbow arm (:func:`detector.control.ik.elbow_ik`).

    Args:
        model: supplies the DH values; its arm must be an elbow arm (:func:`elbow_geometry`).
        p: end-effector position [m], world.
        shoulder: +1 or -1, the sign of ``R = a_2 c_2 + a_3 c_23`` (which side of the base axis the arm
            reaches over).
        elbow: +1 or -1, the sign of sin(q_3).

    Returns:
        q [rad] with each angle in [-pi, pi], or None when p is out of reach.

    Raises:
        InvalidParameterError: the arm is not an elbow arm.
    """
    geom = _elbow_or_raise(model)
    q = np.zeros(3)
    x, y, z = (float(v) for v in p)
    return q if ik.elbow_ik(geom, float(shoulder), float(elbow), x, y, z, q) else None


def check_times(duration_s: float, dt_s: float) -> np.ndarray:
    """The times a ``check`` walks: ``0, dt_s, 2 dt_s, ...`` up to ``duration_s``, then ``duration_s`` itself."""
    duration_s = non_negative("check", "duration_s", duration_s)
    dt_s = positive("check", "dt_s", dt_s)
    return np.append(np.arange(math.floor(duration_s / dt_s) + 1) * dt_s, duration_s)


METHODS = ("auto", "elbow", "dls")
"""Inverse kinematics of :class:`JointTrajectory`: the closed form where the arm has one, or DLS."""


class SampledMotion:
    """A desired motion given by ``rows(times)``; calling it at one time is one row, split."""

    n: int

    def rows(self, times: np.ndarray) -> np.ndarray:  # pragma: no cover - every subclass defines it
        raise NotImplementedError

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_d, qd_d, qdd_d) at time t [s] (one :meth:`rows` sample, continuing from the previous call)."""
        row = self.rows(np.array([t], dtype=float))[0]
        n = self.n
        return row[:n], row[n : 2 * n], row[2 * n :]


class JointTrajectory(SampledMotion):
    """Desired joint motion (q_d, qd_d, qdd_d) from an end-effector path (paper section 4.5), any n.

    ``q_d`` by inverse kinematics on the branch that contains ``q0``: the closed form of the paper's elbow
    arm (as the paper's code), or damped least squares iterated from the previous sample to ``tol_m``;
    ``qd_d = J^+ p_dot`` and ``qdd_d = J^+ (p_ddot - J_dot qd_d)`` (plus, for a redundant arm, the
    null-space term that keeps ``qdd_d`` the derivative of ``qd_d``) from the path's analytic
    derivatives. Every sample is :func:`detector.control.ik.desired_sample`, compiled; see that module for
    the equations and for what this does on a redundant arm (no self-motion is commanded). Calls must come
    in time order (as a control loop makes them): each sample starts from the previous one, so joints may
    turn beyond ±pi without a jump.

    Args:
        model: the kinematic model (the controller's).
        path: the end-effector path; it must start at the end-effector position of ``q0``.
        q0: the initial joint configuration [rad] (the paper's (pi/2, 0, pi/2)).
        min_singular_value: smallest singular value of J [m] accepted before the point counts as singular.
        method: ``auto`` (the closed form on an elbow arm, else DLS), ``elbow`` or ``dls``.
        tol_m: DLS convergence tolerance on the end-effector position [m].
        max_iter: DLS iterations allowed per sample (from the previous sample they take 2 to 4).
        damping_m: DLS damping lambda_0 [m]; it bounds the step near a singularity.

    Raises:
        InvalidParameterError: a bad setting, or ``method="elbow"`` on an arm that is not an elbow arm.
        TrajectoryError: the path does not start at the end-effector of ``q0``, or a point is out of reach,
            singular, not found by the IK or not finite (from :meth:`rows`, :meth:`__call__` and
            :meth:`check`), naming the time and the point.
    """

    def __init__(
        self,
        model: AnalyticModel,
        path: CartesianPath,
        q0: np.ndarray,
        min_singular_value: float = 1e-3,
        *,
        method: str = "auto",
        tol_m: float = 1e-12,
        max_iter: int = 100,
        damping_m: float = 1e-3,
    ) -> None:
        if method not in METHODS:
            raise InvalidParameterError(f"JointTrajectory.method must be one of {', '.join(METHODS)}, got {method!r}")
        if not (math.isfinite(min_singular_value) and min_singular_value > 0.0):
            raise InvalidParameterError(f"min_singular_value must be > 0, got {min_singular_value!r}")
        tol_m = positive("JointTrajectory", "tol_m", tol_m)
        max_iter = positive_int("JointTrajectory", "max_iter", max_iter)
        damping_m = positive("JointTrajectory", "damping_m", damping_m)
        self.model = model
        self.n = model.n
        self.path = path
        self.q0 = np.array(vector("JointTrajectory", "q0", q0, n=model.n), dtype=float)
        self.min_singular_value = float(min_singular_value)
        geom = _elbow_or_raise(model) if method == "elbow" else None
        if method == "auto":
            geom = elbow_geometry(model.params)
        self.method = "elbow" if geom is not None else "dls"
        p0 = np.asarray(path(0.0)[0], dtype=float)
        ee0 = model.ee_position(self.q0)
        if not np.linalg.norm(p0 - ee0) <= 1e-6:
            raise TrajectoryError(
                f"the path starts at p(0) = {np.round(p0, 6).tolist()} m but q0 = {np.round(self.q0, 6).tolist()} "
                f"puts the end-effector at {np.round(ee0, 6).tolist()} m; the arm starts at rest at q0"
            )
        # The branch of q0 (closed form): the sign of R = a_2 c_2 + a_3 c_23 and of sin q_3.
        self.shoulder: float | None = None
        self.elbow: float | None = None
        if geom is not None:
            _, q2, q3 = self.q0
            reach = geom[1] * math.cos(q2) + geom[2] * math.cos(q2 + q3)
            self.shoulder = 1.0 if reach >= 0.0 else -1.0
            self.elbow = 1.0 if math.sin(q3) >= 0.0 else -1.0
            geom = np.append(geom, [self.shoulder, self.elbow])
        ee = model.arm.ee
        self.ik = ik.TaskSpaceIK(
            method=ik.ELBOW if geom is not None else ik.DLS,
            elbow=geom if geom is not None else np.zeros(7),
            link=int(ee.link),
            point=np.array(ee.position, dtype=float),
            min_sv=self.min_singular_value,
            tol_m=float(tol_m),
            max_iter=int(max_iter),
            damping_m=float(damping_m),
        )
        self._work = ik.ik_work(self.n)
        self._state = np.zeros(3 * self.n + 1)
        self.reset()

    def reset(self) -> None:
        """Start again from q0 at rest at t = 0 (before a new episode)."""
        self._state[:] = 0.0
        self._state[: self.n] = self.q0

    def rows(self, times: np.ndarray) -> np.ndarray:
        """``(len(times), 3n)`` rows ``[q_d, qd_d, qdd_d]`` [rad, rad/s, rad/s^2], continuing from the last call.

        Raises:
            TrajectoryError: at the first bad sample (the samples before it are consumed).
        """
        return self.sample(times)[0]

    def ee_rows(self, times: np.ndarray) -> np.ndarray:
        """The path's point at ``times``: ``(len(times), 3)`` [m], world."""
        return sample_path(self.path, np.asarray(times, dtype=float).reshape(-1))[:, :3]

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`rows` and :meth:`ee_rows` at once, from one sampling of the path (what the episode asks
        for each chunk)."""
        times = np.ascontiguousarray(times, dtype=float).reshape(-1)
        path = np.ascontiguousarray(sample_path(self.path, times), dtype=float)
        out = np.empty((times.size, 3 * self.n))
        bad, code = ik.desired_rows(self.model.kinematics, self.ik, times, path, self._state, out, self._work)
        if bad >= 0:
            raise self._error(code, float(times[bad]), path[bad])
        return out, path[:, :3]

    def check(self, duration_s: float, dt_s: float = 0.01) -> None:
        """Walk the path over [0, duration_s] every ``dt_s`` and raise on the first bad point, then reset."""
        times = check_times(duration_s, dt_s)
        self.reset()
        try:
            self.rows(times)
        finally:
            self.reset()

    def _error(self, code: int, t: float, row: np.ndarray) -> TrajectoryError:
        """The message of status ``code`` of :func:`detector.control.ik.desired_sample` at time t."""
        if code == ik.NOT_FINITE:
            return TrajectoryError(non_finite_path(t, row))
        point = f"path point p({t:.3f} s) = {np.round(row[:3], 4).tolist()} m"
        value = float(self._work.diag[0])
        if code == ik.SINGULAR:
            return TrajectoryError(
                f"{point} is singular for the arm (smallest singular value of J = {value:.2e} m "
                f"< {self.min_singular_value:g})"
            )
        if code == ik.UNREACHABLE:
            short = "" if math.isnan(value) else f" (the closest the numerical IK gets is {value:.3g} m from it)"
            return TrajectoryError(f"{point} is out of the arm's reach{short}")
        return TrajectoryError(
            f"{point}: the numerical IK did not converge in {self.ik.max_iter} iterations from the previous "
            f"sample (residual {value:.1e} m > tol_m = {self.ik.tol_m:g}, smallest singular value of J there "
            f"{float(self._work.diag[1]):.2e} m): the path leaves what the arm reaches from its branch, or jumps"
        )
