"""The desired motion and the computed-torque controller (paper sections 4.2, 4.4)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from detector import AnalyticModel, ArmParams, InvalidParameterError, TrajectoryError, random_chain
from detector.control.controller import ComputedTorqueController, ControllerGains
from detector.control.excitation import ExcitationTrajectory, FourierExcitation
from detector.control.motion import desired_motion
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


# ---------------------------------------------------------------- any n: numerical IK
def _small_ellipse(model: AnalyticModel, q0: np.ndarray) -> EllipsePath:
    """An ellipse of 8 x 5 x 5 cm through the end-effector of q0, one lap in 10 s (from rest)."""
    amplitude = (0.08, 0.05, 0.05)
    p0 = model.ee_position(q0)
    return EllipsePath(period_s=10.0, center_m=tuple(p0 - [0.0, 0.0, amplitude[2]]), amplitude_m=amplitude)


def test_dls_gives_the_closed_form_on_the_papers_arm() -> None:
    """On the elbow arm the numerical IK lands on the closed form's branch, to the IK tolerance."""
    model = AnalyticModel()
    t = np.arange(0.0, 6.0, 0.01)
    closed = JointTrajectory(model, EllipsePath(), Q_HOME, method="elbow").rows(t)
    numerical = JointTrajectory(model, EllipsePath(), Q_HOME, method="dls").rows(t)
    np.testing.assert_allclose(numerical, closed, atol=1e-9)


@pytest.mark.parametrize("n", [6, 7])
def test_dls_follows_the_path_on_a_generic_chain(n: int) -> None:
    arm = random_chain(n, seed=n)  # the registry's chain6, chain7
    model = AnalyticModel(arm)
    q0 = np.array(arm.q_home)
    path = _small_ellipse(model, q0)
    traj = desired_motion(model, path, q0)
    assert isinstance(traj, JointTrajectory) and traj.method == "dls"
    dt = 1e-3
    t = np.arange(3000) * dt
    rows = traj.rows(t)
    q, qd, qdd = rows[:, :n], rows[:, n : 2 * n], rows[:, 2 * n :]
    sample = path.sample(t)
    np.testing.assert_allclose(q[0], q0, atol=1e-9)
    np.testing.assert_allclose(model.ee_positions(q), sample[:, :3], atol=1e-9)
    jac = model.ee_jacobians(q)
    np.testing.assert_allclose(np.einsum("kij,kj->ki", jac, qd), sample[:, 3:6], atol=1e-10)
    for k in range(0, t.size, 500):  # the acceleration of the point, J qdd + J_dot qd = p_ddot
        acc = jac[k] @ qdd[k] + model.ee_jacobian_dot(q[k], qd[k]) @ qd[k]
        np.testing.assert_allclose(acc, sample[k, 6:], atol=1e-10)
    # One trajectory: q_d's rate is qd_d and qd_d's is qdd_d (redundant arm: no null-space drift).
    np.testing.assert_allclose((q[2:] - q[:-2]) / (2 * dt), qd[1:-1], atol=1e-5)
    np.testing.assert_allclose((qd[2:] - qd[:-2]) / (2 * dt), qdd[1:-1], atol=1e-4)
    # Minimum norm: qd_d has no component in the null space of J.
    for k in range(0, t.size, 500):
        null = np.linalg.svd(jac[k])[2][3:]
        np.testing.assert_allclose(null @ qd[k], 0.0, atol=1e-12)
    # Chunk by chunk gives the same rows as one call; one sample at a time too.
    traj.reset()
    chunks = np.vstack([traj.rows(t[:1234]), traj.rows(t[1234:])])
    np.testing.assert_allclose(chunks, rows, atol=1e-14)
    traj.reset()
    np.testing.assert_allclose(np.concatenate(traj(0.0)), rows[0], atol=1e-14)
    np.testing.assert_allclose(traj.ee_rows(t[:5]), sample[:5, :3], atol=0)


