"""The compiled step loop against the plain numpy reference, kernel by kernel and over a full episode."""

from __future__ import annotations

import re
from dataclasses import replace

import numpy as np
import pytest

from detector import AnalyticModel, ArmParams, DivergenceError, InvalidParameterError, TrajectoryError
from detector._numba_cache import REGISTERED, SOURCES, _PackageCacheLocator
from detector.control.trajectory import EllipsePath
from detector.detectors import AdaptiveConfig, PaperConfig
from detector.episode import _legacy_kernels as kernels
from detector.episode.loop import _kinematics
from detector.episode.run import ENGINE_VARIABLE, DetectorSpec, EpisodeConfig, run_episode
from detector.evaluation.reference import random_states
from detector.sim.changes import ArmChanges
from detector.sim.pushes import PAPER_PUSHES
from detector.sim.sensors import SensorConfig

WRONG = ArmParams(mass_scale=(1.3,) * 3, com_scale=(1.3,) * 3, inertia_scale=(1.3,) * 3)


def test_kernels_match_the_reference_model(arm: ArmParams) -> None:
    model = AnalyticModel(arm)
    off_pos, off_rot, gvec, ee_off, _ = _kinematics(model)
    pi = model.standard_parameters()[None, :]
    rot, org, chain = np.zeros((3, 3, 3)), np.zeros((3, 3)), np.zeros((3, kernels.CHAIN_ROWS, 6))
    y, tau, p, beta = np.zeros((3, 33)), np.zeros(3), np.zeros(3), np.zeros(3)
    pe, jac, jac_dot, work = np.zeros(3), np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((6, 3))
    for q, qd, qdd in random_states(15, seed=21):
        kernels.chain_kernel(off_pos, off_rot, gvec, q, qd, rot, org, chain)
        kernels.momentum_regressor_kernel(chain, y)
        np.testing.assert_allclose(y, model.standard_momentum_regressor(q, qd), atol=1e-12)
        kernels.beta_regressor_kernel(chain, qd, y)
        np.testing.assert_allclose(y, model.standard_beta_regressor(q, qd), atol=1e-12)
        kernels.id_regressor_kernel(chain, qd, qdd, y)
        np.testing.assert_allclose(y, model.standard_regressor(q, qd, qdd), atol=1e-12)
        kernels.rnea_kernel(chain, pi, 0, qd, qdd, tau)
        np.testing.assert_allclose(tau, model.inverse_dynamics(q, qd, qdd), atol=1e-12)
        kernels.momentum_beta_kernel(chain, pi, 0, qd, p, beta)
        np.testing.assert_allclose(p, model.momentum(q, qd), atol=1e-12)
        np.testing.assert_allclose(beta, model.beta(q, qd), atol=1e-12)
        kernels.ee_kernel(off_pos, off_rot, ee_off, q, qd, rot, org, pe, jac, jac_dot, work)
        np.testing.assert_allclose(pe, model.ee_position(q), atol=1e-14)
        np.testing.assert_allclose(jac, model.ee_jacobian(q), atol=1e-14)
        np.testing.assert_allclose(jac_dot, model.ee_jacobian_dot(q, qd), atol=1e-13)


@pytest.fixture(scope="module")
def both_engines():
    """The paper episode with every kind of detector, a wrong model, sensor noise and latency.

    Not quantization: a round-off difference of 1e-16 can flip an encoder count, which the closed loop then
    carries on (see test_quantized_sensing_agrees_to_one_count).
    """
    cfg = EpisodeConfig(sensors=SensorConfig(position_noise_std=2e-5, velocity_noise_std=2e-4, latency_steps=1), seed=5)
    specs = [
        DetectorSpec("momentum", arm=WRONG),
        DetectorSpec("paper"),
        DetectorSpec("adaptive", arm=WRONG),
        DetectorSpec("adaptive", AdaptiveConfig(gate_ratio=1e9), arm=WRONG, name="ungated"),
    ]
    return run_episode(cfg, specs, engine="compiled"), run_episode(cfg, specs, engine="reference")


