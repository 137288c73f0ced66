"""Unknown dynamics: payload, friction drift, Coulomb friction, model error and noise, fixed vs adaptive."""

from __future__ import annotations

import runpy
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest

from detector import AnalyticModel, ArmParams, ConfigError, InvalidParameterError, link_inertias
from detector.detectors import AdaptiveConfig, MomentumConfig, PaperConfig
from detector.episode.plan import Plan
from detector.episode.run import DetectorSpec, EpisodeConfig, _simulate, run_episode
from detector.evaluation.events import find_events
from detector.evaluation.metrics import recovery_time
from detector.evaluation.reference import random_states
from detector.io.scenario import SCENARIO_DIR, builtin_scenarios, load_scenario, parse_scenario, with_model_error
from detector.sim.changes import ArmChanges
from detector.sim.sensors import DEFAULT_NOISE
from detector.sim.simulator import Simulator

EXPERIMENTS = Path(__file__).resolve().parent.parent / "experiments"


def _inverse(sim: Simulator, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    sim.data.qpos[:], sim.data.qvel[:], sim.data.qacc[:] = q, qd, qdd
    mujoco.mj_inverse(sim.model, sim.data)
    return sim.data.qfrc_inverse.copy()


def test_payload_in_mujoco_matches_the_analytic_model_with_the_payload() -> None:
    arm = ArmParams()
    sim = Simulator(arm)
    sim.reset(np.array(arm.q_home))
    sim.data.ctrl[:] = (1.0, -2.0, 0.5)
    for _ in range(50):
        mujoco.mj_step(sim.model, sim.data)
    state = sim.data.qpos.copy(), sim.data.qvel.copy(), sim.data.time
    changes = ArmChanges(payload_mass_kg=2.0, payload_at_s=0.05)
    loaded = changes.arm_at(arm, 1.0)
    sim.set_link_inertia(3, link_inertias(loaded)[2])
    # mj_setConst resets qpos to qpos0: the state must have been restored around it.
    np.testing.assert_array_equal(sim.data.qpos, state[0])
    np.testing.assert_array_equal(sim.data.qvel, state[1])
    assert sim.data.time == state[2]
    with_payload, without = AnalyticModel(loaded), AnalyticModel(arm)
    for q, qd, qdd in random_states(10, seed=8):
        tau = _inverse(sim, q, qd, qdd)
        np.testing.assert_allclose(tau, with_payload.inverse_dynamics(q, qd, qdd), atol=1e-9)
        assert np.abs(tau - without.inverse_dynamics(q, qd, qdd)).max() > 0.5  # the payload matters


def test_friction_drift_and_coulomb_friction_reach_mujoco() -> None:
    changes = ArmChanges(viscous_friction_rate=(0.05, 0.1, 0.0), coulomb_friction=0.3)
    cfg = EpisodeConfig(duration_s=2.0, pushes=(), changes=changes)
    plan = Plan(cfg, [DetectorSpec("momentum")])
    _simulate(plan, None)
    # The last step set f_v(t) = f_v(0) + rate t at t = 1.999 s.
    np.testing.assert_allclose(plan.sim.model.dof_damping, [2 + 0.05 * 1.999, 2 + 0.1 * 1.999, 2.0], atol=1e-12)
    np.testing.assert_array_equal(plan.sim.model.dof_frictionloss, [0.3, 0.3, 0.3])
    assert changes.arm_at(ArmParams(), 10.0).viscous_friction == pytest.approx((2.5, 3.0, 2.0))


def test_fixed_observer_false_alarms_and_adaptive_does_not_after_convergence() -> None:
    scenario = builtin_scenarios()["model-error-contact-free"]
    result = run_episode(scenario.episode, scenario.detectors)
    momentum, adaptive = result.detectors["momentum"].metrics, result.detectors["adaptive"].metrics
    # In alarm for most of the 40 s, so never armed: those alarms are unarmed ones, not false alarms.
    assert momentum.armed_at_s is None and momentum.unarmed_alarms.total_time_s > 30.0
    # The adaptive residual's only alarm is the start-up one, shorter than 0.2 s, before it arms.
    assert adaptive.false_alarms.count == 0 and adaptive.armed_at_s < 1.0
    assert [round(t, 3) for t in adaptive.unarmed_alarms.times_s] == [0.002]
    assert adaptive.unarmed_alarms.total_time_s < 0.2


def test_payload_change_raises_one_alarm_and_recovers_in_the_stated_time() -> None:
    """The payload looks like a contact until the gate re-arms (3 s); then X_hat learns it in ~0.1 s."""
    scenario = builtin_scenarios()["payload-contact-free"]
    result = run_episode(scenario.episode, scenario.detectors)
    trace = result.detectors["adaptive"]
    t_change = scenario.episode.changes.payload_at_s
    assert len(trace.metrics.events) == 1
    event = trace.metrics.events[0]
    assert t_change <= event.onset_s < t_change + 0.02
    rearm = trace.spec.config.rearm_after_s
    recovered = recovery_time(trace.t, trace.residual, trace.spec.thresholds, t_change, scenario.episode.duration_s)
    assert recovered is not None and rearm < recovered < rearm + 0.5
    # The fixed observer never recovers: the payload's gravity torque stays in its residual.
    momentum = result.detectors["momentum"]
    assert recovery_time(momentum.t, momentum.residual, momentum.spec.thresholds, t_change, 40.0) is None


def test_noise_hurts_the_papers_adaptation_not_its_differencing() -> None:
    """At equal bandwidth (K = 20): differenced acceleration alone costs nothing; adapting on it does."""
    scenario = builtin_scenarios()["sensor-noise-contact-free"]
    specs = [
        DetectorSpec("paper", PaperConfig(k=20.0, lambda1=1e12, lambda2=1e12), name="frozen"),
        DetectorSpec("paper", PaperConfig(k=20.0, lambda1=150.0, lambda2=110.0), name="paper-tuned"),
        DetectorSpec("momentum", MomentumConfig(k=20.0)),
        DetectorSpec("adaptive", AdaptiveConfig(k=20.0)),
    ]
    result = run_episode(scenario.episode, specs)
    rms = {name: np.sqrt(np.mean(tr.residual**2)) for name, tr in result.detectors.items()}
    assert rms["frozen"] == pytest.approx(rms["momentum"], rel=0.02)
    # Measured 16x; the acceleration-free adaptive residual stays at the fixed observer's noise floor.
    assert rms["paper-tuned"] > 5.0 * rms["adaptive"]
    assert rms["adaptive"] == pytest.approx(rms["momentum"], rel=0.05)
    assert result.detectors["adaptive"].metrics.false_alarms.count == 0


@pytest.mark.slow
def test_short_long_run() -> None:
    """Three minutes of experiments/long_run.py: no adaptive false alarm once armed (there were two in the
    first minute while its gate judged the raw residual)."""
    module = runpy.run_path(str(EXPERIMENTS / "long_run.py"), run_name="long_run")
    rows = module["long_run"](hours=3 / 60)
    assert rows["adaptive"]["false_alarms"] == 0 and rows["adaptive"]["armed_at_s"] < 2.0
    # The fixed observer's wrong model keeps it in alarm: it never arms.
    assert rows["momentum"]["armed_at_s"] is None and rows["momentum"]["unarmed_time_s"] > 170.0


def test_scenario_files_of_unknown_dynamics() -> None:
    scenarios = builtin_scenarios()
    for base in ("model-error", "model-error-random", "payload", "friction-drift", "sensor-noise"):
        with_pushes, without = scenarios[base], scenarios[f"{base}-contact-free"]
        assert len(with_pushes.episode.pushes) == 2 and without.episode.pushes == ()
        assert replace(with_pushes.episode, pushes=()) == without.episode
    assert scenarios["sensor-noise"].episode.sensors == DEFAULT_NOISE
    assert scenarios["payload"].episode.changes == ArmChanges(payload_mass_kg=2.0, payload_at_s=15.0)
    random = scenarios["model-error-random"]
    assert random.detectors[0].arm == with_model_error(ArmParams(), {"random": 0.3, "seed": 1})
    assert random.episode.controller_arm == with_model_error(ArmParams(), {"random": 0.3, "seed": 2})
    scales = np.array(random.detectors[0].arm.mass_scale)
    assert np.all((scales >= 0.7) & (scales <= 1.3)) and len(set(scales)) == 3


def test_model_error_tables(tmp_path: Path) -> None:
    arm = with_model_error(ArmParams(), {"mass": [0.1, 0.0, -0.2], "inertia": [0.0, 0.5, 0.0]})
    assert arm.mass_scale == (1.1, 1.0, 0.8) and arm.inertia_scale == (1.0, 1.5, 1.0) and arm.com_scale == (1, 1, 1)
    with pytest.raises(InvalidParameterError, match=r"model_error\.masses is unknown"):
        with_model_error(ArmParams(), {"masses": [0.1, 0.1, 0.1]})
    with pytest.raises(InvalidParameterError, match=r"model_error\.mass\[0\] must be a fraction > -1, got 'a'"):
        with_model_error(ArmParams(), {"mass": ["a", 0, 0]})
    with pytest.raises(InvalidParameterError, match=r"model_error\.seed must be a whole number >= 0, got -1"):
        with_model_error(ArmParams(), {"random": 0.3, "seed": -1})
    with pytest.raises(InvalidParameterError, match=r"model_error\.seed needs 'random'"):
        with_model_error(ArmParams(), {"seed": 3})
    # The error multiplies the arm's own scales; an error of 0 leaves the arm as it is.
    scaled = ArmParams(mass_scale=(1.2, 1.2, 1.2))
    assert with_model_error(scaled, 0.0) == scaled
    assert with_model_error(scaled, 0.5).mass_scale == pytest.approx((1.8, 1.8, 1.8))
    bad = tmp_path / "bad.toml"
    bad.write_text('model_error = "a lot"\n')
    with pytest.raises(ConfigError, match=r"bad\.toml: key 'model_error': must be a fraction or a table"):
        load_scenario(bad)
    with pytest.raises(ConfigError, match=r"key 'changes\.payload_mass_kg'|ArmChanges\.payload_mass_kg must be >= 0"):
        parse_scenario({"changes": {"payload_mass_kg": -1.0}}, "x.toml")
    with pytest.raises(ConfigError, match=r"key 'changes\.mass': unknown key"):
        parse_scenario({"changes": {"mass": 1.0}}, "x.toml")


def test_summary_compares_with_the_arm_as_it_ends(tmp_path: Path) -> None:
    from detector.io.runner import run_scenario

    scenario = builtin_scenarios()["payload-contact-free"]
    scenario = replace(scenario, episode=replace(scenario.episode, duration_s=20.0))
    out = run_scenario(scenario, tmp_path / "p", record=False, figures=False)
    truth = AnalyticModel(ArmParams(payload_mass=2.0)).parameters()
    np.testing.assert_allclose(out.summary["detectors"]["adaptive"]["parameters"]["true"], truth, atol=1e-12)


def test_recovery_time_and_event_merging() -> None:
    t = np.arange(100) / 100
    r = np.zeros((100, 3))
    r[10:20, 1] = 1.5  # over T/2 = 1 until t = 0.2
    assert recovery_time(t, r, (2.0, 2.0, 2.0), 0.05, 1.0) == pytest.approx(0.15)
    assert recovery_time(t, r, (2.0, 2.0, 2.0), 0.3, 1.0) == 0.0
    r[95:, 1] = 1.5
    assert recovery_time(t, r, (2.0, 2.0, 2.0), 0.3, 1.0) is None
    over = np.zeros((100, 3))
    over[[10, 12, 14, 40], 0] = 3.0  # three crossings within 40 ms, one a while later
    assert len(find_events(t, over, np.array([2.0, 2.0, 2.0]))) == 4
    merged = find_events(t, over, np.array([2.0, 2.0, 2.0]), merge_gap_s=0.1)
    assert [(e.onset_s, e.end_s) for e in merged] == [(0.1, 0.15), (0.4, 0.41)]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"payload_mass_kg": -1.0}, r"ArmChanges\.payload_mass_kg must be >= 0"),
        ({"viscous_friction_rate": (0.0, -0.1, 0.0)}, r"ArmChanges\.viscous_friction_rate\[1\] must be >= 0"),
        ({"coulomb_friction": float("nan")}, r"ArmChanges\.coulomb_friction must be finite, got nan"),
        ({"coulomb_friction": (0.1, float("nan"))}, r"ArmChanges\.coulomb_friction\[1\] must be finite, got nan"),
    ],
)
def test_bad_changes_are_rejected(kwargs: dict, message: str) -> None:
    with pytest.raises(InvalidParameterError, match=message):
        ArmChanges(**kwargs)


