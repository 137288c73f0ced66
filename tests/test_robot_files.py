"""A user's robot file simulated as it describes itself, and checked against MuJoCo and Pinocchio reading it.

The files are the project's own (``tests/models/``), written the way MuJoCo Menagerie writes arms: armature,
damping and friction loss, position and motor actuators with forcerange and gear, a two-finger hand with its
equality and tendon, a hinge linkage gripper, a 2 ms implicitfast step; and a URDF with mimic fingers.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest

import detector
from detector.cli.commands import main
from detector.control.controller import ControllerGains
from detector.control.tracking import TrackingBounds
from detector.episode.run import run_episode
from detector.evaluation.file_check import file_agreement
from detector.evaluation.reference import agreement, random_states
from detector.exceptions import ConfigError, ModelFileError, TrackingError
from detector.io.scenario import load_scenario, parse_scenario
from detector.robot.mjcf_file import load_mjcf, simulation_model
from detector.robot.registry import RobotChoice, load_robot
from detector.robot.urdf import load_urdf

MODELS = Path(__file__).parent / "models"
HAND = MODELS / "arm4_hand.xml"
LINKAGE = MODELS / "arm3_linkage.xml"
WRIST = MODELS / "light_wrist.xml"
FINGERS = MODELS / "arm3_fingers.urdf"
ATOL_NM = 1e-9


def _scenario(robot: str | dict, **top) -> object:
    return parse_scenario({"robot": robot, **top}, "<test>", "t")


# ---------------------------------------------------------------- what the file says is simulated
def test_the_simulated_arm_is_the_file_with_its_gripper_locked() -> None:
    """The arm's joints, armature, damping, friction loss, ranges, effort limits (forcerange x gear),
    timestep and integrator are the file's; the hand's slides are locked at the home keyframe and the notes
    say so; the simulated model has no tendon, equality or finger joint left, and keeps the collision geoms."""
    arm = load_mjcf(HAND, tool_site="tcp")
    assert [j.name for j in arm.joints] == ["j1", "j2", "j3", "j4"]
    np.testing.assert_allclose(arm.armature, [0.1, 0.2, 0.1, 0.02], atol=0)
    np.testing.assert_allclose(arm.viscous_friction, [1.0, 1.0, 1.0, 1.0], atol=0)
    np.testing.assert_allclose(arm.coulomb_friction, [0.2, 0.2, 0.2, 0.05], atol=0)
    np.testing.assert_allclose(arm.effort_limits, [100.0, 40.0, 20.0, 5.0], atol=0)  # a1: gear 2 x 50
    np.testing.assert_allclose(arm.q_home, [0.0, 0.6, -1.2, 0.3], atol=0)
    assert dict(arm.model_file.locked) == {"finger_left": 0.02, "finger_right": 0.02}
    assert any("finger_left = 0.02" in note for note in arm.notes)
    assert any("1 tendon, 1 equality constraint, 1 actuator" in note for note in arm.notes)
    model, original = simulation_model(arm), mujoco.MjModel.from_xml_path(str(HAND))
    assert (model.nq, model.nu, model.ntendon, model.neq) == (4, 4, 0, 0)
    assert model.opt.timestep == 0.002 and model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    np.testing.assert_allclose(model.dof_armature, original.dof_armature[:4], atol=0)
    np.testing.assert_allclose(model.dof_frictionloss, original.dof_frictionloss[:4], atol=0)
    collide = lambda m: int(np.sum((m.geom_contype != 0) | (m.geom_conaffinity != 0)))  # noqa: E731
    assert collide(model) == collide(original) > 0
    np.testing.assert_allclose(model.actuator_ctrlrange[:, 1], [100.0, 40.0, 20.0, 5.0], atol=0)


def test_a_branching_gripper_linkage_is_locked_with_its_couplings() -> None:
    """Four hinges below the last link (two branches), a tendon, a connect and a joint equality: locked
    and deleted; the joints' effort limits come from actuatorfrcrange and forcerange x gear."""
    arm = load_robot(str(LINKAGE))
    assert arm.n == 3
    assert dict(arm.model_file.locked) == {"left_driver": 0.0, "left_tip": 0.0, "left_inner": 0.0, "right_driver": 0.0}
    np.testing.assert_allclose(arm.effort_limits, [60.0, 50.0, 20.0], atol=0)
    assert any("1 tendon, 2 equality constraints, 1 actuator" in note for note in arm.notes)


