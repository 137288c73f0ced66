"""The real arms of example-robot-data (UR5, Panda, xArm7): our parse of their URDFs and our dynamics.

The strong check: Pinocchio's own parser reads the ORIGINAL URDF (fixed joints merged by Pinocchio, the
Panda's finger joints removed by ``buildReducedModel`` at 0, as :func:`load_urdf` locks them) and its
``rnea`` / ``crba`` must give our AnalyticModel's torques and mass matrix; MuJoCo loads the MJCF we generate
from the parsed arm. Skipped when example-robot-data is not installed.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from detector.exceptions import ConfigError, InvalidParameterError, ModelFileError
from detector.model.dynamics import AnalyticModel
from detector.robot.description import SerialArm
from detector.robot.mjcf import to_mjcf
from detector.robot.mjcf_file import load_mjcf
from detector.robot.registry import DESCRIBED_ROBOTS, FRICTION, RobotChoice, load_robot, robots_directory
from detector.robot.urdf import load_urdf

ROBOTS_DIR = robots_directory()
needs_data = pytest.mark.skipif(
    ROBOTS_DIR is None, reason="example-robot-data is not installed (pip install 'collision-testbed[robots]')"
)
NAMES = list(DESCRIBED_ROBOTS)
ATOL_NM = 1e-9  # [N m] the bound; round-off is ~1e-13


def _pinocchio(name: str) -> tuple[pin.Model, pin.Data]:
    """Pinocchio's model of the original URDF, with the locked joints removed at their locked positions."""
    entry = DESCRIBED_ROBOTS[name]
    model = pin.buildModelFromUrdf(str(ROBOTS_DIR / entry.file))
    if entry.locked:
        q_ref = pin.neutral(model)
        for joint, value in entry.locked:
            q_ref[model.joints[model.getJointId(joint)].idx_q] = value
        model = pin.buildReducedModel(model, [model.getJointId(j) for j, _ in entry.locked], q_ref)
    return model, model.createData()


def _states(n: int, seed: int, count: int = 10):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield rng.uniform(-np.pi, np.pi, n), rng.uniform(-3.0, 3.0, n), rng.uniform(-10.0, 10.0, n)


@pytest.fixture(scope="module", params=NAMES)
def robot(request) -> tuple[str, SerialArm]:
    if ROBOTS_DIR is None:
        pytest.skip("example-robot-data is not installed (pip install 'collision-testbed[robots]')")
    return request.param, load_robot(request.param)


@needs_data
def test_dynamics_match_pinocchio_on_the_original_urdf(robot) -> None:
    name, arm = robot
    model = AnalyticModel(arm)
    pm, pd = _pinocchio(name)
    assert pm.nv == arm.n
    fv = np.array(arm.viscous_friction)  # Pinocchio's rnea has no friction; ours is the registry's table
    pm.armature[:] = arm.armature  # a URDF has no armature either: the table's, which rnea and crba add
    for q, qd, qdd in _states(arm.n, seed=13):
        np.testing.assert_allclose(
            model.inverse_dynamics(q, qd, qdd), pin.rnea(pm, pd, q, qd, qdd) + fv * qd, rtol=0, atol=ATOL_NM
        )
        m = pin.crba(pm, pd, q)
        np.testing.assert_allclose(model.mass_matrix(q), np.triu(m) + np.triu(m, 1).T, rtol=0, atol=ATOL_NM)


@needs_data
def test_end_effector_is_the_tool_frame_pinocchio_places(robot) -> None:
    name, arm = robot
    entry = DESCRIBED_ROBOTS[name]
    pm, pd = _pinocchio(name)
    frame = pm.getFrameId(entry.tool_frame) if entry.tool_frame else pm.getFrameId(arm.joints[-1].name)
    model = AnalyticModel(arm)
    for q, _, _ in _states(arm.n, seed=5, count=5):
        pin.framesForwardKinematics(pm, pd, q)
        np.testing.assert_allclose(model.point_position(q), pd.oMf[frame].translation, rtol=0, atol=1e-12)


@needs_data
def test_dynamics_match_mujoco_on_the_generated_mjcf(robot) -> None:
    from detector.evaluation.reference import MujocoReference

    _, arm = robot
    model, mj = AnalyticModel(arm), MujocoReference(arm)
    for q, qd, qdd in _states(arm.n, seed=17):
        np.testing.assert_allclose(
            model.inverse_dynamics(q, qd, qdd), mj.inverse_dynamics(q, qd, qdd), rtol=0, atol=ATOL_NM
        )
        np.testing.assert_allclose(model.mass_matrix(q), mj.mass_matrix(q), rtol=0, atol=ATOL_NM)
        for p in arm.points:
            np.testing.assert_allclose(model.point_jacobian(q, p.name), mj.point_jacobian(q, p.name), atol=1e-12)