def test_every_unknown_dynamics_scenario_is_in_the_report() -> None:
    module = runpy.run_path(str(EXPERIMENTS / "unknown_dynamics.py"), run_name="unknown_dynamics")
    files = {p.stem for p in SCENARIO_DIR.glob("*.toml")}
    # Every scenario file but the paper's own ones is an unknown-dynamics one, and each is in the report.
    paper = {"paper-collision", "paper-contact-free", "paper-code", "recommended"}
    assert set(module["SCENARIOS"]) == files - paper
    assert {"model-error", "payload", "friction-drift", "sensor-noise", "all-at-once"} <= set(module["SCENARIOS"])


def test_the_adaptive_residual_learns_coulomb_friction() -> None:
    """0.3 N m Coulomb friction (MuJoCo's frictionloss) that the exact nominal model lacks, 40 s without
    contact: the adaptive residual with the Coulomb term learns positive levels (0.26, 0.10, 0.11 N m,
    projected onto f_c >= 0) and its contact-free envelope on joint 1 shrinks from 0.39 to 0.29 N m; the
    paper's law keeps its viscous-only model (18 parameters)."""
    cfg = EpisodeConfig(duration_s=40.0, pushes=(), changes=ArmChanges(coulomb_friction=0.3))
    dets = [
        DetectorSpec("adaptive", AdaptiveConfig(coulomb=c), name=f"coulomb-{c}", on_divergence="record")
        for c in (False, True)
    ]
    result = run_episode(cfg, dets)
    without, with_ = result.detectors["coulomb-False"], result.detectors["coulomb-True"]
    assert with_.base_names[-3:] == ("fc1", "fc2", "fc3") and "fc1" not in without.base_names
    levels = with_.parameters[:, -3:]
    assert np.all(levels >= 0.0) and levels[-1, 0] > 0.15
    envelope = [np.asarray(t.metrics.contact_free_max_abs_residual) for t in (without, with_)]
    assert envelope[1][0] < 0.8 * envelope[0][0], envelope
    assert with_.metrics.false_alarms.count == 0
    paper = run_episode(replace(cfg, duration_s=1.0), [DetectorSpec("paper")]).detectors["paper"]
    assert len(paper.base_names) == 18


def test_a_coulomb_switch_that_is_not_true_or_false_is_one_line(tmp_path) -> None:
    path = tmp_path / "s.toml"
    path.write_text('[detectors.adaptive]\ncoulomb = "yes"\n')
    with pytest.raises(ConfigError, match=r"detectors\.adaptive\.coulomb'?: .*must be true or false, got 'yes'"):
        load_scenario(path)