def test_compiled_and_reference_agree_over_a_full_episode(both_engines) -> None:
    fast, ref = both_engines
    for name in ("q", "qd", "q_sensed", "qd_sensed", "q_des", "qd_des", "qdd_des", "tau", "tau_ext", "ee", "ee_des"):
        np.testing.assert_allclose(getattr(fast, name), getattr(ref, name), atol=1e-12, rtol=0, err_msg=name)
    np.testing.assert_array_equal(fast.force, ref.force)
    for name, trace in ref.detectors.items():
        other = fast.detectors[name]
        np.testing.assert_allclose(other.residual, trace.residual, atol=1e-12, rtol=0, err_msg=name)
        np.testing.assert_array_equal(other.adapting, trace.adapting, err_msg=name)
        if trace.parameters is not None:
            np.testing.assert_allclose(other.parameters, trace.parameters, atol=1e-12, rtol=0, err_msg=name)
        assert other.metrics.false_alarms == trace.metrics.false_alarms
        assert [p.delay_ms for p in other.metrics.pushes] == [p.delay_ms for p in trace.metrics.pushes]


def test_engines_agree_on_every_schedule_and_change() -> None:
    """Decimated detectors, thinned logs, latency, a payload, friction drift, Coulomb friction, and a recorded
    divergence of the paper's law (k = 2 at 3 ms runs away after the push, at 5.02 s)."""
    cfg = EpisodeConfig(
        duration_s=12.0,
        pushes=PAPER_PUSHES[:1],
        detector_decimation=3,
        log_every=7,
        sensors=SensorConfig(position_noise_std=1e-5, velocity_noise_std=1e-4, latency_steps=2),
        seed=2,
        changes=ArmChanges(
            payload_mass_kg=1.5, payload_at_s=7.0, viscous_friction_rate=0.02, coulomb_friction=(0.3, 0.2, 0.1)
        ),
    )
    specs = [
        DetectorSpec("momentum", arm=WRONG),
        DetectorSpec("paper", PaperConfig(k=2.0), on_divergence="record"),
        DetectorSpec("adaptive", arm=WRONG),
    ]
    fast, ref = run_episode(cfg, specs, engine="compiled"), run_episode(cfg, specs, engine="reference")
    assert len(fast.t) == len(ref.t) == 1715  # every 7th of 12000 steps
    for name in ("t", "q", "qd", "q_sensed", "qd_sensed", "tau", "tau_ext", "ee"):
        np.testing.assert_allclose(getattr(fast, name), getattr(ref, name), atol=1e-12, rtol=0, err_msg=name)
    for name, trace in ref.detectors.items():
        other = fast.detectors[name]
        np.testing.assert_array_equal(other.t, trace.t, err_msg=name)
        # The paper's law runs away: round-off grows with it, relative to values of 1e3 and more.
        np.testing.assert_allclose(other.residual, trace.residual, atol=1e-12, rtol=1e-9, err_msg=name)
        np.testing.assert_array_equal(other.adapting, trace.adapting, err_msg=name)
        if trace.parameters is not None:
            np.testing.assert_array_equal(other.parameters_t, trace.parameters_t, err_msg=name)
            np.testing.assert_allclose(other.parameters, trace.parameters, atol=1e-12, rtol=1e-9, err_msg=name)
        assert other.diverged_at_s == trace.diverged_at_s, name
        assert other.metrics.false_alarms == trace.metrics.false_alarms, name
    assert ref.detectors["paper"].diverged_at_s == pytest.approx(5.019)
    assert ref.detectors["adaptive"].parameters_t[1] == pytest.approx(0.021)  # 7 samples of 3 ms


def test_quantized_sensing_agrees_to_one_count() -> None:
    counts = 2**16
    cfg = EpisodeConfig(duration_s=3.0, pushes=(), sensors=SensorConfig(encoder_counts_per_rev=counts))
    fast = run_episode(cfg, [DetectorSpec("momentum")], engine="compiled")
    ref = run_episode(cfg, [DetectorSpec("momentum")], engine="reference")
    quantum = 2 * np.pi / counts
    np.testing.assert_allclose(fast.q_sensed / quantum, np.round(fast.q_sensed / quantum), atol=1e-6)
    assert np.abs(fast.q_sensed - ref.q_sensed).max() <= quantum * (1 + 1e-9)


