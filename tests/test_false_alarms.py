"""Zero false alarms under unknown dynamics: the adaptive residual's smoothed gate and thresholds that
follow the state (their noise prediction against the measured noise, and what they change in the metrics)."""

from __future__ import annotations

import tomllib
from dataclasses import replace

import numpy as np
import pytest

from detector import AnalyticModel, ArmParams, ConfigError, InvalidParameterError
from detector.detectors import AdaptiveConfig, MomentumConfig
from detector.episode.run import DetectorSpec, EpisodeConfig, run_episode
from detector.evaluation.scoreboard import score
from detector.evaluation.thresholds import StateThresholds, predicted_noise, residual_noise
from detector.io.scenario import builtin_scenarios, parse_scenario, task_pushes, with_model_error
from detector.robot.registry import robots_directory
from detector.sim.sensors import SensorConfig


# ---------------------------------------------------------------- the adaptive residual's smoothed gate
def test_every_unknown_at_once_no_false_alarm_after_arming_and_both_pushes_caught() -> None:
    """The done-when of "zero false alarms": all-at-once on the paper's arm (model +30 %, payload, friction
    drift, Coulomb friction, sensor noise) gives the adaptive residual no false alarm once armed, and both
    pushes are detected on an armed, quiet detector. With the raw residual in its gate (``smoothing_s = 0``,
    the previous behaviour) noise peaks starve the adaptation and the false alarms come back (16 measured)."""
    s = builtin_scenarios()["all-at-once"]
    base = next(d for d in s.detectors if d.name == "adaptive")
    raw = replace(base, config=replace(base.config, smoothing_s=0.0), name="raw")
    result = run_episode(s.episode, [base, raw])
    m = result.detectors["adaptive"].metrics
    assert m.armed_at_s is not None and m.armed_at_s < 2.0
    assert m.false_alarms.count == 0
    assert m.unexpected_loads.count == 1  # the payload nobody announced: what a detector is for
    assert all(p.armed and p.detected and not p.alarm_at_onset and p.delay_ms > 0.5 for p in m.pushes)
    assert m.pushes[0].delay_ms < 10 and m.pushes[1].delay_ms < 20  # 3 and 12 ms measured
    # It adapted on far more samples than with the raw residual (45 % against 11 % measured).
    adapting = {k: float(np.mean(tr.adapting)) for k, tr in result.detectors.items()}
    assert adapting["adaptive"] > 2.5 * adapting["raw"]
    assert result.detectors["raw"].metrics.false_alarms.count >= 5


def test_smoothing_changes_nothing_without_noise() -> None:
    """Noise-free, the smoothed gate adapts like the raw one: with every model +30 % off, the same two
    detections within one step of each other and no false alarm."""
    s = builtin_scenarios()["model-error"]
    base = next(d for d in s.detectors if d.name == "adaptive")
    specs = [base, replace(base, config=replace(base.config, smoothing_s=0.0), name="raw")]
    result = run_episode(s.episode, specs)
    smooth, raw = (result.detectors[k].metrics for k in ("adaptive", "raw"))
    assert smooth.false_alarms.count == raw.false_alarms.count == 0
    for a, b in zip(smooth.pushes, raw.pushes, strict=True):
        assert a.detected and b.detected and abs(a.delay_ms - b.delay_ms) <= 1.0 + 1e-9


