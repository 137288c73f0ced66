"""The MJCF model, in the style of MuJoCo Menagerie's model tests."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from detector import MODEL_PATH, ArmParams, ModelFileError, load_model, to_mjcf


def test_checked_in_model_is_the_generated_one() -> None:
    assert MODEL_PATH.read_text() == to_mjcf(ArmParams()), (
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
    for _ in range(round(1.0 / model.opt.timestep)):
        data.ctrl[:] = rng.uniform(-20.0, 20.0, model.nu)
        mujoco.mj_step(model, data)
    assert [int(w.number) for w in data.warning] == [0] * len(data.warning)
    assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))


def test_every_element_is_named() -> None:
    model = load_model(MODEL_PATH)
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
