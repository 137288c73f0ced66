"""The desired motion and the computed-torque controller (paper sections 4.2, 4.4)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from detector import AnalyticModel, ArmParams, InvalidParameterError, TrajectoryError
from detector.control.controller import ComputedTorqueController, ControllerGains
from detector.control.trajectory import EllipsePath, HoldPath, JointTrajectory, ik_elbow

Q_HOME = np.array(ArmParams().q_home)


def test_ellipse_path_matches_the_papers_code() -> None:
    """x = 0.6 cos 2θ sin θ, y = 0.5 + 0.2 sin 2θ, z = 0.7 + 0.2 cos 2θ with θ = 2π t/20 (ramp 0)."""
    path = EllipsePath(ramp_s=0.0)
    for t in np.linspace(0.0, 40.0, 17):
        th = 2 * math.pi * t / 20
        expected = [0.6 * math.cos(2 * th) * math.sin(th), 0.5 + 0.2 * math.sin(2 * th), 0.7 + 0.2 * math.cos(2 * th)]
        np.testing.assert_allclose(path(t)[0], expected, atol=1e-14)
    np.testing.assert_allclose(path(0.0)[0], [0.0, 0.5, 0.9], atol=0)
    assert np.linalg.norm(path(0.0)[1]) == pytest.approx(0.226, abs=1e-3)  # the paper's 0.23 m/s start


@pytest.mark.parametrize("ramp", [0.0, 1.0, 2.5])
def test_path_derivatives_are_consistent(ramp: float) -> None:
    path = EllipsePath(ramp_s=ramp)
    h = 1e-6
    for t in [0.2, 0.7, 1.3, 5.0, 17.9, 33.3]:
        p_a, v_a, _ = path(t - h)
        p_b, v_b, _ = path(t + h)
        _, v, a = path(t)
        np.testing.assert_allclose((p_b - p_a) / (2 * h), v, atol=1e-8)
        np.testing.assert_allclose((v_b - v_a) / (2 * h), a, atol=1e-6)


def test_smooth_start_begins_at_rest_and_stays_continuous() -> None:
    path = EllipsePath()
    _, v0, a0 = path(0.0)
    np.testing.assert_allclose(v0, 0.0, atol=0)
    np.testing.assert_allclose(a0, 0.0, atol=0)
    # Continuous across the end of the ramp, then the nominal speed, ramp/2 behind the unscaled path.
    before, after = path(1.0 - 1e-9), path(1.0 + 1e-9)
    for x, y in zip(before, after, strict=True):
        np.testing.assert_allclose(x, y, atol=1e-6)
    np.testing.assert_allclose(path(10.0)[0], EllipsePath(ramp_s=0.0)(9.5)[0], atol=1e-12)


@pytest.mark.parametrize("arm_name", ["paper", "offset"])
def test_ik_inverts_forward_kinematics_on_all_branches(arm_name: str) -> None:
    from conftest import ARMS

    model = AnalyticModel(ARMS[arm_name])
    rng = np.random.default_rng(5)
    for _ in range(20):
        q = rng.uniform(-math.pi, math.pi, 3)
        p = model.ee_position(q)
        for shoulder in (1.0, -1.0):
            for elbow in (1.0, -1.0):
                q_ik = ik_elbow(model, p, shoulder, elbow)
                assert q_ik is not None
                np.testing.assert_allclose(model.ee_position(q_ik), p, atol=1e-12)


def test_joint_trajectory_starts_at_q0_and_tracks_the_path() -> None:
    model = AnalyticModel()
    path = EllipsePath()
    traj = JointTrajectory(model, path, Q_HOME)
    q, qd, qdd = traj(0.0)
    np.testing.assert_allclose(q, Q_HOME, atol=1e-12)
    np.testing.assert_allclose(qd, 0.0, atol=1e-15)
    np.testing.assert_allclose(qdd, 0.0, atol=1e-15)
    prev = None
    for k in range(0, 40001, 250):
        t = k * 1e-3
        q, qd, qdd = traj(t)
        p, v, a = path(t)
        np.testing.assert_allclose(model.ee_position(q), p, atol=1e-12)
        np.testing.assert_allclose(model.ee_jacobian(q) @ qd, v, atol=1e-12)
        acc = model.ee_jacobian(q) @ qdd + model.ee_jacobian_dot(q, qd) @ qd
        np.testing.assert_allclose(acc, a, atol=1e-12)
        if prev is not None:
            assert np.all(np.abs(q - prev) < 0.5), "IK jumped branches"
        prev = q


def test_joint_velocity_is_the_derivative_of_joint_position() -> None:
    model = AnalyticModel()
    traj = JointTrajectory(model, EllipsePath(), Q_HOME)
    dt = 1e-3
    qs, qds = [], []
    for k in range(3000):
        q, qd, _ = traj(k * dt)
        qs.append(q)
        qds.append(qd)
    qs, qds = np.array(qs), np.array(qds)
    np.testing.assert_allclose((qs[2:] - qs[:-2]) / (2 * dt), qds[1:-1], atol=1e-5)


def test_unreachable_point_names_time_and_point() -> None:
    far = EllipsePath(center_m=(0.0, 0.5, 0.7), amplitude_m=(0.6, 0.2, 1.0))
    with pytest.raises(TrajectoryError, match="path starts at"):
        JointTrajectory(AnalyticModel(), far, Q_HOME)

    class Outward:
        def __call__(self, t: float):
            return np.array([0.0, 0.5 + 0.3 * t, 0.9]), np.array([0.0, 0.3, 0.0]), np.zeros(3)

    traj = JointTrajectory(AnalyticModel(), Outward(), Q_HOME)
    with pytest.raises(TrajectoryError, match=r"p\(\d\.\d{3} s\) = \[0\.0, 0\.\d+, 0\.9\] m is (out of|singular)"):
        traj.check(3.0)


def test_singular_point_is_reported() -> None:
    """Straight above the base axis the shoulder is singular (R = 0)."""

    class Up:
        def __call__(self, t: float):
            s = min(t, 1.0)
            return np.array([0.0, 0.5 * (1 - s), 0.9]), np.array([0.0, -0.5 if t < 1 else 0.0, 0.0]), np.zeros(3)

    traj = JointTrajectory(AnalyticModel(), Up(), Q_HOME)
    with pytest.raises(TrajectoryError, match="singular"):
        traj.check(1.5)


def test_non_elbow_structure_is_rejected() -> None:
    with pytest.raises(InvalidParameterError, match="closed-form IK needs an elbow arm"):
        JointTrajectory(AnalyticModel(ArmParams(dh_alpha=(0.3, 0.0, 0.0))), HoldPath(), Q_HOME)


def test_controller_is_eq_4_1() -> None:
    model = AnalyticModel()
    ctrl = ComputedTorqueController(model, ControllerGains(kp=80.0, kd=15.0))
    rng = np.random.default_rng(2)
    for _ in range(10):
        q, qd, q_d, qd_d, qdd_d = (rng.uniform(-2, 2, 3) for _ in range(5))
        v = qdd_d + 80.0 * (q_d - q) + 15.0 * (qd_d - qd)
        expected = model.mass_matrix(q) @ v + model.coriolis_matrix(q, qd) @ qd + model.gravity(q) + model.friction(qd)
        np.testing.assert_allclose(ctrl(q, qd, q_d, qd_d, qdd_d), expected, atol=1e-10)


def test_gains_default_to_the_papers_and_reject_bad_values() -> None:
    assert ControllerGains() == ControllerGains(kp=80.0, kd=15.0)
    with pytest.raises(InvalidParameterError, match=r"ControllerGains\.kp must be > 0, got -1"):
        ControllerGains(kp=-1.0)
    with pytest.raises(InvalidParameterError, match=r"ControllerGains\.kd must be finite"):
        ControllerGains(kd=float("nan"))
