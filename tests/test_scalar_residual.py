"""A residual of one number (M x 1, one threshold) in the evaluation: detected, scored, calibrated, never
isolated nor identified; a residual neither n nor 1 wide, and state thresholds for one number, refused.

The records are synthetic (no simulation): the paper's 3R arm at rest, a scalar residual [W] that is 0
but where it is set, so that every expected number follows from where it was set.
"""

from __future__ import annotations

import numpy as np
import pytest

from detector.evaluation.arming import ArmingConfig
from detector.evaluation.metrics import EpisodeTruth, ResidualRecord, evaluate, recovery_time
from detector.evaluation.residual import is_per_joint, refuse_state_thresholds
from detector.evaluation.thresholds import StateThresholds, calibrate_thresholds, residual_noise
from detector.exceptions import InvalidParameterError
from detector.model.dynamics import AnalyticModel
from detector.robot.arm import ArmParams
from detector.sim.pushes import Push

DT = 0.001  # [s]
T = 2.0  # the one threshold [W]
PUSH = Push(1.0, 0.4, (-25.0, 5.0, 0.0), "ee")


@pytest.fixture(scope="module")
def model() -> AnalyticModel:
    return AnalyticModel(ArmParams())


def _scalar_record(model: AnalyticModel, crossing_ms: int = 12) -> ResidualRecord:
    """5 s at 1 kHz: |r| = 3 W from ``crossing_ms`` after the push's onset to its end, -3 W for 20 ms at
    3.0 s and 2.5 W for 10 ms at 0.2 s (two alarms outside the push window), else 1 W (under T)."""
    t = np.arange(5000) * DT
    r = np.ones((len(t), 1))
    r[1000 + crossing_ms : 1400] = 3.0
    r[3000:3020] = -3.0
    r[200:210] = 2.5
    q = np.tile(ArmParams().q_home, (len(t), 1))
    return ResidualRecord(t, r, T, q, model, name="energy", unit="W")


def test_a_scalar_residual_is_detected_and_scored_without_isolation(model: AnalyticModel) -> None:
    m = evaluate(_scalar_record(model), EpisodeTruth((PUSH,), settle_s=0.2))
    assert (m.per_joint, m.unit, m.thresholds) == (False, "W", (T,))
    (push,) = m.pushes
    assert push.detected and push.delay_ms == pytest.approx(12.0, abs=1e-9)
    assert push.joints == (1,) and push.peak_residual == (3.0,) and push.thresholds == (T,)
    assert push.link == 3  # the push's own link is ground truth, known from the model's arm
    assert push.isolated_link is None and push.isolation_correct is None
    assert push.force_estimate_error_N is None and push.force_estimate_error_isolated_N is None
    assert not push.alarm_at_onset and push.armed
    # Armed from the start (no arming): both bumps outside the push window are false alarms.
    assert m.false_alarms.count == 2 and m.false_alarms.times_s == pytest.approx((0.2, 3.0))
    assert m.false_alarms.total_time_s == pytest.approx(0.030, abs=1e-9)
    assert m.contact_free_max_abs_residual == (3.0,)
    assert [e.isolated_link for e in m.events] == [None, None, None]
    assert [e.peak_residual for e in m.events] == [(2.5,), (3.0,), (-3.0,)]
    events = m.to_dict()["events"]
    assert [e["isolated_link"] for e in events] == [None, None, None]
    assert "per_joint" not in events[0]
    # The push's residual is back at 0.5 T (1 W, not above) from its end at 1.4 s on.
    rec = _scalar_record(model)
    assert recovery_time(rec.t, rec.residual, T, 1.4, 2.0) == 0.0
    assert recovery_time(rec.t, rec.residual, T, 1.3, 2.0) == pytest.approx(0.1, abs=1e-9)


def test_a_scalar_residual_arms_and_its_start_up_alarm_is_not_false(model: AnalyticModel) -> None:
    """|r| = 1 W is inside 0.5 T from the start: armed after the 0.5 s window, so the alarm at 0.2 s is
    unarmed and only the one at 3.0 s is false."""
    m = evaluate(_scalar_record(model), EpisodeTruth((PUSH,), 0.2, arming=ArmingConfig(0.5, 0.6, 0.0)))
    # Quiet (|r| < 0.6 T = 1.2 W) from the sample after the bump at 0.2 s: 0.21 s + 0.5 s.
    assert m.armed_at_s == pytest.approx(0.71, abs=1e-9)
    assert m.unarmed_alarms.times_s == pytest.approx((0.2,))
    assert m.false_alarms.times_s == pytest.approx((3.0,))
    assert m.pushes[0].armed