def test_compiled_is_deterministic_to_the_bit() -> None:
    cfg = EpisodeConfig(sensors=SensorConfig(velocity_noise_std=1e-3), seed=9).shortened(5.0)
    specs = [DetectorSpec("momentum"), DetectorSpec("paper"), DetectorSpec("adaptive")]
    a, b = run_episode(cfg, specs, engine="compiled"), run_episode(cfg, specs, engine="compiled")
    np.testing.assert_array_equal(a.q, b.q)
    for name in a.detectors:
        np.testing.assert_array_equal(a.detectors[name].residual, b.detectors[name].residual)


# The adaptive law does not run away at stable gains (dt gamma < 2 is checked up front): a limit just below
# the true parameters, which a 30 % light model adapts towards, takes the same path.
LIGHT = ArmParams(mass_scale=(0.7,) * 3, com_scale=(0.7,) * 3, inertia_scale=(0.7,) * 3)


@pytest.mark.parametrize(
    "spec",
    [
        DetectorSpec("paper", PaperConfig(k=20.0)),
        DetectorSpec("adaptive", AdaptiveConfig(divergence_limit=4.0), arm=LIGHT),
    ],
    ids=["paper", "adaptive"],
)
def test_divergence_is_told_the_same_by_both_engines(spec: DetectorSpec) -> None:
    short = EpisodeConfig(duration_s=1.0, pushes=())
    messages = {}
    for engine in ("compiled", "reference"):
        with pytest.raises(DivergenceError) as info:
            run_episode(short, [spec], engine=engine)
        messages[engine] = str(info.value)
    # When, which parameter and its value, and the gains to change. A runaway amplifies round-off: the value
    # it reached differs between the engines and between machines (1.35e4 and 1.11e4 on one, within 2 % on
    # another), so only its being beyond the limit is compared; the rest of the message may not differ.
    value = r"= (-?\d[\d.e+-]*), beyond the divergence limit (\d[\d.e+-]*)"
    pattern = r"diverged at t = \d\.\d{3} s: X_hat\[\d+\] \(\w+\) " + value
    assert all(re.search(pattern, m) for m in messages.values()), messages
    for m in messages.values():
        reached, limit = (float(v) for v in re.search(value, m).groups())
        assert abs(reached) > limit, m
    assert re.sub(value, "", messages["compiled"]) == re.sub(value, "", messages["reference"])
    assert ("k = 20, lambda1 = 1.5" if spec.kind == "paper" else "gamma = 30 1/s, lambda0 = 1") in messages["compiled"]
    recorded = [
        run_episode(short, [replace(spec, on_divergence="record")], engine=e).detectors[spec.name]
        for e in ("compiled", "reference")
    ]
    assert recorded[0].diverged_at_s == recorded[1].diverged_at_s
    assert [re.sub(value, "", r.divergence) for r in recorded] == [re.sub(value, "", messages["compiled"])] * 2


def test_compiled_errors_match_the_reference() -> None:
    far = EpisodeConfig(duration_s=10.0, pushes=(), path=EllipsePath(amplitude_m=(1.5, 0.2, 0.2)))
    for engine in ("compiled", "reference"):
        # At the edge of the workspace either check may fire first (round-off); time and point agree.
        with pytest.raises(TrajectoryError, match=r"p\(3\.760 s\) = .* is (out of the arm's reach|singular)"):
            run_episode(far, [DetectorSpec("momentum")], engine=engine)


