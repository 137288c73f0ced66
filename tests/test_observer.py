"""The detectors: momentum observer, the paper's adaptive residual and the acceleration-free one.

Closed-form references where the physics gives one (the first-order response to a constant push), the
momentum observer as the reference of the adaptive residual with frozen parameters, and ground truth
from the simulator (which the detectors never see).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from detector import ArmParams, DivergenceError, InvalidParameterError
from detector.control.trajectory import HoldPath
from detector.detectors import AdaptiveConfig, MomentumConfig, PaperConfig
from detector.episode.run import DetectorSpec, EpisodeConfig, run_episode
from detector.evaluation.metrics import push_windows
from detector.sim.pushes import Push

ERR = 0.3
WRONG_ARM = ArmParams(mass_scale=(1 + ERR,) * 3, com_scale=(1 + ERR,) * 3, inertia_scale=(1 + ERR,) * 3)


@pytest.fixture(scope="module")
def exact_free_motion():
    """40 s of the paper's motion, exact model, no push, no noise."""
    return run_episode(EpisodeConfig(pushes=()), [DetectorSpec("momentum"), DetectorSpec("paper")])


@pytest.fixture(scope="module")
def wrong_model_with_pushes():
    """40 s, the paper's pushes, every detector's model +30% off (masses, centres of mass, inertias)."""
    specs = [
        DetectorSpec("momentum", arm=WRONG_ARM),
        DetectorSpec("adaptive", arm=WRONG_ARM),
        # The same adaptation with the collision gate disabled: it absorbs the pushes.
        DetectorSpec("adaptive", AdaptiveConfig(gate_ratio=1e9), arm=WRONG_ARM, name="ungated"),
    ]
    return run_episode(EpisodeConfig(), specs)


def test_momentum_observer_is_silent_with_an_exact_model(exact_free_motion) -> None:
    res = exact_free_motion
    r = res.detectors["momentum"].residual
    # The floor is the O(dt) mismatch between the observer's Euler sum and MuJoCo's semi-implicit Euler.
    assert np.abs(r).max() < 1e-3
    # Tracking of eq. 4.1 with an exact model: errors stay below 0.1 mrad and 0.05 mm.
    assert np.abs(res.q - res.q_des).max() < 1e-4
    assert np.linalg.norm(res.ee - res.ee_des, axis=1).max() < 5e-5
    assert res.mujoco_warnings == {}


def test_paper_residual_is_silent_with_an_exact_model(exact_free_motion) -> None:
    trace = exact_free_motion.detectors["paper"]
    # With q_ddot paired to its own sample, tau - Y X is exactly -tau_ext = 0 under MuJoCo's Euler.
    assert np.abs(trace.residual).max() < 1e-6
    np.testing.assert_allclose(trace.parameters[-1], trace.parameters[0], atol=1e-6)


@pytest.mark.parametrize("k", [20.0, 50.0])
def test_constant_push_gives_the_first_order_response(k: float) -> None:
    """r(t) = tau_ext (1 - exp(-K t)) and delay = -ln(1 - T/|tau_ext|)/K for a push on a held arm."""
    onset, force = 0.5, (10.0, -10.0, -20.0)
    cfg = EpisodeConfig(duration_s=1.5, path=HoldPath(), pushes=(Push(onset, 1.0, force),))
    res = run_episode(cfg, [DetectorSpec("momentum", MomentumConfig(k=k))])
    trace = res.detectors["momentum"]
    during = (res.t >= onset) & (res.t < onset + 1.0)
    t_rel, tau_ext, r = res.t[during] - onset, res.tau_ext[during], trace.residual[during]
    # For 50 ms the arm has barely yielded (tau_ext within 0.1 N m of its onset value): the closed form
    # holds to 2 % (measured 0.7 % for K = 20, 1.2 % for K = 50, mostly the one step of delay).
    early = t_rel < 0.05
    closed_form = tau_ext[0] * (1.0 - np.exp(-k * t_rel[early]))[:, None]
    np.testing.assert_allclose(r[early], closed_form, atol=0.02 * np.abs(tau_ext[0]).max())
    # Over the whole push the arm yields (kp = 80) and tau_ext = J(q)^T F drifts by ~20 %: r is still
    # the first-order filter r_dot = K (tau_ext - r) of the true torque, to the O(dt) discretization floor.
    filtered = np.zeros_like(tau_ext)
    for i in range(1, len(tau_ext)):
        filtered[i] = filtered[i - 1] + k * 1e-3 * (tau_ext[i - 1] - filtered[i - 1])
    np.testing.assert_allclose(r, filtered, atol=3e-3)  # measured: 2.4e-3 (K = 20), less for K = 50
    t_delay = min(-math.log(1.0 - 2.0 / abs(v)) / k for v in tau_ext[0] if abs(v) > 2.0)
    measured = trace.metrics.pushes[0].delay_ms / 1e3
    assert abs(measured - t_delay) <= 2e-3  # two physics steps


def test_adaptive_equals_momentum_with_frozen_parameters() -> None:
    cfg = EpisodeConfig().shortened(6.0)
    specs = [
        DetectorSpec("momentum", arm=WRONG_ARM),
        DetectorSpec("adaptive", AdaptiveConfig(gamma=0.0), arm=WRONG_ARM),
    ]
    res = run_episode(cfg, specs)
    np.testing.assert_allclose(res.detectors["adaptive"].residual, res.detectors["momentum"].residual, atol=1e-9)
    np.testing.assert_array_equal(res.detectors["adaptive"].parameters[-1], res.detectors["adaptive"].parameters[0])