def test_a_scalar_residual_without_a_model_still_detects(model: AnalyticModel) -> None:
    rec = _scalar_record(model)
    m = evaluate(ResidualRecord(rec.t, rec.residual, T, rec.q_sensed, None, "energy", "W"), EpisodeTruth((PUSH,), 0.2))
    (push,) = m.pushes
    assert push.detected and push.delay_ms == pytest.approx(12.0, abs=1e-9) and push.link == 0


def test_a_joint_residual_without_a_model_is_isolated_but_not_identified() -> None:
    t = np.arange(1000) * DT
    r = np.zeros((len(t), 3))
    r[500:600, 1] = 5.0
    q = np.zeros((len(t), 3))
    m = evaluate(ResidualRecord(t, r, T, q, None), EpisodeTruth((Push(0.5, 0.1, (1.0, 0.0, 0.0), "link2"),), 0.1))
    (push,) = m.pushes
    assert (push.joints, push.isolated_link, push.link, push.isolation_correct) == ((2,), 2, 0, None)
    assert push.force_estimate_error_N is None and m.per_joint


def test_widths_other_than_n_or_one_are_one_clear_line(model: AnalyticModel) -> None:
    rec = _scalar_record(model)
    wide = ResidualRecord(rec.t, np.zeros((len(rec.t), 2)), T, rec.q_sensed, model, name="pair")
    with pytest.raises(InvalidParameterError) as err:
        evaluate(wide, EpisodeTruth((), 0.2))
    assert str(err.value) == (
        "detector 'pair': its residual has 2 entries; it must have 3 (one per joint of the 3-joint arm) "
        "or 1 (one number)"
    )
    three = ResidualRecord(rec.t, rec.residual, (1.0, 2.0, 3.0), rec.q_sensed, model, name="energy", unit="W")
    with pytest.raises(
        InvalidParameterError,
        match=r"^evaluate: detector 'energy': thresholds must be one number \(its residual is one number\), "
        r"got \[1\.0, 2\.0, 3\.0\]$",
    ):
        evaluate(three, EpisodeTruth((), 0.2))


def test_state_thresholds_are_refused_for_one_number(model: AnalyticModel) -> None:
    rec = _scalar_record(model)
    series = np.full((len(rec.t), 1), T)
    with pytest.raises(InvalidParameterError) as err:
        evaluate(
            ResidualRecord(rec.t, rec.residual, T, rec.q_sensed, model, "energy", "W", series), EpisodeTruth((), 0.2)
        )
    assert str(err.value) == (
        "detector 'energy': state_thresholds are per joint, and its residual is one number [W]; "
        "give it fixed thresholds"
    )
    rule = StateThresholds(noise_sigmas=6.0)
    with pytest.raises(InvalidParameterError, match=r"^detector 'energy': state_thresholds are per joint"):
        rule.series(np.array([T]), model, np.array([50.0]), rec.q_sensed, None, 1e-3, detector="energy")
    # Per joint they are what they were.
    np.testing.assert_array_equal(rule.series(np.full(3, T), model, np.full(3, 50.0), rec.q_sensed, None, 0.0), T)


def test_which_residual_is_per_joint() -> None:
    assert is_per_joint("d", 7, 7) and not is_per_joint("d", 1, 7)
    assert is_per_joint("d", 1, 1)  # a 1-joint arm's joint torque
    assert not is_per_joint("d", 1, 1, "W")  # its power
    refuse_state_thresholds("d", 1, 1)  # per joint: nothing to refuse
    with pytest.raises(InvalidParameterError, match="residual has 0 entries"):
        is_per_joint("d", 0, 3)


def test_calibration_of_a_scalar_residual_gives_one_threshold(model: AnalyticModel) -> None:
    """The paper's T = 2 m_r (1 + 10 %) of the one number's contact-free peak, and its noise of one entry."""
    rec = _scalar_record(model)
    m = evaluate(rec, EpisodeTruth((PUSH,), 0.2))
    (m_r,) = m.contact_free_max_abs_residual
    assert calibrate_thresholds(np.array([m_r])) == pytest.approx((2 * 3.0 * 1.1,), abs=1e-12)
    steps = np.diff(rec.residual[:, 0])
    sigma = residual_noise(rec.residual)
    assert sigma.shape == (1,)
    np.testing.assert_allclose(sigma, np.sqrt(np.mean(steps**2) / 2), rtol=1e-12)