def test_dls_reports_what_it_cannot_do() -> None:
    model = AnalyticModel()

    class Outward:
        def __call__(self, t: float):
            return np.array([0.0, 0.5 + 0.3 * t, 0.9]), np.array([0.0, 0.3, 0.0]), np.zeros(3)

    class Up:
        def __call__(self, t: float):
            s = min(t, 1.0)
            return np.array([0.0, 0.5 * (1 - s), 0.9]), np.array([0.0, -0.5 if t < 1 else 0.0, 0.0]), np.zeros(3)

    with pytest.raises(TrajectoryError, match=r"p\(1\.030 s\) = \[0\.0, 0\.809, 0\.9\] m is out of the arm's reach"):
        JointTrajectory(model, Outward(), Q_HOME, method="dls").check(3.0)
    with pytest.raises(TrajectoryError, match=r"p\(1\.000 s\) = \[0\.0, 0\.0, 0\.9\] m is singular .* value of J = "):
        JointTrajectory(model, Up(), Q_HOME, method="dls").check(1.5)
    fast = JointTrajectory(model, EllipsePath(), Q_HOME, method="dls", max_iter=1)
    with pytest.raises(TrajectoryError, match=r"numerical IK did not converge in 1 iterations"):
        fast.check(1.0)


def test_a_non_finite_path_is_named() -> None:
    class Broken:
        def __call__(self, t: float):
            p = np.array([0.0, 0.5, 0.9]) if t < 0.5 else np.array([0.0, math.nan, 0.9])
            return p, np.zeros(3), np.zeros(3)

    for method in ("elbow", "dls"):
        with pytest.raises(TrajectoryError, match=r"path at 0\.500 s is not finite: p, p_dot, p_ddot = \[0\.0, nan"):
            JointTrajectory(AnalyticModel(), Broken(), Q_HOME, method=method).check(1.0)


def test_bad_trajectory_settings_name_the_setting() -> None:
    with pytest.raises(InvalidParameterError, match="closed-form IK needs an elbow arm"):
        JointTrajectory(AnalyticModel(ArmParams(dh_alpha=(0.3, 0.0, 0.0))), HoldPath(), Q_HOME, method="elbow")
    with pytest.raises(InvalidParameterError, match=r"method must be one of auto, elbow, dls, got 'newton'"):
        JointTrajectory(AnalyticModel(), HoldPath(), Q_HOME, method="newton")
    with pytest.raises(InvalidParameterError, match=r"JointTrajectory\.tol_m must be > 0, got 0"):
        JointTrajectory(AnalyticModel(), HoldPath(), Q_HOME, tol_m=0)
    with pytest.raises(InvalidParameterError, match=r"JointTrajectory\.q0 must have 3 entries"):
        JointTrajectory(AnalyticModel(), HoldPath(), np.zeros(7))
    with pytest.raises(InvalidParameterError, match=r"a desired motion must be a path .* got str"):
        desired_motion(AnalyticModel(), "ellipse", Q_HOME)


def test_a_non_elbow_arm_gets_the_numerical_ik() -> None:
    """Any other 3-joint structure: the same path through DLS, from q0's branch."""
    arm = ArmParams(dh_alpha=(0.3, 0.0, 0.0))
    model = AnalyticModel(arm)
    traj = JointTrajectory(model, HoldPath(tuple(model.ee_position(Q_HOME))), Q_HOME)
    assert traj.method == "dls"
    q, qd, qdd = traj(0.5)
    np.testing.assert_allclose(q, Q_HOME, atol=1e-9)
    np.testing.assert_allclose(np.concatenate([qd, qdd]), 0.0, atol=1e-12)


# ---------------------------------------------------------------- any n: joint-space excitation
def _limited_chain(n: int):
    """random_chain(n) with asymmetric position limits around q_home and velocity limits on every joint."""
    arm = random_chain(n, seed=n).description()
    joints = tuple(
        replace(j, limits=(q - 0.2 - 0.05 * i, q + 0.7), velocity_limit=0.3 + 0.1 * i)
        for i, (j, q) in enumerate(zip(arm.joints, arm.q_home, strict=True))
    )
    return replace(arm, joints=joints)