@pytest.mark.parametrize("path", [HAND, LINKAGE, WRIST, FINGERS], ids=lambda p: p.name)
def test_the_model_agrees_with_mujoco_and_pinocchio_reading_the_file_itself(path: Path) -> None:
    """Rigid body, armature and viscous friction to 1e-9 N m against both references on the user's own file
    (locked joints held), and against MuJoCo on the simulated model and Pinocchio on the generated MJCF."""
    arm = load_robot(RobotChoice(str(path), tool_frame="tcp" if path in (HAND, FINGERS) else None))
    own = file_agreement(arm, random_states(15, seed=4, joints=arm.n))
    assert own.worst < ATOL_NM, own.rows()
    assert agreement(arm, n_states=15, seed=4).worst < ATOL_NM


def test_the_friction_gap_is_reported_within_its_bound() -> None:
    """The model's f_c tanh(qd / w) against MuJoCo's friction loss constraint, at the same states: within
    the bound 2 f_c on every joint, and not zero where the file has friction loss."""
    arm = load_mjcf(HAND)
    gap = np.asarray(file_agreement(arm, random_states(15, seed=2, joints=arm.n)).friction_gap)
    fc = np.asarray(arm.coulomb_friction)
    assert np.all(gap <= 2.0 * fc + 1e-9) and gap.max() > 0.0


def test_pinocchio_is_no_reference_for_inertia_mujoco_takes_from_geoms(tmp_path: Path, capsys) -> None:
    """A moving body without <inertial> gets its geoms' inertia from MuJoCo, which Pinocchio's MJCF parser
    does not compute: the check names the body, holds the model to MuJoCo on the file, and passes."""
    inertial = '<inertial mass="0.4" pos="0 0 0.02" diaginertia="0.0005 0.0003 0.0005"/>'
    text = HAND.read_text().replace(inertial, "")
    assert text != HAND.read_text()
    path = tmp_path / "geoms.xml"
    path.write_text(text)
    arm = load_mjcf(path)
    own = file_agreement(arm, random_states(5, seed=1, joints=arm.n))
    assert own.pinocchio_unable.startswith("body 'hand' takes its inertia from its geoms")
    assert own.worst < ATOL_NM and np.isnan(own.inverse_dynamics_pinocchio)
    assert main(["check", "--robot", str(path), "--states", "5"]) == 0
    assert "not a reference: body 'hand'" in capsys.readouterr().out


def test_check_holds_the_file_and_prints_each_reference(capsys, monkeypatch) -> None:
    monkeypatch.chdir(HAND.parents[2])
    assert main(["check", "--robot", str(HAND), "--states", "10"]) == 0
    out = capsys.readouterr().out
    assert "reading the file itself (tests/models/arm4_hand.xml, 2 locked joint(s) held)" in out
    assert "vs pinocchio.rnea (buildModelFromMJCF)" in out and "friction, by construction not checked" in out
    assert out.rstrip().endswith("OK: all agree to 1e-9")


# ---------------------------------------------------------------- effort limits, friction, tracking
def test_the_command_never_exceeds_the_file_s_effort_limit() -> None:
    """A push the arm cannot resist: the applied torque (the command, clipped) never passes the file's
    limits, the time on them is counted, and the run fails in one line once a stretch lasts longer than its
    bound."""
    scenario = _scenario({"name": str(HAND), "tool_frame": "tcp"})
    strong = replace(scenario.episode.pushes[0], point="link4", duration_s=1.0, force_world=(200.0, 150.0, 100.0))
    bounds = TrackingBounds(max_saturation_s=0.05, allow=True)
    allowed = replace(scenario.episode, pushes=(strong,), duration_s=6.0, tracking=bounds)
    result = run_episode(allowed, scenario.detectors[:1])
    limits = np.asarray(load_mjcf(HAND).effort_limits)
    assert np.all(np.abs(result.tau) <= limits * (1 + 1e-12))
    assert np.all(
        np.abs(result.tau).max(axis=0)[np.asarray(result.arm_state.saturated_s) > 0]
        == limits[np.asarray(result.arm_state.saturated_s) > 0]
    )
    assert max(result.arm_state.longest_saturation_s) > 0.05
    assert "has been commanded its effort limit" in result.arm_state.failure
    with pytest.raises(
        TrackingError, match=r"^joint \d \(j\d\) has been commanded its effort limit of \d+ N m for 0.05 s"
    ):
        run_episode(replace(allowed, tracking=replace(bounds, allow=False)), scenario.detectors[:1])