@needs_data
def test_generated_mjcf_steps_a_second_without_warnings(robot) -> None:
    _, arm = robot
    m = mujoco.MjModel.from_xml_string(to_mjcf(arm))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    rng = np.random.default_rng(0)
    effort = np.array([j.effort_limit for j in arm.joints])
    for _ in range(round(1.0 / m.opt.timestep)):
        d.ctrl[:] = rng.uniform(-0.2, 0.2, m.nu) * effort
        mujoco.mj_step(m, d)
    assert all(w.number == 0 for w in d.warning), [w.number for w in d.warning]
    assert np.all(np.isfinite(d.qpos))


@needs_data
def test_contact_points_are_off_their_own_joint_axis(robot) -> None:
    """A push on a link's own axis cannot turn its joint: no residual could name that link."""
    _, arm = robot
    for k, joint in enumerate(arm.joints):
        p = np.asarray(arm.point(f"link{k + 1}").position)
        a = np.asarray(joint.axis)
        assert np.linalg.norm(p - (p @ a) * a) >= 0.05 - 1e-12


@needs_data
def test_meshes_are_resolved_to_installed_files(robot) -> None:
    _, arm = robot
    assert arm.meshes
    for mesh in arm.meshes:
        assert Path(mesh.path).is_file(), mesh.path
        assert -1 <= mesh.link < arm.n


@needs_data
def test_friction_is_the_registry_table_not_the_urdf_damping(robot) -> None:
    name, arm = robot
    np.testing.assert_allclose(arm.viscous_friction, FRICTION[name].viscous, rtol=0, atol=0)
    assert FRICTION[name].source


@needs_data
def test_panda_fingers_are_merged_into_the_hand() -> None:
    """The hand (0.73 kg), both fingers (0.015 kg each) and link 7 (0.735522 kg) are one body."""
    arm = load_robot("panda")
    np.testing.assert_allclose(arm.links[-1].mass, 0.735522 + 0.73 + 2 * 0.015, rtol=0, atol=1e-12)


@needs_data
def test_a_urdf_path_loads_like_the_name(tmp_path) -> None:
    arm = load_robot(str(ROBOTS_DIR / DESCRIBED_ROBOTS["xarm7"].file))
    assert arm.n == 7
    named = load_robot("xarm7")
    for a, b in zip(arm.links, named.links, strict=True):
        np.testing.assert_allclose(a.standard_parameters(), b.standard_parameters(), rtol=0, atol=0)


@needs_data
def test_an_mjcf_file_loads_back_to_the_same_dynamics(tmp_path) -> None:
    arm = load_robot("ur5")
    path = tmp_path / "ur5.xml"
    path.write_text(to_mjcf(arm))
    again = load_mjcf(path, tool_site="ee")
    a, b = AnalyticModel(arm), AnalyticModel(again)
    for q, qd, qdd in _states(arm.n, seed=3, count=5):
        np.testing.assert_allclose(a.inverse_dynamics(q, qd, qdd), b.inverse_dynamics(q, qd, qdd), atol=ATOL_NM)
        np.testing.assert_allclose(a.point_position(q), b.point_position(q), atol=1e-12)


def test_coulomb_friction_round_trips_through_the_mjcf(tmp_path) -> None:
    """A description's f_c is the MJCF's frictionloss, and load_mjcf reads it back."""
    from detector.robot.arm import ArmParams

    arm = ArmParams().description().with_friction(coulomb=(0.3, 0.2, 0.1))
    path = tmp_path / "dry.xml"
    path.write_text(to_mjcf(arm))
    assert load_mjcf(path).coulomb_friction == pytest.approx((0.3, 0.2, 0.1), abs=1e-12)
    model = mujoco.MjModel.from_xml_path(str(path))
    np.testing.assert_allclose(model.dof_frictionloss, [0.3, 0.2, 0.1], atol=1e-12)


def test_a_branching_urdf_is_refused_in_one_line(tmp_path) -> None:
    link = '<link name="{0}"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1"/></inertial></link>'
    joint = '<joint name="{0}" type="revolute"><parent link="{1}"/><child link="{2}"/><axis xyz="0 0 1"/></joint>'
    text = (
        '<robot name="y">'
        + "".join(link.format(n) for n in ("base", "a", "b"))
        + joint.format("j1", "base", "a")
        + joint.format("j2", "base", "b")
        + "</robot>"
    )
    path = tmp_path / "y.urdf"
    path.write_text(text)
    with pytest.raises(ModelFileError, match="not a serial arm: link 'base' carries the joints"):
        load_urdf(path)


def test_an_unknown_robot_names_the_choices() -> None:
    with pytest.raises(InvalidParameterError, match="ur5, panda, xarm7"):
        load_robot("ur6")


