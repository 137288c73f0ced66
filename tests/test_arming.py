"""Arming (detector/evaluation/arming.py): alarms before a detector's residual has settled are not false alarms."""

from __future__ import annotations

import math
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from detector.episode.run import run_episode
from detector.evaluation.arming import ARMED_FROM_START, ArmingConfig, armed_at
from detector.evaluation.metrics import EpisodeTruth, ResidualRecord, evaluate
from detector.exceptions import ConfigError, InvalidParameterError
from detector.io.scenario import builtin_scenarios, load_scenario
from detector.io.summary import push_table
from detector.model.dynamics import AnalyticModel
from detector.robot.arm import ArmParams
from detector.sim.pushes import Push

DT = 0.001  # [s]
T = 2.0  # every joint's threshold [N m]
TAU = 0.2  # [s], the start-up transient's time constant
ARMING = ArmingConfig(smoothing_s=0.0)  # 0.5 s at half the thresholds, on the raw samples (exact times)


def _score(t, r, thresholds, pushes, q, model, settle_s, **truth):
    """``evaluate`` of one record (``truth``: merge_gap_s, arming, load_changes of :class:`EpisodeTruth`)."""
    return evaluate(ResidualRecord(t, r, thresholds, q, model), EpisodeTruth(pushes, settle_s, **truth))


@pytest.fixture(scope="module")
def model() -> AnalyticModel:
    return AnalyticModel(ArmParams())


def _record(pushes: tuple[Push, ...], bumps: tuple[tuple[float, float], ...] = ()):
    """10 s of a residual decaying as 3 T e^{-t/tau} on every joint, 5 T during each push, and 2 T for
    each (start, length) of ``bumps`` (alarms outside the pushes)."""
    t = np.arange(round(10.0 / DT)) * DT
    r = np.repeat((3 * T * np.exp(-t / TAU))[:, None], 3, axis=1)
    for push in pushes:
        r[(t >= push.onset_s - 1e-9) & (t < push.end_s - 1e-9)] = 5 * T
    for start, length in bumps:
        r[(t >= start - 1e-9) & (t < start + length - 1e-9)] = 2 * T
    q = np.full((len(t), 3), 0.4)
    return t, r, q


def _first_sample_after(t_s: float) -> float:
    """The first sample time strictly after ``t_s`` (where a decaying residual is first below a level)."""
    return math.floor(t_s / DT + 1e-9) * DT + DT


def test_a_decaying_residual_arms_half_a_second_after_it_is_inside_half_its_thresholds(model) -> None:
    push = Push(5.0, 0.5, (20.0, 0.0, 0.0), "ee")
    t, r, q = _record((push,), bumps=((8.0, 0.05),))
    m = _score(t, r, T, (push,), q, model, settle_s=0.2, merge_gap_s=0.1, arming=ARMING)
    # 3 T e^{-t/tau} < 0.5 T from t = tau ln 6 on; armed 0.5 s later.
    expected = _first_sample_after(TAU * math.log(6.0)) + 0.5
    assert m.armed_at_s == pytest.approx(expected, abs=1e-9)
    # The start-up alarm (|r| > T until tau ln 3) is an unarmed alarm, not a false alarm ...
    assert m.unarmed_alarms.count == 1 and m.unarmed_alarms.times_s[0] == pytest.approx(0.0)
    assert m.unarmed_alarms.total_time_s == pytest.approx(_first_sample_after(TAU * math.log(3.0)), abs=1.5 * DT)
    # ... and the bump at 8 s, after arming and outside the push window, is one.
    assert m.false_alarms.count == 1 and m.false_alarms.times_s[0] == pytest.approx(8.0)
    assert m.false_alarms.total_time_s == pytest.approx(0.05, abs=1.5 * DT)
    (pm,) = m.pushes
    assert pm.armed and pm.detected and pm.delay_ms == pytest.approx(0.0)