def test_a_light_wrist_with_friction_loss_tracks_with_the_coulomb_feedforward() -> None:
    """1e-4 kg m^2 of link and 0.02 of armature, 1 N m of friction loss at 2 ms: fed forward, the Coulomb
    compensation tracks within 0.05 rad; fed back on the sensed velocity (eq. 4.1 read literally) the same
    wrist strays more than four times as far."""
    scenario = _scenario({"name": str(WRIST), "tool_frame": "tool"})
    base = replace(scenario.episode, pushes=(), duration_s=20.0, tracking=TrackingBounds(allow=True))
    errors = {}
    for source in ("desired", "sensed"):
        run = run_episode(replace(base, gains=ControllerGains(coulomb_from=source)), scenario.detectors[:1])
        errors[source] = run.arm_state.max_tracking_error_rad[1]
    assert errors["desired"] < 0.05 and errors["sensed"] > 4.0 * errors["desired"]


def test_damping_beyond_the_step_needs_the_viscous_term_fed_forward(tmp_path: Path) -> None:
    """The light wrist without armature or friction loss and with 1 N m s/rad of damping, which MuJoCo
    integrates implicitly: a step divides the torque by I + d dt = 21 I at 2 ms. The viscous term on the
    sensed velocity (eq. 4.1) cancels the damping and leaves the rest of the command on 21 times the inertia
    it was computed for; fed forward (docs/examples/viscous-desired.toml) the damping acts on the error."""
    text = WRIST.read_text().replace('armature="0.02" damping="0.05" frictionloss="1"', 'damping="1"')
    assert 'damping="1"/>' in text
    path = tmp_path / "damped_wrist.xml"
    path.write_text(text)
    example = load_scenario(Path(__file__).parents[1] / "docs" / "examples" / "viscous-desired.toml")
    assert example.episode.gains.viscous_from == "desired"
    scenario = _scenario({"name": str(path), "tool_frame": "tool"})
    base = replace(scenario.episode, pushes=(), duration_s=5.0, tracking=TrackingBounds(allow=True))
    errors = {}
    for source in ("desired", "sensed"):
        run = run_episode(replace(base, gains=replace(base.gains, viscous_from=source)), scenario.detectors[:1])
        errors[source] = run.arm_state.max_tracking_error_rad[1]
    assert errors["desired"] < 1e-3 and errors["sensed"] > 20.0 * errors["desired"]