def test_the_rising_edge_of_a_push_is_not_learned() -> None:
    """When a collision becomes suspected, X_hat goes back to its snapshot from 10-20 ms before: across the
    paper's first push (exact model) it ends within 1e-5 of where it was before the onset, where without
    the rollback the steps on the push's rising edge moved it by 0.02 (measured), and the identification
    of the later push is the better for it (0.14 N against 0.29 measured)."""
    s = builtin_scenarios()["paper-collision"]
    base = next(d for d in s.detectors if d.name == "adaptive")
    none = replace(base, name="none", config=replace(base.config, rollback_s=0.0))
    result = run_episode(s.episode, [base, none])
    push = s.episode.pushes[0]
    moved = {}
    for name, trace in result.detectors.items():
        t = trace.parameters_t
        before, after = np.searchsorted(t, push.onset_s - 0.001), np.searchsorted(t, push.end_s)
        moved[name] = float(np.max(np.abs(trace.parameters[after] - trace.parameters[before])))
    assert moved["adaptive"] < 1e-5 and moved["none"] > 100 * moved["adaptive"]
    errors = {k: tr.metrics.pushes[1].force_estimate_error_N for k, tr in result.detectors.items()}
    assert errors["adaptive"] < errors["none"]


@pytest.mark.skipif(robots_directory() is None, reason="example-robot-data is not installed")
def test_a_push_does_not_widen_the_dead_zone_after_it() -> None:
    """The residual's noise is measured only while no collision is suspected. On the xArm7 the first push
    (at its light flange, ``task_pushes``) moves r by up to 176 N m in a few steps; measured through it,
    sigma rose so far that the dead zone kept the adaptation off for seconds after the push, r drifted
    to 1.9 T on joint 2 and a false alarm followed at 6.8 s. Now it adapts again half a second after the
    push, as the hold-off says, and has no false alarm. (Both runs had the smoothed gate: it is the
    freeze that this checks; without it no sample adapted between 1 and 2 s after the push.)"""
    s = builtin_scenarios("xarm7")["model-error"]
    episode = replace(s.episode, pushes=task_pushes(s.episode.arm, s.episode.path))
    result = run_episode(episode, [d for d in s.detectors if d.name == "adaptive"])
    trace = result.detectors["adaptive"]
    end = episode.pushes[0].end_s
    after = (trace.t >= end + 1.0) & (trace.t < end + 2.0)
    assert np.mean(trace.adapting[after]) > 0.5  # 0.73-1.0 measured, 0 before
    assert trace.metrics.false_alarms.count == 0


@pytest.mark.parametrize("name", ["smoothing_s", "rollback_s"])
@pytest.mark.parametrize("value", [-0.001, float("nan"), "5 ms", 5.0])
def test_a_bad_smoothing_or_rollback_time_is_one_line(name: str, value: object) -> None:
    with pytest.raises(InvalidParameterError, match=name):
        AdaptiveConfig(**{name: value})  # type: ignore[arg-type]


# ---------------------------------------------------------------- thresholds that follow the state
def _noisy(velocity_noise_std: float, duration_s: float = 6.0) -> EpisodeConfig:
    return EpisodeConfig(
        duration_s=duration_s, pushes=(), sensors=SensorConfig(velocity_noise_std=velocity_noise_std), settle_s=0.5
    )


def test_the_noise_prediction_matches_the_measured_residual_noise() -> None:
    """``K sigma_v ||row j of M(q)||`` is the momentum residual's noise: over windows of 0.5 s the
    measured sigma_j (first differences) is within 10 % of the prediction at the same samples, on the exact
    model and on a +30 % one (the model's M, not the arm's, scales the noise it passes on)."""
    arm = ArmParams()
    for error in (0.0, 0.3):
        nominal = with_model_error(arm, error)
        spec = DetectorSpec("momentum", MomentumConfig(), arm=nominal)
        result = run_episode(_noisy(2e-3), [spec])
        trace = result.detectors["momentum"]
        predicted = predicted_noise(AnalyticModel(nominal), spec.threshold_gains, trace.q_sensed, 2e-3)
        for w0 in range(1000, len(trace.t) - 500, 500):
            rows = slice(w0, w0 + 500)
            measured = residual_noise(trace.residual[rows])
            np.testing.assert_allclose(measured, predicted[rows].mean(axis=0), rtol=0.10)


