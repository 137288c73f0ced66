"""The MJCF model, in the style of MuJoCo Menagerie's model tests, and the simulator around it, for any n."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest
from conftest import ARMS

from detector import MODEL_PATH, ArmParams, InvalidParameterError, ModelFileError, load_model, random_chain, to_mjcf
from detector.model.dynamics import as_serial_arm
from detector.robot.description import LinkInertia
from detector.sim.changes import ArmChanges
from detector.sim.sensors import SensorConfig, Sensors
from detector.sim.simulator import Simulator, expected_sensors

ALL_ARMS = {**ARMS, **{f"chain{n}": random_chain(n, seed=n) for n in (1, 2, 6, 7)}}
# The repository's own file (the installed package may map detector.resources to another checkout).
REPO_MODEL = Path(__file__).resolve().parents[1] / "models" / "arm3r.xml"


@pytest.fixture(params=list(ALL_ARMS), ids=list(ALL_ARMS))
def arm(request: pytest.FixtureRequest) -> ArmParams:
    return ALL_ARMS[request.param]


def test_checked_in_model_is_the_generated_one() -> None:
    assert REPO_MODEL.read_text() == to_mjcf(ArmParams()), (
        "models/arm3r.xml drifted from to_mjcf(ArmParams()); regenerate it with "
        "python -c 'import detector; detector.MODEL_PATH.write_text(detector.to_mjcf())'"
    )


def test_checked_in_model_loads() -> None:
    model = load_model(MODEL_PATH)
    assert model.opt.timestep == 0.001
    np.testing.assert_array_equal(model.dof_damping, [2.0, 2.0, 2.0])


def test_compiles_and_steps_one_second_without_warnings(arm: ArmParams) -> None:
    model = load_model(arm)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    rng = np.random.default_rng(1)
    # Torques of the order of gravity's on each joint: the arm swings but nothing diverges.
    scale = 5.0 * (1.0 + np.arange(model.nu)[::-1])
    for _ in range(round(1.0 / model.opt.timestep)):
        data.ctrl[:] = rng.uniform(-scale, scale)
        mujoco.mj_step(model, data)
    assert [int(w.number) for w in data.warning] == [0] * len(data.warning)
    assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))


def test_every_element_is_named(arm: ArmParams) -> None:
    model = load_model(arm)
    groups = {
        mujoco.mjtObj.mjOBJ_BODY: range(1, model.nbody),  # body 0 is the world
        mujoco.mjtObj.mjOBJ_JOINT: range(model.njnt),
        mujoco.mjtObj.mjOBJ_GEOM: range(model.ngeom),
        mujoco.mjtObj.mjOBJ_SITE: range(model.nsite),
        mujoco.mjtObj.mjOBJ_ACTUATOR: range(model.nu),
        mujoco.mjtObj.mjOBJ_SENSOR: range(model.nsensor),
        mujoco.mjtObj.mjOBJ_KEY: range(model.nkey),
        mujoco.mjtObj.mjOBJ_LIGHT: range(model.nlight),
    }
    unnamed = [(obj.name, i) for obj, ids in groups.items() for i in ids if not mujoco.mj_id2name(model, obj, i)]
    assert unnamed == []
    n = arm.n
    assert (model.nq, model.nv, model.nu, model.nbody) == (n, n, n, n + 1)
    assert [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SENSOR, k) for k in range(model.nsensor)] == expected_sensors(
        n
    )
    sites = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SITE, k) for k in range(model.nsite)}
    assert sites == {"ee", *(f"link{i + 1}" for i in range(n))}


def test_the_mjcf_is_the_description(arm: ArmParams) -> None:
    """Placements, axes, inertias, damping and the home key read back from MuJoCo are the SerialArm's."""
    desc = as_serial_arm(arm)
    model = load_model(arm)
    data = mujoco.MjData(model)
    for i, (joint, link) in enumerate(zip(desc.joints, desc.links, strict=True)):
        np.testing.assert_allclose(model.body_pos[i + 1], joint.position, atol=0)
        np.testing.assert_allclose(model.jnt_axis[i], joint.axis, atol=1e-15)
        assert model.dof_damping[i] == joint.viscous_friction
        assert model.body_mass[i + 1] == link.mass
        np.testing.assert_allclose(model.body_ipos[i + 1], link.com, atol=1e-15)
        # MuJoCo keeps principal moments and axes: rebuild the full inertia about the centre of mass.
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.body_iquat[i + 1])
        rot = rot.reshape(3, 3)
        full = rot @ np.diag(model.body_inertia[i + 1]) @ rot.T
        np.testing.assert_allclose(full, link.inertia_com, atol=1e-12)
    mujoco.mj_resetDataKeyframe(model, data, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home"))
    np.testing.assert_allclose(data.qpos, desc.q_home, atol=0)
    assert model.opt.timestep == 0.001 and model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    assert model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_EULERDAMP
    assert model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT


def test_no_self_collision_and_unlimited_actuators() -> None:
    model = load_model(MODEL_PATH)
    assert np.all(model.geom_contype == 0) and np.all(model.geom_conaffinity == 0)
    assert not np.any(model.actuator_ctrllimited) and not np.any(model.actuator_forcelimited)
    assert not np.any(model.jnt_limited)


def test_home_keyframe_puts_the_ee_at_the_papers_start() -> None:
    model = load_model(MODEL_PATH)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home"))
    mujoco.mj_kinematics(model, data)
    np.testing.assert_allclose(data.qpos, [np.pi / 2, 0.0, np.pi / 2], atol=0)
    np.testing.assert_allclose(data.site("ee").xpos, [0.0, 0.5, 0.9], atol=1e-15)


def test_explicit_inertials_match_the_cylinders() -> None:
    model = load_model(MODEL_PATH)
    np.testing.assert_allclose(model.body_mass[1:], [15.0, 10.0, 5.0], atol=0)
    np.testing.assert_allclose(model.body_ipos[1:], [[0, 0, 0.25], [0.25, 0, 0], [0.2, 0, 0]], atol=1e-15)
    # Principal moments (MuJoCo diagonalises): link 1 along z, links 2 and 3 along x.
    np.testing.assert_allclose(np.sort(model.body_inertia[1]), np.sort([0.4625, 0.4625, 0.3]), atol=1e-14)
    np.testing.assert_allclose(np.sort(model.body_inertia[2]), np.sort([0.05, 0.7 / 3, 0.7 / 3]), atol=1e-14)


def test_missing_file_is_a_model_error(tmp_path) -> None:
    with pytest.raises(ModelFileError, match="does not exist"):
        load_model(tmp_path / "nope.xml")


def test_malformed_file_is_a_model_error(tmp_path) -> None:
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body>")
    with pytest.raises(ModelFileError, match=r"bad\.xml.*does not compile"):
        load_model(bad)


def test_model_without_ee_site_is_rejected(tmp_path) -> None:
    path = tmp_path / "no_ee.xml"
    path.write_text(to_mjcf().replace('<site name="ee"', '<site name="tip"'))
    with pytest.raises(ModelFileError, match="no site named 'ee'"):
        load_model(path)


def _limited(arm: ArmParams, low: float = -0.5, high: float = 0.5):
    desc = as_serial_arm(arm)
    return replace(desc, joints=tuple(replace(j, limits=(low, high)) for j in desc.joints))


def test_joint_ranges_are_stated_but_do_not_act_unless_asked() -> None:
    """A stop is an unmodelled force: by default the range is written (limited) and the constraint is off."""
    limited = _limited(ArmParams())
    text = to_mjcf(limited)
    assert 'limited="true" range="-0.5 0.5"' in text
    for act, expected_far in ((False, True), (True, False)):
        model = mujoco.MjModel.from_xml_string(to_mjcf(limited, joint_limits_act=act))
        assert np.all(model.jnt_limited) and np.all(model.jnt_range == [-0.5, 0.5])
        data = mujoco.MjData(model)
        data.qpos[:] = 0.0
        for _ in range(500):  # a steady torque drives joint 1 (vertical axis, no gravity) into its stop
            data.ctrl[:] = [20.0, 0.0, 0.0]
            mujoco.mj_step(model, data)
        assert (data.qpos[0] > 1.0) == expected_far
    # The paper's arm has no limits: no range, and the limit flag untouched.
    assert "range=" not in to_mjcf(ArmParams()) and 'limit="disable"' not in to_mjcf(ArmParams())


def test_a_model_of_another_size_or_layout_is_rejected(tmp_path) -> None:
    text = to_mjcf(random_chain(4, seed=4))
    swapped = text.replace('<jointvel name="joint1_vel"', '<jointvel name="tmp"')
    swapped = swapped.replace('<jointpos name="joint1_pos"', '<jointvel name="joint1_vel"').replace(
        '<jointvel name="tmp"', '<jointpos name="joint1_pos"'
    )
    path = tmp_path / "swapped.xml"
    path.write_text(swapped)
    with pytest.raises(ModelFileError, match="sensor 0 must be 'joint1_pos'"):
        load_model(path)
    no_motor = text.replace('<motor name="motor4" joint="joint4" gear="1"/>', "")
    path.write_text(no_motor.replace('<actuatorfrc name="motor4_torque" actuator="motor4"/>', ""))
    with pytest.raises(ModelFileError, match="nq=4 nv=4 nu=3"):
        load_model(path)


@pytest.mark.parametrize("n", [1, 7])
def test_simulator_for_any_n(n: int) -> None:
    arm = random_chain(n, seed=n)
    sim = Simulator(arm)
    assert sim.n == n and len(sim.q_sensor) == len(sim.qd_sensor) == len(sim.tau_sensor) == n
    sim.reset(np.array(arm.q_home))
    mujoco.mj_step1(sim.model, sim.data)
    np.testing.assert_allclose(sim.q_sensor, arm.q_home, atol=0)
    site = sim.site_id(f"link{n}")
    assert sim.model.site_bodyid[site] == sim.body_id(n)
    mujoco.mj_step2(sim.model, sim.data)
    np.testing.assert_allclose(sim.tau_sensor, 0.0, atol=0)
    sim.set_viscous_friction(0.7)
    np.testing.assert_allclose(sim.model.dof_damping, 0.7, atol=0)
    sim.set_coulomb_friction(tuple(0.1 * (i + 1) for i in range(n)))
    np.testing.assert_allclose(sim.model.dof_frictionloss, 0.1 * np.arange(1, n + 1), atol=1e-15)
    heavy = LinkInertia(mass=3.0, com=(0.1, 0.0, 0.0), inertia_com=((0.02, 0, 0), (0, 0.03, 0), (0, 0, 0.04)))
    sim.set_link_inertia(1, heavy)
    assert sim.model.body_mass[sim.body_id(1)] == 3.0
    np.testing.assert_allclose(sim.q_sensor, arm.q_home, atol=0)  # the state survives mj_setConst
    with pytest.raises(InvalidParameterError, match=rf"link {n + 1} is not one of the arm's links 1..{n}"):
        sim.body_id(n + 1)
    with pytest.raises(InvalidParameterError, match="no contact point 'elbow'"):
        sim.site_id("elbow")
    with pytest.raises(InvalidParameterError, match=rf"viscous_friction must have {n} entries"):
        sim.set_viscous_friction((1.0,) * (n + 1))


def test_arm_changes_broadcast_and_expand_for_any_n() -> None:
    one = ArmChanges(viscous_friction_rate=0.05, coulomb_friction=0.3)
    assert one.viscous_friction_rate == (0.05,) and one.coulomb_friction == (0.3,)
    assert one.per_joint(7).coulomb_friction == (0.3,) * 7
    chain = random_chain(7, seed=7)
    np.testing.assert_allclose(one.viscous_friction_at(chain, 10.0), np.array(chain.viscous_friction) + 0.5, atol=1e-15)
    three = ArmChanges(viscous_friction_rate=(0.05, 0.1, 0.0))
    assert three.viscous_friction_at(ArmParams(), 10.0) == pytest.approx((2.5, 3.0, 2.0))
    with pytest.raises(
        InvalidParameterError, match=r"ArmChanges\.viscous_friction_rate must have one entry per joint \(7\)"
    ):
        three.viscous_friction_at(chain, 1.0)
    with pytest.raises(
        InvalidParameterError, match=r"ArmChanges\.coulomb_friction must be a number or one per joint, got \[\]"
    ):
        ArmChanges(coulomb_friction=())


def test_arm_at_a_serial_arm_gets_the_payload_and_the_drift() -> None:
    changes = ArmChanges(payload_mass_kg=2.0, payload_at_s=1.0, viscous_friction_rate=0.1)
    desc = as_serial_arm(ArmParams())
    before, after = changes.arm_at(desc, 0.5), changes.arm_at(desc, 2.0)
    assert before.links[2].mass == 5.0 and after.links[2].mass == 7.0
    assert after.viscous_friction == pytest.approx((2.2, 2.2, 2.2))
    # The same as the ArmParams route through its payload field.
    np.testing.assert_allclose(
        after.standard_parameters(), as_serial_arm(changes.arm_at(ArmParams(), 2.0)).standard_parameters(), atol=1e-14
    )


def test_sensor_noise_is_3n_wide_and_the_3r_stream_is_unchanged() -> None:
    config = SensorConfig(position_noise_std=1e-3, velocity_noise_std=2e-3, torque_noise_std=0.5)
    std = np.repeat([1e-3, 2e-3, 0.5], 3)
    # The draws of the 3-joint arm before n was generic: standard_normal((rows, 9)) times the deviations.
    np.testing.assert_array_equal(
        Sensors(config, seed=4).noise(6), np.random.default_rng(4).standard_normal((6, 9)) * std
    )
    sensors = Sensors(config, seed=4, n=7)
    noise = sensors.noise(2000)
    assert noise.shape == (2000, 21)
    np.testing.assert_allclose(noise.std(axis=0), np.repeat([1e-3, 2e-3, 0.5], 7), rtol=0.1)
    with pytest.raises(InvalidParameterError, match=r"Sensors\.n must be a whole number >= 1"):
        Sensors(config, n=0)