def test_missing_data_says_what_to_install(monkeypatch) -> None:
    from detector.robot import registry

    monkeypatch.setattr(registry, "robots_directory", lambda: None)
    with pytest.raises(InvalidParameterError, match=r"pip install 'collision-testbed\[robots\]'"):
        registry.load_robot("panda")


@needs_data
def test_model_error_and_changes_work_on_a_described_arm() -> None:
    from detector.io.scenario import with_model_error
    from detector.sim.changes import ArmChanges

    arm = load_robot("panda")
    wrong = with_model_error(arm, 0.3)
    np.testing.assert_allclose([li.mass for li in wrong.links], [1.3 * li.mass for li in arm.links], atol=1e-12)
    later = ArmChanges(payload_mass_kg=1.0, payload_at_s=1.0).arm_at(arm, 2.0)
    np.testing.assert_allclose(later.links[-1].mass, arm.links[-1].mass + 1.0, atol=1e-12)


@needs_data
def test_run_on_ur5_finishes(tmp_path) -> None:
    from detector.cli import main

    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        code = main(
            ["run", "--robot", "ur5", "--duration", "6", "--no-recording", "--no-figures", "--out", str(tmp_path)]
        )
    assert code == 0
    import json

    summary = json.loads((tmp_path / "summary.json").read_text())
    for name in ("momentum", "adaptive"):
        (push,) = summary["detectors"][name]["pushes"]  # the one at 4 s; the one at 33 s is left out
        assert push["detected"] and push["isolation_correct"], (name, push)


@pytest.fixture(scope="module")
def default_runs() -> dict:
    """Each robot's default task (40 s, both pushes), with the momentum observer and the adaptive residual."""
    if ROBOTS_DIR is None:
        pytest.skip("example-robot-data is not installed (pip install 'collision-testbed[robots]')")
    from detector.episode.run import run_episode
    from detector.io.scenario import builtin_scenarios

    runs = {}
    for name in NAMES:
        scenario = builtin_scenarios(name)["paper-collision"]
        detectors = [d for d in scenario.detectors if d.name in ("momentum", "adaptive")]
        runs[name] = run_episode(scenario.episode, detectors)
    return runs