def test_arming_off_reproduces_the_old_counts(model) -> None:
    push = Push(5.0, 0.5, (20.0, 0.0, 0.0), "ee")
    t, r, q = _record((push,), bumps=((8.0, 0.05),))
    old = _score(t, r, T, (push,), q, model, settle_s=0.2, merge_gap_s=0.1)  # arming=None
    off = _score(t, r, T, (push,), q, model, settle_s=0.2, merge_gap_s=0.1, arming=ARMED_FROM_START)
    on = _score(t, r, T, (push,), q, model, settle_s=0.2, merge_gap_s=0.1, arming=ARMING)
    for m in (old, off):
        assert m.armed_at_s == 0.0 and m.unarmed_alarms.count == 0
        assert m.false_alarms.count == 2 and m.false_alarms.times_s == pytest.approx((0.0, 8.0))
        assert all(p.armed for p in m.pushes)
    # Arming only moves alarms from one count to the other.
    assert on.false_alarms.count + on.unarmed_alarms.count == old.false_alarms.count
    total = on.false_alarms.total_time_s + on.unarmed_alarms.total_time_s
    assert total == pytest.approx(old.false_alarms.total_time_s, abs=1e-9)
    assert on.pushes[0].detected == old.pushes[0].detected and on.events == old.events


def test_a_push_before_arming_is_not_armed_and_delays_arming(model) -> None:
    early = Push(0.1, 0.3, (20.0, 0.0, 0.0), "ee")
    late = Push(5.0, 0.5, (20.0, 0.0, 0.0), "ee")
    t, r, q = _record((early, late))
    m = _score(t, r, T, (early, late), q, model, settle_s=0.2, merge_gap_s=0.1, arming=ARMING)
    # No arming window may hold a push window [0.1, 0.6): the quiet run begins at 0.6 s, after tau ln 6.
    assert TAU * math.log(6.0) < 0.6
    assert m.armed_at_s == pytest.approx(0.6 + 0.5, abs=1e-9)
    first, second = m.pushes
    assert not first.armed and first.detected  # still scored, but told apart
    assert second.armed and second.detected
    # The start-up alarm merges with the early push's (onset 0 lies outside its window): unarmed.
    assert m.false_alarms.count == 0 and m.unarmed_alarms.count == 1


def test_a_residual_that_never_settles_is_never_armed(model) -> None:
    t, r, q = _record(())
    r[:] = 0.6 * T  # inside the thresholds, outside half of them: no alarm, never armed
    r[5000:5100] = 2 * T
    m = _score(t, r, T, (), q, model, settle_s=0.2, arming=ARMING)
    assert m.armed_at_s is None
    assert m.false_alarms.count == 0 and m.unarmed_alarms.count == 1
    # A wider band (fraction 0.8) arms it after the window; a NaN (diverged) residual never arms.
    assert _score(t, r, T, (), q, model, 0.2, arming=ArmingConfig(0.5, 0.8, 0.0)).armed_at_s == pytest.approx(0.5)
    r[:] = np.nan
    assert armed_at(t, r, np.full(3, T), np.zeros(len(t), dtype=bool), ARMING) is None


def test_noise_peaks_do_not_keep_a_settled_residual_unarmed(model) -> None:
    """White noise of 0.2 T with a 0.7 T spike every 0.2 s: settled, but never 0.5 s inside half the
    thresholds sample by sample. Averaged over 20 ms (the default) it arms at the first full average
    plus the window."""
    t, _, q = _record(())
    r = np.random.default_rng(5).normal(0.0, 0.2 * T, size=(len(t), 3))
    r[::200] = 0.7 * T
    assert armed_at(t, r, np.full(3, T), np.zeros(len(t), dtype=bool), ARMING) is None
    armed = _score(t, r, T, (), q, model, settle_s=0.2, arming=ArmingConfig()).armed_at_s
    assert armed == pytest.approx(0.019 + 0.5, abs=1e-9)