@pytest.mark.parametrize("n", [3, 7])
def test_fourier_excitation_starts_at_rest_and_has_analytic_derivatives(n: int) -> None:
    arm = ArmParams() if n == 3 else random_chain(n, seed=n)
    model = AnalyticModel(arm)
    q0 = np.array(arm.q_home)
    ex = FourierExcitation()
    traj = desired_motion(model, ex, q0)
    assert isinstance(traj, ExcitationTrajectory)
    q, qd, qdd = traj(0.0)
    np.testing.assert_allclose(q, q0, atol=1e-15)
    np.testing.assert_allclose(np.concatenate([qd, qdd]), 0.0, atol=1e-15)
    h = 1e-5
    for t in [0.3, 2.9, 7.7, 31.4]:
        before, now, after = (np.asarray(traj.rows(np.array([t + s]))[0]) for s in (-h, 0.0, h))
        np.testing.assert_allclose((after[: 2 * n] - before[: 2 * n]) / (2 * h), now[n:], atol=1e-7)
    # Periodic with 1 / f, and each unlimited joint's largest excursion is amplitude_rad.
    t = np.linspace(0.0, ex.period_s, 4001)
    one, two = traj.rows(t), traj.rows(t + ex.period_s)
    np.testing.assert_allclose(two, one, atol=1e-12)
    np.testing.assert_allclose(np.abs(one[:, :n] - q0).max(axis=0), ex.amplitude_rad, rtol=1e-3)
    np.testing.assert_allclose(traj.ee_rows(t[:3]), model.ee_positions(one[:3, :n]), atol=0)
    traj.check(40.0)


def test_fourier_excitation_stays_inside_the_joint_limits() -> None:
    arm = _limited_chain(7)
    model = AnalyticModel(arm)
    q0 = np.array(arm.q_home)
    ex = FourierExcitation(harmonics=6, seed=3)
    traj = ExcitationTrajectory(model, ex, q0)
    rows = traj.rows(np.arange(0.0, 40.0, 1e-3))
    lo, hi = traj.limits[:, 0], traj.limits[:, 1]
    q, qd = rows[:, :7], np.abs(rows[:, 7:14])
    f = ex.limit_fraction
    assert np.all((q > lo) & (q < hi) & (qd < traj.velocity_limits))
    # limit_fraction of the way to each limit, up to the ~1e-4 of sampling the peak on a grid
    assert np.all(q - q0 <= 1.0001 * f * (hi - q0)) and np.all(q0 - q <= 1.0001 * f * (q0 - lo))
    assert np.all(qd <= 1.0001 * f * traj.velocity_limits)
    # Each joint meets one of its bounds: the amplitude, a side of its range or its speed limit.
    reach = np.max(
        [
            np.abs(q - q0).max(axis=0) / ex.amplitude_rad,
            (q - q0).max(axis=0) / (f * (hi - q0)),
            (q0 - q).max(axis=0) / (f * (q0 - lo)),
            qd.max(axis=0) / (f * traj.velocity_limits),
        ],
        axis=0,
    )
    np.testing.assert_allclose(reach, 1.0, atol=1e-3)
    traj.check(40.0)


def test_fourier_excitation_rejects_bad_settings() -> None:
    with pytest.raises(InvalidParameterError, match=r"FourierExcitation\.harmonics must be >= 2 .* got 1"):
        FourierExcitation(harmonics=1)
    with pytest.raises(InvalidParameterError, match=r"FourierExcitation\.limit_fraction must be <= 0\.99, got 1\.5"):
        FourierExcitation(limit_fraction=1.5)
    with pytest.raises(InvalidParameterError, match=r"FourierExcitation\.base_frequency_hz must be > 0, got 0"):
        FourierExcitation(base_frequency_hz=0)
    arm = _limited_chain(3)
    q0 = np.array(arm.q_home) + np.array([0.0, 1.0, 0.0])
    with pytest.raises(TrajectoryError, match=r"q0\[1\] = .* rad is outside joint2's limits"):
        ExcitationTrajectory(AnalyticModel(arm), FourierExcitation(), q0)


# ---------------------------------------------------------------- the computed torque, any n
@pytest.mark.parametrize("n", [3, 7])
def test_computed_torque_is_the_inverse_dynamics_at_the_commanded_acceleration(n: int) -> None:
    model = AnalyticModel(ArmParams() if n == 3 else random_chain(n, seed=n))
    ctrl = ComputedTorqueController(model, ControllerGains(kp=50.0, kd=12.0))
    rng = np.random.default_rng(n)
    for _ in range(5):
        q, qd, q_d, qd_d, qdd_d = (rng.uniform(-2, 2, n) for _ in range(5))
        u = qdd_d + 50.0 * (q_d - q) + 12.0 * (qd_d - qd)
        tau = ctrl(q, qd, q_d, qd_d, qdd_d)
        np.testing.assert_allclose(ctrl.commanded_acceleration, u, atol=1e-12)
        np.testing.assert_allclose(tau, model.inverse_dynamics(q, qd, u), atol=1e-12)
        expected = model.mass_matrix(q) @ u + model.coriolis_matrix(q, qd) @ qd + model.gravity(q) + model.friction(qd)
        np.testing.assert_allclose(tau, expected, atol=1e-10)