def test_state_thresholds_follow_their_formula() -> None:
    """T_j(t) = max(T_j, kappa K_j sigma_v ||M_j(q)||) + c |qd_j|, term by term."""
    model = AnalyticModel(ArmParams())
    rng = np.random.default_rng(3)
    q, qd = rng.normal(size=(20, 3)), rng.normal(size=(20, 3))
    base, k = np.array([2.0, 2.0, 0.5]), np.array([50.0, 50.0, 50.0])
    rows = np.array([np.linalg.norm(model.mass_matrix(x), axis=1) for x in q])
    got = StateThresholds(noise_sigmas=6.0, velocity_gain=0.7).series(base, model, k, q, qd, 4e-3)
    np.testing.assert_allclose(got, np.maximum(base, 6.0 * 50.0 * 4e-3 * rows) + 0.7 * np.abs(qd), rtol=1e-12)
    # Its own sigma_v wins over the episode's; no velocity noise and no gain: the fixed thresholds.
    own = StateThresholds(noise_sigmas=6.0, velocity_noise_std=1e-3).series(base, model, k, q, None, 4e-3)
    np.testing.assert_allclose(own, np.maximum(base, 6.0 * 50.0 * 1e-3 * rows), rtol=1e-12)
    quiet = StateThresholds(noise_sigmas=6.0).series(base, model, k, q, None, 0.0)
    assert np.array_equal(quiet, np.tile(base, (20, 1)))
    with pytest.raises(InvalidParameterError, match="velocity_gain"):
        StateThresholds(velocity_gain=1.0).series(base, model, k, q, None, 0.0)


def test_noise_aware_thresholds_remove_the_false_alarms_of_noise_alone() -> None:
    """Velocity noise of 4 mrad/s puts the momentum residual's noise at about 0.7 N m on the paper's arm:
    the paper's 2 N m is 3 sigma and is crossed by noise alone (5 times in 8 s measured). The same residual judged
    against thresholds at 6 sigma of the predicted noise has none, and a 60 N push is still caught."""
    from detector.sim.pushes import PAPER_PUSHES

    episode = replace(_noisy(4e-3, duration_s=8.0), pushes=PAPER_PUSHES[:1])
    fixed = DetectorSpec("momentum", MomentumConfig(), arm=ArmParams(), name="fixed")
    state = replace(fixed, name="state", state_thresholds=StateThresholds(noise_sigmas=6.0))
    result = run_episode(episode, [fixed, state])
    a, b = (result.detectors[k].metrics for k in ("fixed", "state"))
    assert a.false_alarms.count + a.unarmed_alarms.count >= 3
    assert b.false_alarms.count == 0 and b.unarmed_alarms.count == 0
    assert b.pushes[0].detected and b.pushes[0].armed and b.pushes[0].delay_ms < 10
    series = result.detectors["state"].threshold_series
    assert series is not None and series.shape == result.detectors["state"].residual.shape
    assert result.detectors["fixed"].threshold_series is None
    assert b.pushes[0].thresholds[0] > 2.0 and a.pushes[0].thresholds == (2.0, 2.0, 2.0)


def test_a_push_is_owed_and_timed_against_the_threshold_at_its_onset() -> None:
    """The scoreboard judges a push against T_j(t) at its onset: a push of about 6 N m is owed a detection
    by fixed 2 N m thresholds (over 2 T) but not by noise-aware ones near 4 N m (under 2 T(t)), and the
    delay ratio of a detected push is its delay over the theory delay with T_j(t) at the onset."""
    from detector.evaluation.scoreboard import OWED_RATIO, theory_delay_s
    from detector.sim.pushes import PAPER_PUSHES

    weak = replace(PAPER_PUSHES[0], force_world=tuple(0.4 * f for f in PAPER_PUSHES[0].force_world))
    episode = replace(_noisy(4e-3, duration_s=8.0), pushes=(weak,))
    fixed = DetectorSpec("momentum", MomentumConfig(), arm=ArmParams(), name="fixed")
    state = replace(fixed, name="state", state_thresholds=StateThresholds(noise_sigmas=6.0))
    result = run_episode(episode, [fixed, state])
    tau = np.abs(result.tau_ext[int(np.searchsorted(result.t, weak.onset_s))])
    at_onset = np.asarray(result.detectors["state"].metrics.pushes[0].thresholds)
    assert np.max(tau / 2.0) > OWED_RATIO > np.max(tau / at_onset)
    by_name = {s.detector: s for s in score(result)}
    assert (by_name["fixed"].owed, by_name["state"].owed) == (1, 0)
    push = result.detectors["state"].metrics.pushes[0]
    assert push.detected
    theory = theory_delay_s(tau, at_onset, np.full(3, 50.0))
    assert by_name["state"].worst_delay_ratio == pytest.approx(push.delay_ms / 1e3 / theory, rel=1e-12)