def test_arming_config_refuses_bad_values() -> None:
    with pytest.raises(InvalidParameterError, match="window_s must be >= 0"):
        ArmingConfig(window_s=-0.1)
    with pytest.raises(InvalidParameterError, match=r"fraction must be in \(0, 1\]"):
        ArmingConfig(fraction=0.0)


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("arm_window_s = -0.5", "key 'arm_window_s': must be >= 0, got -0.5"),
        ("arm_fraction = 2.0", "key 'arm_fraction': must be in (0, 1], got 2"),
        ('arm_window_s = "long"', "key 'arm_window_s': must be a number"),
    ],
)
def test_a_bad_arming_key_is_one_line_naming_it(tmp_path: Path, line: str, message: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(line + "\n")
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    assert message in str(info.value) and "\n" not in str(info.value)


def test_the_scenario_keys_set_the_episode_arming(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text("arm_window_s = 0.0\narm_fraction = 0.7\n")
    s = load_scenario(path)
    assert s.episode.arming == ArmingConfig(window_s=0.0, fraction=0.7)
    assert s.to_dict()["episode"]["arming"] == {"window_s": 0.0, "fraction": 0.7, "smoothing_s": 0.02}
    assert builtin_scenarios()["paper-collision"].episode.arming == ArmingConfig()


@pytest.mark.slow
def test_model_error_the_adaptive_residual_arms_and_then_has_no_false_alarm(model) -> None:

    s = builtin_scenarios()["model-error"]
    result = run_episode(s.episode, s.detectors)
    adaptive = result.detectors["adaptive"].metrics
    # Its warm-up adapts the +30 % model within a fraction of a second (0.61 s measured).
    assert adaptive.armed_at_s is not None and adaptive.armed_at_s < 2.0
    assert adaptive.false_alarms.count == 0
    assert adaptive.unarmed_alarms.count == 1 and adaptive.unarmed_alarms.times_s[0] < 0.1
    assert all(p.armed and p.detected for p in adaptive.pushes)
    # The momentum observer has no adaptation: its +30 % model keeps it in alarm, it never arms, and
    # its pushes are flagged as such rather than counted as detections of an armed detector.
    momentum = result.detectors["momentum"].metrics
    assert momentum.armed_at_s is None and momentum.false_alarms.count == 0
    assert not any(p.armed for p in momentum.pushes)
    # Without arming the start-up alarm is the adaptive residual's one false alarm, as it was.
    trace = result.detectors["adaptive"]
    cfg = replace(s.episode, arming=ARMED_FROM_START)
    old = _score(
        trace.t, trace.residual, adaptive.thresholds, cfg.pushes, trace.q_sensed, model, cfg.settle_s, merge_gap_s=0.1
    )
    assert old.false_alarms.count == 1 and old.armed_at_s == 0.0
    # The console says when each detector armed, and never for the momentum observer.
    from detector.io.summary import summarize

    line = next(x for x in push_table(summarize(s, result, "compiled")).splitlines() if x.startswith("armed at:"))
    assert "momentum never" in line
    shown = float(re.search(r"adaptive ([0-9.]+) s", line)[1])
    assert shown == pytest.approx(adaptive.armed_at_s, abs=0.0051)  # shown to 2 decimals


# ---------------------------------------------------------------- load changes, announced or not
def test_alarms_at_load_changes_are_neither_false_alarms_nor_detections(model) -> None:
    """A bump at an unannounced change (within settle_s) is an unexpected load; one within the window of
    an announced change is the announced load's; a later one is a false alarm."""
    t, r, q = _record((), bumps=((3.0, 0.05), (6.0, 0.05), (6.5, 0.05), (9.0, 0.05)))
    m = _score(
        t, r, T, (), q, model, settle_s=0.2, merge_gap_s=0.1, arming=ARMING,
        load_changes=((3.0, 1.0, False), (6.0, 1.0, True)),
    )  # fmt: skip
    assert m.unexpected_loads.times_s == pytest.approx((3.0,)) and m.unexpected_loads.count == 1
    assert m.announced_loads.times_s == pytest.approx((6.0, 6.5))
    assert m.false_alarms.times_s == pytest.approx((9.0,))
    assert m.unexpected_loads.total_time_s == pytest.approx(0.05, abs=1.5 * DT)
    assert m.false_alarms.total_time_s == pytest.approx(0.05, abs=1.5 * DT)
    plain = _score(t, r, T, (), q, model, settle_s=0.2, merge_gap_s=0.1, arming=ARMING)
    assert plain.false_alarms.count == 4 and plain.unexpected_loads.count == 0


def test_an_announced_payload_is_learned_along_its_mass_alone() -> None:
    """The paper's arm, 2 kg at the end-effector at 15 s. Unannounced: one unexpected load, the adaptive
    residual re-arms after 3 s and catches the 33 s push in 13 ms. Announced: the alarm at the change
    (85 ms) is the announced load's, X_hat moves along the point mass's direction only and ends within
    0.02 of the true base parameters, and the push is caught in 10 ms (adapting every direction instead
    left Izz3 0.65 low and the push took 360 ms)."""
    scenarios = builtin_scenarios()
    results = {}
    for name in ("payload", "payload-announced"):
        s = scenarios[name]
        run = run_episode(s.episode, [d for d in s.detectors if d.name == "adaptive"])
        results[name] = (run, run.detectors["adaptive"])
    _, plain = results["payload"]
    assert (plain.metrics.unexpected_loads.count, plain.metrics.false_alarms.count) == (1, 0)
    assert plain.metrics.unexpected_loads.times_s[0] == pytest.approx(15.0, abs=0.01)
    run, told = results["payload-announced"]
    m = told.metrics
    assert (m.announced_loads.count, m.unexpected_loads.count, m.false_alarms.count) == (1, 0, 0)
    assert m.announced_loads.total_time_s < 0.2
    assert m.pushes[1].detected and m.pushes[1].delay_ms <= 15.0
    assert np.max(np.abs(told.parameters[-1] - run.true_parameters("adaptive"))) < 0.05


def test_a_rearmed_adaptation_learns_an_unannounced_payload_as_a_load() -> None:
    """With ``rearm_as_load`` (off by default), an unannounced payload is learned after the 3 s re-arm
    first along the point mass's direction: the 33 s push is caught in 10 ms, against 12 ms when every
    direction is adapted from the re-arm on."""
    from detector.detectors import AdaptiveConfig

    s = builtin_scenarios()["payload"]
    base = next(d for d in s.detectors if d.name == "adaptive")
    specs = [replace(base, config=AdaptiveConfig(rearm_as_load=b), name=f"as-load-{b}") for b in (True, False)]
    run = run_episode(s.episode, specs)
    delays = {b: run.detectors[f"as-load-{b}"].metrics.pushes[1].delay_ms for b in (True, False)}
    assert delays[True] == pytest.approx(10.0, abs=1.5) and delays[False] == pytest.approx(12.0, abs=1.5)
    assert delays[True] < delays[False]
    for b in (True, False):
        m = run.detectors[f"as-load-{b}"].metrics
        assert (m.unexpected_loads.count, m.false_alarms.count) == (1, 0)


def test_bad_announcement_settings_are_one_line(tmp_path: Path) -> None:
    for text, message in (
        ('payload_announced = "yes"', r"changes\.payload_announced'?: .*must be true or false, got 'yes'"),
        ("announce_window_s = -1.0", r"changes\.announce_window_s'?: .*must be > 0, got -1"),
        ('coulomb_friction = "Robot"', r"coulomb_friction'?: must be one number, one per joint, or \"robot\""),
    ):
        path = tmp_path / "s.toml"
        path.write_text(f"[changes]\npayload_mass_kg = 1.0\npayload_at_s = 2.0\n{text}\n")
        with pytest.raises(ConfigError, match=message):
            load_scenario(path)
    path.write_text("[changes]\npayload_announced = true\n")
    with pytest.raises(ConfigError, match=r"payload_announced'?: announces a payload, but there is none"):
        load_scenario(path)