def test_the_environment_decides_what_auto_means(monkeypatch) -> None:
    cfg = EpisodeConfig(duration_s=0.05, pushes=())
    monkeypatch.delenv(ENGINE_VARIABLE, raising=False)
    assert run_episode(cfg, [DetectorSpec("momentum")]).engine == "compiled"
    monkeypatch.setenv(ENGINE_VARIABLE, "reference")
    assert run_episode(cfg, [DetectorSpec("momentum")]).engine == "reference"
    assert run_episode(cfg, [DetectorSpec("momentum")], engine="compiled").engine == "compiled"
    monkeypatch.setenv(ENGINE_VARIABLE, "fast")
    with pytest.raises(InvalidParameterError, match=r"COLLISION_TESTBED_ENGINE must be one of .* got 'fast'"):
        run_episode(cfg, [DetectorSpec("momentum")])


def test_engine_choice() -> None:
    other_geometry = ArmParams(dh_a=(0.0, 0.55, 0.4))
    cfg = EpisodeConfig(duration_s=0.2, pushes=())
    with pytest.raises(InvalidParameterError, match="one kinematic model"):
        run_episode(cfg, [DetectorSpec("momentum", arm=other_geometry)], engine="compiled")
    # auto falls back to the reference loop, which handles any detector model.
    res = run_episode(cfg, [DetectorSpec("momentum", arm=other_geometry)])
    assert np.all(np.isfinite(res.detectors["momentum"].residual))
    with pytest.raises(InvalidParameterError, match="engine must be one of auto, compiled, reference"):
        run_episode(cfg, [], engine="fast")


def test_cache_is_invalidated_by_any_compiled_source(tmp_path, monkeypatch) -> None:
    """numba stamps a function with its own file's hash; ours hashes all of SOURCES."""
    assert REGISTERED
    files = [tmp_path / "a.py", tmp_path / "b.py"]
    for f in files:
        f.write_text("x = 1\n")
    monkeypatch.setattr("detector._numba_cache.SOURCES", tuple(files))
    locator = _PackageCacheLocator.__new__(_PackageCacheLocator)
    before = locator.get_source_stamp()
    files[1].write_text("x = 2\n")
    assert locator.get_source_stamp() != before
    assert len(SOURCES) == 4


def test_bench_prints_every_figure_as_json(capsys) -> None:
    """The benchmark's figures exist and are sane (no timing is asserted: the machine is shared)."""
    import json

    from detector.cli.commands import main

    assert main(["bench", "--json", "--repeats", "1", "--workers", "1"]) == 0
    figures = json.loads(capsys.readouterr().out)
    for key in ("mujoco_only_s", "episode_s", "ratio", "controller_us", "rerun_write_s", "first_episode_s"):
        assert figures[key] > 0, key
    assert set(figures["detector_update_us"]) == {"momentum", "paper", "adaptive"}
    assert set(figures["sweep_episodes_per_min"]) == {"1"} and figures["sweep_episodes_per_min"]["1"] > 0
    # One pair: the ratio is that pair's, its spread a single point, so trusted.
    assert figures["ratio"] == pytest.approx(figures["episode_s"] / figures["mujoco_only_s"], rel=1e-12)
    assert figures["ratio_spread"] == [figures["ratio"]] * 2 and figures["ratio_trusted"] is True


def test_paired_ratio_is_the_median_of_pairs_and_knows_a_wide_spread(monkeypatch) -> None:
    import detector.cli.bench as bench

    # Times of a, b, a, b, a, b [s]: the b of the second pair hit a slow spell of the machine.
    clock = iter([1.0, 2.0, 1.0, 4.0, 1.0, 2.2])
    monkeypatch.setattr(bench, "median_time", lambda fn, repeats: (next(clock), []))
    result = bench.paired_ratio(lambda: None, lambda: None, 3)
    assert result["ratio"] == pytest.approx(2.2) and result["spread"] == pytest.approx((2.0, 4.0))
    assert result["a_s"] == 1.0 and result["b_s"] == pytest.approx(2.2)
    assert result["trusted"] is False  # 2.0 to 4.0 is wider than 25 % of 2.2
    clock = iter([1.0, 2.0, 1.0, 2.1, 1.0, 2.2])
    monkeypatch.setattr(bench, "median_time", lambda fn, repeats: (next(clock), []))
    assert bench.paired_ratio(lambda: None, lambda: None, 3)["trusted"] is True