@needs_data
@pytest.mark.parametrize("name", NAMES)
def test_the_middle_link_push_is_detected_and_isolated_to_its_link(default_runs, name: str) -> None:
    result = default_runs[name]
    for trace in result.detectors.values():
        push = trace.metrics.pushes[1]
        assert push.point.startswith("link") and push.link == -(-result.q.shape[1] // 2)
        assert push.detected and push.delay_ms < 30.0, (name, trace.spec.name, push)
        assert push.isolated_link == push.link, (name, trace.spec.name, push)
        assert trace.metrics.false_alarms.count == 0


@needs_data
@pytest.mark.parametrize("name", NAMES)
def test_the_last_link_push_is_detected(default_runs, name: str) -> None:
    """Detected by both on every arm, isolated to the last link and identified within 2 N there. The
    xArm7's link 7 (its flange, 1e-4 kg m^2 about its axis) holds against the push with the 0.1 kg m^2 of
    armature its table gives it (as Menagerie's xarm7.xml); without it, computed torque at kp = 80 spun the
    flange 2.5 rad in 0.1 s and isolation named link 6 (docs/robots.md)."""
    result = default_runs[name]
    n = result.q.shape[1]
    for trace in result.detectors.values():
        push = trace.metrics.pushes[0]
        assert push.link == n and push.detected and push.delay_ms < 10.0, (name, trace.spec.name, push)
        assert push.isolated_link == n, (name, trace.spec.name, push)
        # identified at the point it acts (linkN: the tool frame is on the last axis)
        assert push.force_estimate_error_isolated_N < 2.0, (name, trace.spec.name, push)


def test_identification_assumes_the_point_the_last_link_push_acts_at() -> None:
    """Where the end-effector is on the last joint's axis (a flange), pushes and identification use the
    last link's off-axis point; on the paper's arm, the end-effector."""
    from detector.evaluation.events import link_contact_point
    from detector.model.dynamics import as_serial_arm
    from detector.robot.arm import ArmParams

    assert link_contact_point(as_serial_arm(ArmParams()), 3) == "ee"
    if ROBOTS_DIR is not None:
        for name in NAMES:
            arm = load_robot(name)
            assert arm.last_link_point() == f"link{arm.n}" == link_contact_point(arm, arm.n)


@needs_data
def test_a_robot_table_locks_joints_and_sets_the_pose(tmp_path) -> None:
    from detector.io.scenario import parse_scenario

    q_home = [0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.7]
    plain = parse_scenario({"robot": "panda", "pushes": []})
    opened = parse_scenario(
        {
            "robot": {
                "name": "panda",
                "locked": {"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04},
                "q_home": q_home,
            },
            "pushes": [],
        }
    )
    np.testing.assert_allclose(opened.episode.arm.q_home, q_home)
    # Open fingers move the hand's centre of mass but not its mass.
    hand, plain_hand = opened.episode.arm.links[-1], plain.episode.arm.links[-1]
    assert hand.mass == pytest.approx(plain_hand.mass, abs=1e-12)
    assert not np.allclose(hand.inertia_com, plain_hand.inertia_com, atol=1e-6)
    # A file's path is relative to the scenario's directory.
    urdf = ROBOTS_DIR / DESCRIBED_ROBOTS["ur5"].file
    (tmp_path / "arm.urdf").write_text(urdf.read_text())
    scenario = parse_scenario({"robot": {"name": "arm.urdf", "tool_frame": "tool0"}}, base_dir=tmp_path)
    assert scenario.episode.arm.n == 6
    with pytest.raises(ConfigError, match=r"robot.*no joints to lock"):
        parse_scenario({"robot": {"name": "arm3r", "locked": {"j": 0.0}}})
    with pytest.raises(ConfigError, match=r"robot.name.*is required"):
        parse_scenario({"robot": {"locked": {}}})


@needs_data
def test_coulomb_friction_from_the_robot_table() -> None:
    from detector.io.scenario import parse_scenario

    scenario = parse_scenario({"robot": "panda", "changes": {"coulomb_friction": "robot"}})
    assert scenario.episode.changes.coulomb_friction == FRICTION["panda"].coulomb
    with pytest.raises(ConfigError, match=r"coulomb_friction.*'ur5' has none"):
        parse_scenario({"robot": "ur5", "changes": {"coulomb_friction": "robot"}})


@needs_data
def test_calibrated_thresholds_of_a_six_joint_robot_read_back(tmp_path) -> None:
    from detector.cli import main
    from detector.io.scenario import parse_scenario

    out = tmp_path / "t.toml"
    assert main(["calibrate", "--robot", "ur5", "--duration", "1", "--out", str(out)]) == 0
    scenario = parse_scenario({"robot": "ur5", "thresholds": str(out), "pushes": []})
    assert all(len(d.thresholds) == 6 for d in scenario.detectors)
    seven = parse_scenario({"robot": "panda", "thresholds": [1.0, 2, 3, 4, 5, 6, 7], "pushes": []})
    assert seven.detectors[0].thresholds == (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0)
    with pytest.raises(ConfigError, match=r"key .thresholds.: must have one entry per joint \(7\)"):
        parse_scenario({"robot": "panda", "thresholds": [1.0, 2.0, 3.0], "pushes": []})


@needs_data
def test_the_recording_draws_the_robots_meshes(tmp_path) -> None:
    import rerun as rr

    from detector.episode.run import EpisodeConfig, run_episode
    from detector.io.recording import write_recording

    arm = load_robot("panda")
    result = run_episode(EpisodeConfig(duration_s=0.2, arm=arm, controller_arm=arm, pushes=(), path=_excitation()), [])
    write_recording(result, tmp_path / "r.rrd", "panda")
    summary = str(rr.chunk.RrdReader(tmp_path / "r.rrd").store().summary())
    meshes = {line.split(" ", 1)[0] for line in summary.splitlines() if "Asset3D:blob" in line}
    assert "/world/arm/base/mesh0" in meshes and {f"/world/arm/link{i}/geom/mesh0" for i in range(1, 8)} <= meshes


def _excitation():
    from detector.control.excitation import FourierExcitation

    return FourierExcitation()


@needs_data
def test_a_robot_table_s_locks_add_to_the_robot_s_own_and_the_pose_follows() -> None:
    """Locking the Panda's wrist joint keeps its fingers locked too; the home pose, the friction table and
    its Coulomb levels follow the six joints left."""
    from detector.io.scenario import parse_scenario

    arm = load_robot(RobotChoice("panda", locked=(("panda_joint7", 0.5),)))
    assert arm.n == 6 and dict(arm.model_file.locked) == {
        "panda_finger_joint1": 0.0,
        "panda_finger_joint2": 0.0,
        "panda_joint7": 0.5,
    }
    np.testing.assert_allclose(arm.q_home, DESCRIBED_ROBOTS["panda"].q_home[:6], atol=0)
    np.testing.assert_allclose(arm.viscous_friction, FRICTION["panda"].viscous[:6], atol=0)
    table = {"robot": {"name": "panda", "locked": {"panda_joint7": 0.5}}, "changes": {"coulomb_friction": "robot"}}
    scenario = parse_scenario(table, "<test>", "t")
    np.testing.assert_allclose(scenario.episode.changes.coulomb_friction, FRICTION["panda"].coulomb[:6], atol=0)