def test_lost_tracking_is_a_failure_unless_the_scenario_allows_it(tmp_path: Path) -> None:
    """A bound below what the arm achieves: one line naming the joint, its bound and the time; exit 3
    and no output; with ``allow`` the run goes on and its summary says why it is no result."""
    scenario = tmp_path / "tight.toml"
    scenario.write_text(f'duration_s = 2.0\npushes = []\nrobot = "{HAND}"\n[tracking]\nmax_error_rad = 1e-5\n')
    out = tmp_path / "run"
    assert main(["run", str(scenario), "--no-recording", "--no-figures", "--out", str(out)]) == 3
    assert not out.exists()
    with pytest.raises(
        TrackingError, match=r"^the arm lost its path: joint \d \(j\d\) passed 1e-05 rad from it at t ="
    ):
        run_episode(load_scenario(scenario).episode, load_scenario(scenario).detectors[:1])
    scenario.write_text(scenario.read_text() + "allow = true\n")
    assert main(["run", str(scenario), "--no-recording", "--no-figures", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["tracking"]["failure"].startswith("the arm lost its path")
    assert summary["robot"]["simulated"] == "file" and summary["robot"]["integrator"] == "implicitfast"


def test_the_default_task_on_a_file_tracks_and_detects_both_pushes() -> None:
    """The arm4 file's default task: within its bound, both pushes caught and isolated to their links by
    the momentum observer and the adaptive residual, no false alarm, no command beyond a limit."""
    scenario = _scenario({"name": str(HAND), "tool_frame": "tcp"})
    specs = [d for d in scenario.detectors if d.name in ("momentum", "adaptive")]
    result = run_episode(scenario.episode, specs)
    assert result.arm_state.failure is None and result.arm_state.contact_s == 0.0
    for trace in result.detectors.values():
        m = trace.metrics
        assert m.false_alarms.count == 0
        assert all(p.detected and p.isolation_correct for p in m.pushes), [(p.link, p.isolated_link) for p in m.pushes]


# ---------------------------------------------------------------- refused in one line
_FIXED = '<fixed name="t"><joint joint="ja" coef="1"/><joint joint="jb" coef="1"/></fixed>'
_BODY_C = '<body name="c"><joint name="jc" axis="1 0 0"/><inertial mass="1" pos="0 0 0" diaginertia="1 1 1"/></body>'
_ARM = """<mujoco><worldbody><body name="a" pos="0 0 0.1"><joint name="ja" axis="0 0 1" {extra}/>
<inertial mass="1" pos="0 0 0.05" diaginertia="0.01 0.01 0.01"/>
<body name="b" pos="0 0 0.1" {body}><joint name="jb" type="{kind}" axis="0 1 0"/>
<inertial mass="1" pos="0 0 0.05" diaginertia="0.01 0.01 0.01"/>{inner}</body></body></worldbody>{tail}</mujoco>"""


@pytest.mark.parametrize(
    ("parts", "needle"),
    [
        ({"kind": "ball"}, "joint 'jb' of body 'b' is a ball joint"),
        ({"body": 'gravcomp="1"'}, "body 'b' has gravcomp=1"),
        ({"extra": 'stiffness="10"'}, "joint 'ja' has a spring (stiffness)"),
        ({"extra": 'ref="20"'}, "joint 'ja' has ref=0.349"),  # MJCF angles are degrees by default
        (
            {"tail": f"<tendon>{_FIXED}</tendon>"},
            "tendon 't' couples moving joints",
        ),
        (
            {"tail": '<equality><joint name="e" joint1="ja" joint2="jb"/></equality>'},
            "equality 'e' constrains the moving arm",
        ),
        (
            {
                "kind": "slide",
                "inner": _BODY_C,
            },
            "joint 'jb' is a slide and carries the joints ['jc']",
        ),
        ({"tail": '<option gravity="0 9.81 0"/>'}, "does not point along -z"),
        ({"tail": '<option><flag damper="disable"/></option>'}, '<flag damper="disable"/>'),
        ({"tail": '<option><flag frictionloss="disable"/></option>'}, '<flag frictionloss="disable"/>'),
        ({"tail": '<option density="1.2"/>'}, "<option density> = 1.2 gives the arm fluid forces"),
    ],
)
def test_what_cannot_be_honoured_is_refused_in_one_line(tmp_path: Path, parts: dict, needle: str, capsys) -> None:
    fields = {"extra": "", "body": "", "kind": "hinge", "inner": "", "tail": ""} | parts
    path = tmp_path / "arm.xml"
    path.write_text(_ARM.format(**fields))
    assert main(["check", "--robot", str(path), "--states", "2"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("\n") == 1, err
    assert needle in err and str(path) in err, err


def test_a_motor_s_ctrlrange_is_its_effort_limit_and_a_position_servo_s_is_not(tmp_path: Path) -> None:
    """A motor's force is gain x gear x ctrl with ctrl clipped to ctrlrange; a position servo's ctrlrange
    is a range of positions."""
    fields = {"extra": "", "body": "", "kind": "hinge", "inner": ""}
    tail = '<actuator><motor joint="ja" gear="50" ctrlrange="-1 1"/><position joint="jb" ctrlrange="-1 1"/></actuator>'
    path = tmp_path / "arm.xml"
    path.write_text(_ARM.format(**fields, tail=tail))
    arm = load_mjcf(path)
    assert arm.effort_limits == (50.0, np.inf)
    assert simulation_model(arm).actuator_ctrlrange[0].tolist() == [-50.0, 50.0]


def test_a_model_friction_other_than_the_file_s_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"key 'arm.viscous_friction': is the MJCF file's joint damping"):
        parse_scenario({"robot": str(HAND), "arm": {"viscous_friction": 5.0}}, "<test>", "t")


def test_a_locked_joint_outside_its_range_and_an_unknown_one_are_refused() -> None:
    with pytest.raises(ModelFileError, match=r"joint 'finger_left' is locked at 0.5, outside its range \[0, 0.04\]"):
        load_mjcf(HAND, locked={"finger_left": 0.5})
    with pytest.raises(ModelFileError, match="the locked joint 'nope' is not a joint of the file"):
        load_mjcf(HAND, locked={"nope": 0.0})
    with pytest.raises(ModelFileError, match=r"joint 'finger_joint1' is locked at 0.5, outside its range \[0, 0.04\]"):
        load_urdf(FINGERS, locked={"finger_joint1": 0.5})


def test_locking_a_joint_of_the_chain_adds_to_the_default_locks_and_keeps_the_home_pose_of_the_rest() -> None:
    arm = load_mjcf(HAND, locked={"j4": 0.1})
    assert [j.name for j in arm.joints] == ["j1", "j2", "j3"]
    assert dict(arm.model_file.locked) == {"finger_left": 0.02, "finger_right": 0.02, "j4": 0.1}
    np.testing.assert_allclose(arm.q_home, [0.0, 0.6, -1.2], atol=0)
    own = file_agreement(arm, random_states(5, seed=1, joints=arm.n))
    assert own.worst < ATOL_NM


_LINK = '<inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'
_URDF = (
    """<robot name="r"><link name="base"/>
<link name="a">"""
    + _LINK
    + """</link>
<link name="b">"""
    + _LINK
    + """</link>
<joint name="j1" type="{kind}"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/><limit {limit}/></joint>
<joint name="j2" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0 0 0.2"/><axis xyz="0 1 0"/>
<limit lower="-1" upper="1" effort="10" velocity="1"/>{mimic}</joint></robot>"""
)


@pytest.mark.parametrize(
    ("parts", "needle"),
    [
        ({"limit": 'lower="-1" upper="1" effort="lots" velocity="1"'}, "<limit effort='lots'> is not a number"),
        ({"limit": 'lower="1" upper="-1" effort="5" velocity="1"'}, "<limit lower=1 upper=-1> has its lower above"),
        ({"kind": "prismatic"}, "joint 'j1' is prismatic and carries the joints ['j2']"),
        ({"mimic": '<mimic joint="j1"/>'}, "<mimic joint='j1'> couples it to a joint that moves"),
    ],
)
def test_a_urdf_that_cannot_be_honoured_is_refused_in_one_line(tmp_path: Path, parts: dict, needle: str) -> None:
    fields = {"kind": "revolute", "limit": 'lower="-1" upper="1" effort="5" velocity="1"', "mimic": ""} | parts
    for name in ("arm.urdf", "arm.urdf.xml"):  # a URDF named .xml is read as a URDF
        path = tmp_path / name
        path.write_text(_URDF.format(**fields))
        with pytest.raises(ModelFileError) as err:
            load_robot(str(path))
        assert needle in str(err.value) and "\n" not in str(err.value), str(err.value)


@pytest.mark.parametrize(
    ("old", "new", "needle"),
    [
        ('<parent link="a"/>', '<parent link="ax"/>', "joint 'j2' names <parent link='ax'>, no link"),
        ('<link name="b">', '<link name="a">', "two <link> elements are named 'a'"),
        ('<child link="b"/>', '<child link="a"/>', "link 'a' is the child of two joints"),
        ('<joint name="j2"', "<joint", "a <joint> has no name"),
        ('<mass value="1"/>', '<mass value="-1"/>', "a mass of -1 kg"),
        ('ixx="0.01" iyy', 'ixx="0.05" iyy', "principal moments 0.01, 0.01, 0.05 kg m^2 are no body's"),
        ('effort="10"', 'effort="-10"', "<limit effort=-10> is negative"),
        ('<axis xyz="0 1 0"/>', '<axis xyz="0 0 0"/>', "<axis xyz='0 0 0'> has no direction"),
    ],
)
def test_a_malformed_urdf_tree_or_inertia_is_refused_in_one_line(tmp_path: Path, old: str, new: str, needle: str):
    text = _URDF.format(kind="revolute", limit='lower="-1" upper="1" effort="5" velocity="1"', mimic="")
    assert old in text
    path = tmp_path / "arm.urdf"
    path.write_text(text.replace(old, new))
    with pytest.raises(ModelFileError) as err:
        load_robot(str(path))
    assert needle in str(err.value) and "\n" not in str(err.value), str(err.value)


def test_a_urdf_keeps_its_mimic_fingers_locked_and_its_effort_limits() -> None:
    arm = load_robot(RobotChoice(str(FINGERS), tool_frame="tcp"))
    assert arm.n == 3 and dict(arm.model_file.locked) == {"finger_joint1": 0.0, "finger_joint2": 0.0}
    np.testing.assert_allclose(arm.effort_limits, [60.0, 40.0, 15.0], atol=0)
    assert arm.joints[2].limits == (-np.inf, np.inf)  # continuous


def test_robot_names_are_case_blind_and_numbered_once() -> None:
    assert load_robot("CHAIN7").name == load_robot("chain07").name == "chain7"


# ---------------------------------------------------------------- outputs of two robots
def test_default_outputs_carry_the_robot_and_a_thresholds_file_its_arm(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    common = ["--duration", "1", "--no-recording", "--no-figures"]
    assert main(["run", "--robot", "chain3", *common]) == 0
    assert main(["run", "--robot", str(HAND), *common]) == 0
    assert {p.name for p in (tmp_path / "runs").iterdir()} >= {
        "paper-collision-chain3",
        "paper-collision-arm4_hand.xml",
    }
    assert main(["calibrate", "--robot", "chain3", "--duration", "1"]) == 0
    thresholds = tmp_path / "runs" / "paper-collision-chain3-thresholds.toml"
    assert 'name = "chain3"' in thresholds.read_text() and "[robot]" in thresholds.read_text()
    with pytest.raises(ConfigError, match="was calibrated on the robot 'chain3'"):
        parse_scenario({"robot": "chain4", "thresholds": str(thresholds)}, "<test>", "t")


def test_the_recording_draws_the_file_s_geoms(tmp_path: Path) -> None:
    """Every geom of the file, in the frame of the link it moves with: the hand's box with the wrist."""
    import rerun as rr

    out = tmp_path / "run"
    assert main(["run", "--robot", str(HAND), "--duration", "1", "--no-figures", "--out", str(out)]) == 0
    summary = str(rr.chunk.RrdReader(out / "recording.rrd").store().summary()).splitlines()
    solid = ("/geom/", "/world/arm/base/")
    shapes = {
        line.split(" rows=", 1)[0]: line
        for line in summary
        if any(part in line for part in solid) and "Transform3D" not in line
    }
    model = simulation_model(load_mjcf(HAND))
    drawn = [g for g in range(model.ngeom) if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_PLANE]
    assert len(shapes) == len(drawn)
    hand = next(g for g in drawn if model.body(model.geom_bodyid[g]).name == "hand")
    assert "Boxes3D" in shapes[f"/world/arm/link4/geom/collision/{hand}"]


def test_load_robot_and_the_model_are_exported() -> None:
    arm = detector.load_robot(str(HAND))
    tau = detector.AnalyticModel(arm).inverse_dynamics(np.zeros(4), np.zeros(4), np.ones(4))
    assert tau.shape == (4,)


def test_a_sweep_marks_a_point_that_lost_its_path_failed(tmp_path: Path) -> None:
    """The light wrist without its armature loses its path (module docs/robots.md): a sweep's point on it
    is a failed row naming why, not a result."""
    from detector.sweep.run import SweepConfig, run_point, sweep_points

    bare = tmp_path / "bare_wrist.xml"
    bare.write_text(WRIST.read_text().replace(' armature="0.02"', ""))
    assert bare.read_text() != WRIST.read_text()
    config = SweepConfig(
        robot=str(bare),
        magnitudes=(5.0,),
        onsets=(1.0,),
        durations=(0.2,),
        duration_s=3.0,
        directions=SweepConfig().directions[:1],
    )
    rows = run_point(config.resolve_scenario(), config, sweep_points(config)[0])
    assert len(rows) == 1 and rows[0]["error"].startswith("TrackingError: the arm lost its path"), rows


def test_an_actuator_s_own_armature_moves_to_its_joint(tmp_path: Path) -> None:
    """MuJoCo 4 actuators may carry an armature (here from the file's default class, gear 2 on the
    shoulder): it belongs to the drive, so the joint gets gear^2 times it and the testbed's motors none;
    MuJoCo reading the file agrees."""
    if not hasattr(mujoco.MjModel, "actuator_armature"):
        pytest.skip("this MuJoCo has no actuator armature")
    text = WRIST.read_text().replace("<worldbody>", '<default><motor armature="0.3"/></default>\n  <worldbody>')
    text = text.replace('<motor joint="shoulder"', '<motor joint="shoulder" gear="2"')
    path = tmp_path / "drives.xml"
    path.write_text(text.replace('forcerange="-30 30"', 'forcerange="-15 15"'))
    arm = load_mjcf(path)
    np.testing.assert_allclose(arm.armature, [0.1 + 4 * 0.3, 0.02 + 0.3], atol=1e-12)
    np.testing.assert_allclose(arm.effort_limits, [30.0, 5.0], atol=0)
    np.testing.assert_allclose(simulation_model(arm).actuator_armature, 0.0, atol=0)
    assert file_agreement(arm, random_states(5, seed=3, joints=arm.n)).worst < ATOL_NM
