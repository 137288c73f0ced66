"""The analytic model against MuJoCo and Pinocchio on the same MJCF, and against its own derivatives.

Seeded random states with |q| <= pi, |qd| <= 3 rad/s, |qdd| <= 10 rad/s^2, on the paper's arm, two other
3R arms (``conftest.ARMS``) and seeded random DH chains of 1, 2, 6 and 7 joints, each generating its own MJCF.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ARMS

from detector import AnalyticModel, ArmParams, random_chain
from detector.evaluation.reference import MujocoReference, PinocchioReference, agreement, random_states

TORQUE_ATOL = 1e-9  # N m
N_STATES = 25
ALL_ARMS = {**ARMS, **{f"chain{n}": random_chain(n, seed=n) for n in (1, 2, 6, 7)}}


@pytest.fixture(params=list(ALL_ARMS), ids=list(ALL_ARMS))
def arm(request: pytest.FixtureRequest) -> ArmParams:
    return ALL_ARMS[request.param]


@pytest.fixture
def setup(arm: ArmParams) -> tuple[AnalyticModel, MujocoReference, PinocchioReference]:
    return AnalyticModel(arm), MujocoReference(arm), PinocchioReference(arm)


@pytest.fixture
def states(arm: ArmParams) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    return random_states(N_STATES, seed=7, joints=arm.n)


def test_inverse_dynamics_matches_mujoco_and_pinocchio(setup, states) -> None:
    model, mj, pn = setup
    for q, qd, qdd in states:
        tau = model.inverse_dynamics(q, qd, qdd)
        np.testing.assert_allclose(tau, mj.inverse_dynamics(q, qd, qdd), atol=TORQUE_ATOL, rtol=0)
        np.testing.assert_allclose(tau, pn.inverse_dynamics(q, qd, qdd), atol=TORQUE_ATOL, rtol=0)


def test_mass_matrix_matches_fullM_and_crba(setup, states) -> None:
    model, mj, pn = setup
    for q, _, _ in states:
        m = model.mass_matrix(q)
        np.testing.assert_allclose(m, mj.mass_matrix(q), atol=1e-12, rtol=0)
        np.testing.assert_allclose(m, pn.mass_matrix(q), atol=1e-12, rtol=0)
        np.testing.assert_allclose(m, m.T, atol=0)
        assert np.linalg.eigvalsh(m).min() > 0


def test_gravity_and_coriolis_match_qfrc_bias(setup, states) -> None:
    model, mj, _ = setup
    for q, qd, _ in states:
        np.testing.assert_allclose(model.gravity(q), mj.bias(q, np.zeros(model.n)), atol=TORQUE_ATOL, rtol=0)
        bias = model.coriolis_matrix(q, qd) @ qd + model.gravity(q)
        np.testing.assert_allclose(bias, mj.bias(q, qd), atol=TORQUE_ATOL, rtol=0)


def test_coriolis_matrix_matches_pinocchio(setup, states) -> None:
    model, _, pn = setup
    for q, qd, _ in states:
        np.testing.assert_allclose(model.coriolis_matrix(q, qd), pn.coriolis_matrix(q, qd), atol=1e-12, rtol=0)


def test_mdot_minus_2c_is_skew_symmetric(setup, states) -> None:
    """Eq. 3.1, with M_dot = dM/dq . qd by central differences."""
    model, _, _ = setup
    eps = 1e-6
    for q, qd, _ in states:
        m_dot = (model.mass_matrix(q + eps * qd) - model.mass_matrix(q - eps * qd)) / (2 * eps)
        s = m_dot - 2.0 * model.coriolis_matrix(q, qd)
        np.testing.assert_allclose(s, -s.T, atol=1e-7, rtol=0)


def test_friction_is_viscous(arm: ArmParams) -> None:
    qd = np.linspace(-1.0, 2.0, arm.n)
    np.testing.assert_allclose(AnalyticModel(arm).friction(qd), np.array(arm.viscous_friction) * qd, atol=0)


def test_coulomb_term_is_the_smooth_sign(arm: ArmParams) -> None:
    """``f_c tanh(qd / w)`` with w = 0.02 rad/s (written here, not read from the kernels) added to
    eq. 2.1's torque and to beta, nothing to p; its regressor columns reproduce it; a model without the
    term (the paper's) ignores the arm's f_c."""
    plain = AnalyticModel(arm)
    fc = np.linspace(0.2, 0.9, arm.n)
    dry = AnalyticModel(arm.description().with_friction(coulomb=tuple(fc)))
    viscous_only = AnalyticModel(arm.description().with_friction(coulomb=tuple(fc)), coulomb=False)
    qd = np.array([-0.05, 0.01, 0.3, -2.0, 0.0, 1e-3, 0.04])[: arm.n]  # across the smooth sign's width
    smooth = fc * np.tanh(qd / 0.02)
    for q, _, qdd in random_states(5, seed=11, joints=arm.n):
        np.testing.assert_allclose(
            dry.inverse_dynamics(q, qd, qdd) - plain.inverse_dynamics(q, qd, qdd), smooth, atol=1e-12
        )
        np.testing.assert_allclose(dry.beta(q, qd) - plain.beta(q, qd), smooth, atol=1e-12)
        np.testing.assert_allclose(dry.momentum(q, qd), plain.momentum(q, qd), atol=0)
        np.testing.assert_allclose(
            dry.regressor(q, qd, qdd) @ dry.parameters(), dry.inverse_dynamics(q, qd, qdd), atol=1e-10
        )
        np.testing.assert_allclose(dry.beta_regressor(q, qd) @ dry.parameters(), dry.beta(q, qd), atol=1e-10)
        np.testing.assert_allclose(
            viscous_only.inverse_dynamics(q, qd, qdd), plain.inverse_dynamics(q, qd, qdd), atol=0
        )
    np.testing.assert_allclose(dry.friction(qd) - plain.friction(qd), smooth, atol=1e-15)


@pytest.mark.parametrize("n", [1, 3, 7])
def test_armature_is_reflected_rotor_inertia(n: int) -> None:
    """I_a adds diag(I_a) to M, I_a qdd to tau and I_a qd to p, nothing to C, G or beta; its regressor
    columns reproduce it; MuJoCo and Pinocchio reading the generated MJCF (``armature``) agree."""
    plain = random_chain(n, seed=n).description()
    ia = tuple(float(v) for v in np.linspace(0.05, 0.4, n))
    arm = plain.with_armature(ia)
    model, bare = AnalyticModel(arm), AnalyticModel(plain)
    assert model.armature and not bare.armature
    assert not AnalyticModel(arm, armature=False).armature
    mj, pn = MujocoReference(arm), PinocchioReference(arm)
    x = model.parameters()
    for q, qd, qdd in random_states(8, seed=5, joints=n):
        np.testing.assert_allclose(model.mass_matrix(q) - bare.mass_matrix(q), np.diag(ia), atol=1e-12)
        np.testing.assert_allclose(
            model.inverse_dynamics(q, qd, qdd) - bare.inverse_dynamics(q, qd, qdd), np.array(ia) * qdd, atol=1e-12
        )
        np.testing.assert_allclose(model.momentum(q, qd) - bare.momentum(q, qd), np.array(ia) * qd, atol=1e-12)
        np.testing.assert_allclose(model.beta(q, qd), bare.beta(q, qd), atol=1e-12)
        np.testing.assert_allclose(model.coriolis_matrix(q, qd), bare.coriolis_matrix(q, qd), atol=1e-12)
        tau = model.inverse_dynamics(q, qd, qdd)
        np.testing.assert_allclose(tau, mj.inverse_dynamics(q, qd, qdd), atol=TORQUE_ATOL, rtol=0)
        np.testing.assert_allclose(tau, pn.inverse_dynamics(q, qd, qdd), atol=TORQUE_ATOL, rtol=0)
        np.testing.assert_allclose(model.mass_matrix(q), mj.mass_matrix(q), atol=1e-12, rtol=0)
        np.testing.assert_allclose(model.mass_matrix(q), pn.mass_matrix(q), atol=1e-12, rtol=0)
        np.testing.assert_allclose(model.regressor(q, qd, qdd) @ x, tau, atol=1e-10)
        np.testing.assert_allclose(model.momentum_regressor(q, qd) @ x, model.momentum(q, qd), atol=1e-10)
        np.testing.assert_allclose(
            model.standard_regressor(q, qd, qdd), pn.standard_regressor(q, qd, qdd), atol=1e-10, rtol=0
        )


def test_regressor_times_parameters_is_inverse_dynamics(setup, states) -> None:
    model, mj, _ = setup
    x = model.parameters()
    for q, qd, qdd in states:
        np.testing.assert_allclose(model.regressor(q, qd, qdd) @ x, mj.inverse_dynamics(q, qd, qdd), atol=TORQUE_ATOL)
        np.testing.assert_allclose(
            model.standard_regressor(q, qd, qdd) @ model.standard_parameters(),
            model.inverse_dynamics(q, qd, qdd),
            atol=TORQUE_ATOL,
        )


def test_momentum_regressor(setup, states) -> None:
    model, mj, _ = setup
    x = model.parameters()
    for q, qd, _ in states:
        p = mj.mass_matrix(q) @ qd
        np.testing.assert_allclose(model.momentum_regressor(q, qd) @ x, p, atol=1e-12)
        np.testing.assert_allclose(model.momentum(q, qd), p, atol=1e-12)


def test_beta_regressor_against_kinetic_energy_gradient(setup, states) -> None:
    """beta = G + f_v qd - C^T qd with C^T qd = dT/dq, T = qd^T M(q) qd / 2 differentiated numerically."""
    model, mj, _ = setup
    x = model.parameters()
    eps = 1e-6
    for q, qd, _ in states:
        grad_t = np.array(
            [
                (qd @ mj.mass_matrix(q + eps * e) @ qd - qd @ mj.mass_matrix(q - eps * e) @ qd) / (4 * eps)
                for e in np.eye(model.n)
            ]
        )
        expected = mj.bias(q, np.zeros(model.n)) + model.friction(qd) - grad_t
        np.testing.assert_allclose(model.beta_regressor(q, qd) @ x, expected, atol=1e-6)
        np.testing.assert_allclose(
            model.beta(q, qd),
            model.gravity(q) + model.friction(qd) - model.coriolis_matrix(q, qd).T @ qd,
            atol=1e-12,
        )


def test_momentum_balance_closes(setup, states) -> None:
    """p_dot = tau - beta (eq. 3.3, tau_ext = 0): d/dt(M qd) by differences along a state's motion."""
    model, _, _ = setup
    h = 1e-6
    for q, qd, qdd in states[:5]:
        p_dot = (
            model.momentum(q + h * qd + h**2 / 2 * qdd, qd + h * qdd)
            - model.momentum(q - h * qd + h**2 / 2 * qdd, qd - h * qdd)
        ) / (2 * h)
        np.testing.assert_allclose(p_dot, model.inverse_dynamics(q, qd, qdd) - model.beta(q, qd), atol=1e-6)


def test_base_columns_match_pinocchio_regressor(setup, states) -> None:
    """Base regressor = Pinocchio's computeJointTorqueRegressor at the kept columns (< 10n), friction =
    diag(qd) and the Coulomb columns diag(tanh(qd / w)) (w written here, not read from the kernels)."""
    model, _, pn = setup
    n_inertial = 10 * model.n
    # Pinocchio's joint frames are our body frames: the standard parameters must coincide.
    np.testing.assert_allclose(pn.standard_parameters(), model.standard_parameters()[:n_inertial], atol=1e-12)
    cols = np.array(model.base.columns)
    inertial = cols[cols < n_inertial]
    for q, qd, qdd in states:
        y_pin = pn.torque_regressor(q, qd, qdd)
        y = model.regressor(q, qd, qdd)
        np.testing.assert_allclose(y[:, : len(inertial)], y_pin[:, inertial], atol=1e-10)
        np.testing.assert_allclose(y[:, len(inertial) : len(inertial) + model.n], np.diag(qd), atol=0)
        np.testing.assert_allclose(y[:, len(inertial) + model.n :], np.diag(np.tanh(qd / 0.02)), atol=1e-15)
        # The grouping: Pinocchio's full regressor times its own parameters equals Y X.
        np.testing.assert_allclose(
            y_pin @ pn.standard_parameters() + model.friction(qd), y @ model.parameters(), atol=TORQUE_ATOL
        )


def test_regressor_support_holds_every_nonzero_entry(setup, states) -> None:
    """The support the detectors sum over (kernels.regressor_support) holds every entry of the standard
    regressors that can be non-zero: Pinocchio's torque regressor is zero off it (a link's parameters
    act on the joints up to it only), our three regressors exactly zero, and the support is not empty
    where they are not."""
    from detector.model import kernels

    model, _, pn = setup
    n, cols = model.n, np.arange(13 * model.n)
    support, count, rows = kernels.regressor_support(n, cols)
    inside = np.zeros((n, cols.size), dtype=bool)
    for j in range(n):
        inside[j, support[j, : count[j]]] = True
        assert np.all(np.diff(support[j, : count[j]]) > 0) and np.all(support[j, count[j] :] == -1)
    for b in range(cols.size):
        assert np.array_equal(np.flatnonzero(inside[:, b]), np.arange(rows[b, 0], rows[b, 1] + 1))
    seen = np.zeros_like(inside)
    for q, qd, qdd in states:
        assert np.all(np.abs(pn.torque_regressor(q, qd, qdd)[~inside[:, : 10 * n]]) < 1e-12)
        for y in (
            model.standard_regressor(q, qd, qdd),
            model.standard_momentum_regressor(q, qd),
            model.standard_beta_regressor(q, qd),
        ):
            assert np.all(y[~inside] == 0.0)
            seen |= y != 0.0
    # friction and armature columns: joint j's own row, the only one the support gives them
    assert np.array_equal(inside[:, 10 * n :], np.tile(np.eye(n, dtype=bool), 3))
    assert np.array_equal(seen[:, 10 * n :], inside[:, 10 * n :])


def test_regressor_kernels_write_every_entry(setup, states) -> None:
    """The detectors reuse their regressor buffers from sample to sample: each kernel writes every entry
    of its n x 13n output, whatever the buffer held (NaN here), the same values as into a zeroed one."""
    from detector.model import kernels

    model, _, _ = setup
    n = model.n
    rot, org, ch = np.zeros((n, 3, 3)), np.zeros((n, 3)), np.zeros((n, kernels.chain_rows(n), 6))
    buffers = {name: np.full((n, 13 * n), np.nan) for name in ("id", "momentum", "beta")}
    for q, qd, qdd in (tuple(np.ascontiguousarray(v, dtype=float) for v in state) for state in states[:3]):
        kernels.chain(model.kinematics, q, qd, rot, org, ch)
        kernels.id_regressor(ch, qd, qdd, buffers["id"])
        kernels.momentum_regressor(ch, qd, buffers["momentum"])
        kernels.beta_regressor(ch, qd, buffers["beta"])
        np.testing.assert_array_equal(buffers["id"], model.standard_regressor(q, qd, qdd))
        np.testing.assert_array_equal(buffers["momentum"], model.standard_momentum_regressor(q, qd))
        np.testing.assert_array_equal(buffers["beta"], model.standard_beta_regressor(q, qd))


def test_base_regressor_has_full_column_rank(arm: ArmParams) -> None:
    model = AnalyticModel(arm)
    sample = random_states(max(30, 4 * arm.n), seed=3, joints=arm.n)
    w = np.vstack([model.regressor(q, qd, qdd) for q, qd, qdd in sample])
    assert np.linalg.matrix_rank(w) == model.base.size
    w_std = np.vstack([model.standard_regressor(q, qd, qdd) for q, qd, qdd in sample])
    # A model without the armature term has no armature columns in its span (AnalyticModel(armature=False)).
    assert np.linalg.matrix_rank(w_std[:, : 12 * arm.n]) == model.base.size
    with_armature = AnalyticModel(arm, armature=True)
    assert np.linalg.matrix_rank(w_std) == with_armature.base.size >= model.base.size


def test_paper_arm_base_parameters() -> None:
    """The grouping of the paper's arm follows Khalil's rules with a_2 = 0.5 (values checked by hand)."""
    model = AnalyticModel(ArmParams())
    defs = dict(d.split(" = ") for d in model.base.definitions())
    # 15 inertial, 3 viscous and 3 Coulomb levels (each alone: tanh(qd_j / w) is in no other column's span);
    # the paper's viscous-only model has the 18 of before.
    assert model.base.size == 21 and model.base.names[-3:] == ("fc1", "fc2", "fc3")
    paper = AnalyticModel(ArmParams(), coulomb=False).base
    assert paper.size == 18 and paper.names == model.base.names[:18]
    assert defs["Izz1R"] == "Izz1 + Iyy2 + 0.25*m3 + Iyy3"
    assert defs["mx2R"] == "mx2 + 0.5*m3"
    assert defs["Ixx2R"] == "Ixx2 - Iyy2 - 0.25*m3"
    assert defs["Izz2R"] == "Izz2 + 0.25*m3"
    x = dict(zip(model.base.names, model.parameters(), strict=True))
    # Izz1 = 0.3; Iyy2 about its origin = 0.7/3 + 10 * 0.25^2; Iyy3 = 0.95/12 + 5 * 0.2^2.
    assert x["Izz1R"] == pytest.approx(0.3 + (0.7 / 3 + 0.625) + 1.25 + (0.95 / 12 + 0.2))
    assert x["mx2R"] == pytest.approx(10 * 0.25 + 0.5 * 5)
    assert x["mx3"] == pytest.approx(5 * 0.2)


def test_ee_kinematics_match_mujoco(setup, states) -> None:
    model, mj, _ = setup
    eps = 1e-7
    for q, qd, _ in states:
        np.testing.assert_allclose(model.ee_position(q), mj.ee_position(q), atol=1e-14)
        jac = model.ee_jacobian(q)
        np.testing.assert_allclose(jac, mj.ee_jacobian(q), atol=1e-14)
        fd = np.column_stack(
            [(model.ee_position(q + eps * e) - model.ee_position(q - eps * e)) / (2 * eps) for e in np.eye(model.n)]
        )
        np.testing.assert_allclose(jac, fd, atol=1e-8)
        np.testing.assert_allclose(model.ee_jacobians(np.stack([q, -q]))[0], jac, atol=1e-14)
        np.testing.assert_allclose(model.ee_jacobians(np.stack([q, -q]))[1], model.ee_jacobian(-q), atol=1e-14)
        np.testing.assert_allclose(model.ee_positions(np.stack([q, -q]))[1], mj.ee_position(-q), atol=1e-14)
        jac_dot_fd = (model.ee_jacobian(q + eps * qd) - model.ee_jacobian(q - eps * qd)) / (2 * eps)
        np.testing.assert_allclose(model.ee_jacobian_dot(q, qd), jac_dot_fd, atol=1e-7)


def test_every_contact_point_matches_mj_jacsite(setup, states) -> None:
    """point_position / point_jacobian of every named point against its MJCF site, J_dot by differences."""
    model, mj, _ = setup
    eps = 1e-7
    for point in (p.name for p in model.arm.points):
        for q, qd, _ in states[:8]:
            np.testing.assert_allclose(model.point_position(q, point), mj.point_position(q, point), atol=1e-14)
            jac = model.point_jacobian(q, point)
            np.testing.assert_allclose(jac, mj.point_jacobian(q, point), atol=1e-14)
            jac_dot_fd = (model.point_jacobian(q + eps * qd, point) - model.point_jacobian(q - eps * qd, point)) / (
                2 * eps
            )
            np.testing.assert_allclose(model.point_jacobian_dot(q, qd, point), jac_dot_fd, atol=1e-7)


def test_point_force_through_xfrc_is_jacobian_transpose(setup, states) -> None:
    """A force at a point written as xfrc_applied (force + (p - p_com) x F) gives J_c^T F (eq. 2.4)."""
    model, mj, _ = setup
    rng = np.random.default_rng(11)
    for point in (p.name for p in model.arm.points):
        for q, _, _ in states[:5]:
            force = rng.uniform(-30.0, 30.0, 3)
            generalized = mj.generalized_force_of_point_force(q, force, point)
            np.testing.assert_allclose(generalized, mj.point_jacobian(q, point).T @ force, atol=TORQUE_ATOL)
            np.testing.assert_allclose(generalized, model.point_jacobian(q, point).T @ force, atol=TORQUE_ATOL)


def test_agreement_summary_is_tight(arm: ArmParams) -> None:
    result = agreement(arm, n_states=10, seed=0)
    assert result.n_joints == arm.n
    for label, value, _ in result.torque_rows():
        assert value < TORQUE_ATOL, label
    assert result.max_torque > 1.0  # the sample exercises the model