def test_velocity_thresholds_keep_the_sensed_velocity_and_widen_with_it() -> None:
    """With a velocity gain the episode keeps the sensed velocities at the detector rate (every second
    physics step here), and T_j(t) - T_j is c |qd_j| of the sensed state of the same sample."""
    rule = StateThresholds(velocity_gain=2.0)
    spec = DetectorSpec("momentum", MomentumConfig(), arm=ArmParams(), state_thresholds=rule)
    result = run_episode(replace(_noisy(1e-3, duration_s=1.0), detector_decimation=2), [spec])
    series = result.detectors["momentum"].threshold_series
    assert series.shape == (len(result.t) // 2, 3)
    np.testing.assert_allclose(series - 2.0, 2.0 * np.abs(result.qd_sensed[::2]), atol=1e-12)


def test_state_thresholds_from_a_scenario_file_and_bad_ones_are_one_line() -> None:
    def parse(text: str):
        return parse_scenario(tomllib.loads(text), "s.toml")

    spec = parse("[detectors.adaptive.state_thresholds]\nnoise_sigmas = 6\nvelocity_gain = 0.5\n").detectors[0]
    assert spec.state_thresholds == StateThresholds(noise_sigmas=6.0, velocity_gain=0.5)
    for bad, key in (("noise_sigmas = -1", "noise_sigmas"), ("velocity_gain = nan", "velocity_gain")):
        with pytest.raises(ConfigError, match=key) as info:
            parse(f"[detectors.adaptive.state_thresholds]\n{bad}\n")
        assert "\n" not in str(info.value)
    with pytest.raises(ConfigError, match="sigmas"):
        parse("[detectors.adaptive.state_thresholds]\nsigmas = 6\n")
    # A Python detector has no observer gain to predict its noise from: said at the key.
    text = '[detectors.mine]\nkind = "python"\ntarget = "m:D"\n[detectors.mine.state_thresholds]\nnoise_sigmas = 6\n'
    with pytest.raises(ConfigError, match=r"state_thresholds.noise_sigmas.*observer gain"):
        parse(text)


def test_a_run_with_state_thresholds_shows_them_in_every_output(tmp_path) -> None:
    """A scenario file with state thresholds: the console and summary.json say what they add, each push
    keeps its T_j at the onset, and the figures and the recording are written with T_j(t)."""
    import json

    from detector.cli.commands import main

    scenario = tmp_path / "s.toml"
    scenario.write_text(
        "duration_s = 8.0\n[[pushes]]\nonset_s = 4.0\nduration_s = 1.0\nforce_N = [-30.0, 40.0, 20.0]\n"
        "[sensors]\nvelocity_noise_std = 4e-3\n"
        "[detectors.momentum]\n[detectors.momentum.state_thresholds]\nnoise_sigmas = 6\n"
    )
    out = tmp_path / "run"
    assert main(["run", str(scenario), "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    det = summary["detectors"]["momentum"]
    assert det["state_thresholds"].startswith("at least 6 sigma")
    assert det["pushes"][0]["thresholds"][0] > 2.0 and det["thresholds"] == [2.0, 2.0, 2.0]
    assert any(p.suffix == ".png" for p in out.rglob("*")) and any(p.suffix == ".rrd" for p in out.rglob("*"))