def _convergence_time(trace, pushes, settle_s) -> float:
    """Last contact-free sample with some |r_j| above half its threshold [s]."""
    outside = ~push_windows(trace.t, pushes, settle_s)
    high = np.any(np.abs(trace.residual) > 0.5 * np.asarray(trace.spec.thresholds), axis=1) & outside
    return float(trace.t[np.flatnonzero(high)[-1]]) if np.any(high) else 0.0


def test_fixed_observer_false_alarms_with_a_wrong_model(wrong_model_with_pushes) -> None:
    m = wrong_model_with_pushes.detectors["momentum"].metrics
    assert m.false_alarms.count >= 1
    assert max(m.contact_free_max_abs_residual) > 10.0  # 30 % of the gravity load on joint 2
    # In alarm from the start: its "detections" of the pushes say nothing, and the metrics say so.
    assert all(p.alarm_at_onset for p in m.pushes)
    assert not any(p.alarm_at_onset for p in wrong_model_with_pushes.detectors["adaptive"].metrics.pushes)


def test_adaptive_converges_then_stays_quiet_and_detects(wrong_model_with_pushes) -> None:
    res = wrong_model_with_pushes
    trace = res.detectors["adaptive"]
    m = trace.metrics
    t_conv = _convergence_time(trace, res.config.pushes, res.config.settle_s)
    assert t_conv < 1.5, f"converged only at {t_conv:.2f} s"
    assert all(t <= t_conv for t in m.false_alarms.times_s), m.false_alarms
    assert m.false_alarms.count <= 1  # the start-up one, before convergence
    assert [p.detected for p in m.pushes] == [True, True]
    assert all(p.delay_ms <= 20.0 for p in m.pushes)


def test_gate_keeps_pushes_out_of_the_parameters(wrong_model_with_pushes) -> None:
    res = wrong_model_with_pushes
    gated, ungated = res.detectors["adaptive"], res.detectors["ungated"]
    eta_t = gated.spec.config.gate_ratio * np.asarray(gated.spec.thresholds)
    for push in res.config.pushes:
        window = (gated.t >= push.onset_s) & (gated.t < push.end_s)
        # The gate closes at the first sample above eta T and stays closed. With K = 50 the residual reaches
        # eta T = 1.6 N m of a ~15 N m push in -ln(1 - 1.6/15)/50 = 2.3 ms, plus one step of delay: 4 ms.
        first = np.flatnonzero(np.any(np.abs(gated.residual[window]) > eta_t, axis=1))[0]
        assert first <= 5 and not np.any(gated.adapting[window][first:])
        moved = np.abs(gated.parameters[window] - gated.parameters[window][0]).max()
        moved_ungated = np.abs(ungated.parameters[window] - ungated.parameters[window][0]).max()
        # Measured: 0.008 and 0.011 against 9.7 and 2.2 ungated.
        assert moved < 0.01 * moved_ungated and moved_ungated > 1.0, (moved, moved_ungated)
        # Late in the push, on the joint the push loads most: gated r ~ tau_ext, ungated r learned away.
        late = (res.t >= push.end_s - 0.1) & (res.t < push.end_s)
        tau_ext = np.abs(res.tau_ext[late]).mean(axis=0)
        j = int(np.argmax(tau_ext))
        assert 0.8 < np.abs(gated.residual[late, j]).mean() / tau_ext[j] < 1.2
        assert np.abs(ungated.residual[late, j]).mean() / tau_ext[j] < 0.2


def test_paper_residual_divergence_is_an_error() -> None:
    with pytest.raises(DivergenceError, match=r"paper's adaptive residual diverged at t = \d+\.\d{3} s"):
        run_episode(EpisodeConfig(duration_s=1.0, pushes=()), [DetectorSpec("paper", PaperConfig(k=20.0))])


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: MomentumConfig(k=-1.0), r"MomentumConfig\.k\[0\] must be > 0"),
        (lambda: MomentumConfig(k=float("nan")), r"MomentumConfig\.k\[0\] must be finite"),
        (lambda: PaperConfig(lambda1=0.0), r"PaperConfig\.lambda1 must be > 0"),
        (lambda: AdaptiveConfig(gamma=-3.0), r"AdaptiveConfig\.gamma must be >= 0"),
        (lambda: DetectorSpec("adaptive", thresholds=(2.0, 0.0, 2.0)), r"thresholds\[1\] must be > 0"),
        (lambda: DetectorSpec("momentum", thresholds=-1.0), r"thresholds\[0\] must be > 0"),
        (lambda: DetectorSpec("kalman"), r"unknown detector 'kalman'; choose from momentum, paper, adaptive"),
        (lambda: DetectorSpec("paper", MomentumConfig()), r"detector 'paper' takes a PaperConfig"),
    ],
)
def test_bad_detector_settings_are_rejected(make, message: str) -> None:
    with pytest.raises(InvalidParameterError, match=message):
        make()


def test_unstable_adaptation_rate_is_rejected() -> None:
    from detector import AnalyticModel
    from detector.detectors import AdaptiveResidual

    with pytest.raises(InvalidParameterError, match=r"gamma = 2500 1/s is unstable at the detector's dt = 0\.001 s"):
        AdaptiveResidual(AnalyticModel(), 1e-3, AdaptiveConfig(gamma=2500.0))
    unstable = r"MomentumConfig\.k = 50 1/s is unstable at the detector's dt = 0\.1 s"
    with pytest.raises(InvalidParameterError, match=unstable):
        run_episode(EpisodeConfig(duration_s=1.0, pushes=(), detector_decimation=100), [DetectorSpec("momentum")])