def test_computed_torque_on_the_exact_model_makes_the_error_a_damped_oscillator() -> None:
    """On its own model, eq. 4.1 leaves ``e'' + k_d e' + k_p e = 0`` (section 4.4): the closed-form response.

    The arm (7 joints, following a Fourier excitation) is the model's forward dynamics
    ``qdd = M^-1 (tau - C qd - G - tau_f)``, integrated by RK4; no MuJoCo.
    """
    n, kp, kd = 7, 80.0, 15.0
    arm = random_chain(n, seed=n)
    model = AnalyticModel(arm)
    ctrl = ComputedTorqueController(model, ControllerGains(kp=kp, kd=kd))
    traj = ExcitationTrajectory(model, FourierExcitation(), np.array(arm.q_home))
    e0 = np.linspace(-0.05, 0.05, n)

    def rate(t: float, x: np.ndarray) -> np.ndarray:
        q, qd = x[:n], x[n:]
        tau = ctrl(q, qd, *traj(t))
        qdd = np.linalg.solve(model.mass_matrix(q), tau - model.inverse_dynamics(q, qd, np.zeros(n)))
        return np.concatenate([qd, qdd])

    dt, steps = 2e-3, 500
    x = np.concatenate([np.array(arm.q_home) - e0, np.zeros(n)])  # q_d(0) - q(0) = e0, at rest
    for k in range(steps):
        t = k * dt
        k1 = rate(t, x)
        k2 = rate(t + dt / 2, x + dt / 2 * k1)
        k3 = rate(t + dt / 2, x + dt / 2 * k2)
        k4 = rate(t + dt, x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    t_end = steps * dt
    wn = math.sqrt(kp)
    zeta = kd / (2 * wn)
    wd = wn * math.sqrt(1 - zeta**2)
    e_theory = e0 * math.exp(-zeta * wn * t_end) * (math.cos(wd * t_end) + zeta * wn / wd * math.sin(wd * t_end))
    q_d, _, _ = traj(t_end)
    np.testing.assert_allclose(q_d - x[:n], e_theory, atol=1e-8)


def test_the_excitation_stays_inside_the_effort_limits() -> None:
    """The series is shrunk until the model's inverse dynamics along it stay within limit_fraction of each
    joint's effort limit; an arm that cannot even hold q0 is told so."""
    from dataclasses import replace

    from detector.control.excitation import ExcitationTrajectory, FourierExcitation
    from detector.robot.registry import load_robot

    arm = load_robot("chain7").description()
    free = ExcitationTrajectory(AnalyticModel(arm), FourierExcitation(), np.array(arm.q_home))
    limited_arm = replace(arm, joints=tuple(replace(j, effort_limit=165.0) for j in arm.joints))
    model = AnalyticModel(limited_arm)
    limited = ExcitationTrajectory(model, FourierExcitation(), np.array(arm.q_home))
    n, times = arm.n, np.arange(0.0, 10.0, 0.002)

    def peak(trajectory) -> np.ndarray:
        rows = trajectory.rows(times)
        return np.abs([model.inverse_dynamics(r[:n], r[n : 2 * n], r[2 * n :]) for r in rows]).max(axis=0)

    assert peak(free).max() > 0.9 * 165.0 * 1.01  # the unlimited motion would need more
    assert peak(limited).max() <= 0.9 * 165.0 * (1 + 1e-3)
    weak = replace(arm, joints=tuple(replace(j, effort_limit=5.0) for j in arm.joints))
    with pytest.raises(
        TrajectoryError, match=r"holding q0 still takes .* N m at joint\d, more than 0\.9 of its effort"
    ):
        ExcitationTrajectory(AnalyticModel(weak), FourierExcitation(), np.array(arm.q_home))
