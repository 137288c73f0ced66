"""The closed loop: ground truth, sensors, determinism and input checks of an episode."""

from __future__ import annotations

import math
from dataclasses import replace

import numba
import numpy as np
import pytest

from detector import AnalyticModel, ArmParams, InvalidParameterError, SensorError, _numba_cache
from detector._numba_cache import REGISTERED, _PackageCacheLocator
from detector.episode import loop
from detector.episode.run import DetectorSpec, EpisodeConfig, run_episode
from detector.evaluation.events import estimate_force, find_events
from detector.evaluation.reference import MujocoReference
from detector.evaluation.thresholds import THRESHOLD_FLOOR, calibrate_thresholds
from detector.exceptions import DetectorError
from detector.sim.changes import ArmChanges
from detector.sim.pushes import PAPER_PUSHES, Push, force_rows
from detector.sim.sensors import SensorConfig, Sensors

NOISY = SensorConfig(
    position_noise_std=1e-4, velocity_noise_std=1e-3, torque_noise_std=0.01, encoder_counts_per_rev=2**16
)


def test_ground_truth_is_mujocos_generalized_force_of_the_push() -> None:
    cfg = EpisodeConfig(duration_s=1.2, pushes=(Push(0.5, 0.5, (-25.0, 5.0, 3.0)),))
    res = run_episode(cfg, [DetectorSpec("momentum")])
    ref = MujocoReference(cfg.arm)
    pushed = np.flatnonzero(np.any(res.force != 0.0, axis=1))
    assert len(pushed) == 500 and res.t[pushed[0]] == pytest.approx(0.5)
    for k in pushed[::50]:
        np.testing.assert_allclose(res.tau_ext[k], ref.generalized_force_of_ee_force(res.q[k], res.force[k]), atol=1e-9)
    np.testing.assert_array_equal(res.tau_ext[np.any(res.force == 0.0, axis=1) & ~np.any(res.force, axis=1)], 0.0)


def test_same_seed_same_run_to_the_bit() -> None:
    cfg = EpisodeConfig(duration_s=0.6, sensors=NOISY, seed=3, pushes=(Push(0.2, 0.2, (0.0, -15.0, 5.0)),))
    specs = [DetectorSpec("momentum"), DetectorSpec("paper"), DetectorSpec("adaptive")]
    a, b = run_episode(cfg, specs), run_episode(cfg, specs)
    for field in ("q", "qd", "q_sensed", "qd_sensed", "tau", "tau_ext"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    for name in a.detectors:
        np.testing.assert_array_equal(a.detectors[name].residual, b.detectors[name].residual)
    other = run_episode(replace(cfg, seed=4), specs[:1])
    assert not np.array_equal(other.q_sensed, a.q_sensed)


def test_detectors_at_a_lower_rate() -> None:
    cfg = EpisodeConfig(detector_decimation=5).shortened(6.0)
    res = run_episode(cfg, [DetectorSpec("momentum")])
    trace = res.detectors["momentum"]
    assert len(trace.t) == 1200 and trace.t[1] == pytest.approx(0.005)
    assert trace.metrics.pushes[0].detected and trace.metrics.pushes[0].delay_ms <= 10.0


def test_sensor_latency_quantization_and_noise() -> None:
    """What the controller and the detectors see: the reading of ``latency`` steps before (the first until
    the buffer fills), quantized to 2 pi / counts, plus the seeded noise of Sensors.noise."""
    quantum = 2 * math.pi / 1000
    lat = SensorConfig(latency_steps=2, encoder_counts_per_rev=1000)
    res = run_episode(EpisodeConfig(duration_s=0.3, pushes=(), sensors=lat), [DetectorSpec("momentum")])
    np.testing.assert_allclose(res.q_sensed[2:], np.round(res.q[:-2] / quantum) * quantum, atol=1e-15)
    np.testing.assert_array_equal(res.q_sensed[:2], np.round(res.q[[0, 0]] / quantum) * quantum)
    np.testing.assert_array_equal(res.qd_sensed[2:], res.qd[:-2])
    noisy = SensorConfig(velocity_noise_std=0.5, torque_noise_std=0.1)
    res = run_episode(EpisodeConfig(duration_s=0.3, pushes=(), sensors=noisy, seed=1), [DetectorSpec("momentum")])
    noise = Sensors(noisy, seed=1).noise(300)
    np.testing.assert_allclose(res.qd_sensed - res.qd, noise[:, 3:6], atol=1e-12)
    np.testing.assert_array_equal(res.q_sensed, res.q)
    assert (res.qd_sensed - res.qd).std() == pytest.approx(0.5, rel=0.1)


def test_nan_from_a_sensor_is_an_error() -> None:
    """A non-finite reading stops the loop at that step with the channel and joint; the episode says so in
    one line. (MuJoCo's own readings are finite while its state is: the readings are replaced here.)"""
    from detector.episode import detect, loop
    from detector.episode.plan import Plan
    from detector.episode.run import _raise_status, loop_records

    plan = Plan(EpisodeConfig(duration_s=0.5, pushes=()), [DetectorSpec("momentum")])
    mj, cfg, st = loop_records(plan)
    readings = np.zeros(9)
    readings[4] = np.nan  # joint 2's velocity
    plan.reset()
    n = plan.n
    inputs = loop.ChunkInputs(
        np.zeros((10, 3 * n)), np.zeros((10, 3)), np.zeros((0, 10, 3)), np.zeros((10, 3 * n)), np.ones(10, dtype=bool)
    )
    logs = loop.Logs(np.zeros((len(loop.LOG_JOINT), 10, n)), np.zeros((len(loop.LOG_CARTESIAN), 10, 3)))
    stream = loop.Stream(np.zeros((10, n)), np.zeros((10, n)), np.zeros((10, n)))
    out = detect.build_outputs(plan, st)
    taken = loop.run_chunk((0, 10), mj._replace(sensordata=readings), cfg, inputs, st, logs, stream, out.loop)
    assert taken == 0 and st.status.tolist() == [loop.SENSOR, 0, 1, 1]
    plan.sim.data.sensordata[4] = np.nan
    with pytest.raises(SensorError, match=r"^joint 2 velocity sensor read nan at t = 0\.000 s$"):
        _raise_status(plan, st, out)


def test_a_slot_of_other_types_than_its_kinds_is_refused_in_one_line() -> None:
    """A detector whose build made an int array where its kind's defaults make a float one cannot go into
    its kind's typed list: one line naming it and the field, not numba's lowering error."""
    from detector.episode import detect

    good = detect._prototype("momentum")
    detect.check_slot("mine", "momentum", good)
    bad = good._replace(settings=good.settings._replace(dt=np.zeros(3, dtype=np.int32)))
    with pytest.raises(InvalidParameterError, match=r"^detector 'mine': .*\(settings\.dt is array\(int32") as info:
        detect.check_slot("mine", "momentum", bad)
    assert "\n" not in str(info.value)


def test_the_push_the_loop_writes_is_what_mujoco_applies() -> None:
    """The xfrc_applied rows the loop wrote, through MuJoCo's own dynamics, equal J_c^T F of the analytic
    contact Jacobian (so the moment about the centre of mass is right), for two pushes on two links."""
    from detector.episode.plan import Plan
    from detector.episode.run import _simulate

    pushes = (Push(0.1, 0.2, (4.0, -9.0, 6.0), point="link1"), Push(0.1, 0.2, (-7.0, 3.0, 5.0), point="ee"))
    plan = Plan(EpisodeConfig(duration_s=0.3, pushes=pushes), [DetectorSpec("momentum")])
    raw = _simulate(plan, None)
    # The episode ends inside both pushes: xfrc_applied still holds the last step's rows, made at the
    # positions of that step's start (the last logged q).
    q_last = raw["log"]["q"][-1]
    tau = MujocoReference(plan.config.arm).generalized_force_of_xfrc(q_last, plan.sim.data.xfrc_applied)
    model = AnalyticModel(plan.config.arm)
    expected = sum(model.point_jacobian(q_last, p.point).T @ np.array(p.force_world) for p in pushes)
    np.testing.assert_allclose(tau, expected, atol=1e-9)
    np.testing.assert_allclose(raw["log"]["tau_ext"][-1], expected, atol=1e-9)


def test_pushes_act_on_their_steps() -> None:
    """The schedule both step loops use: step k carries the force of the pushes active over [k dt, (k+1) dt)."""
    dt = 1e-3
    rows = force_rows(PAPER_PUSHES, 3990, 33360, dt)
    at = lambda k: rows[k - 3990]  # noqa: E731 - a row by its step number
    assert np.all(at(3999) == 0.0)
    np.testing.assert_array_equal(at(4000), [-25.0, 5.0, 0.0])
    np.testing.assert_array_equal(at(4999), [-25.0, 5.0, 0.0])
    assert np.all(at(5000) == 0.0)
    np.testing.assert_array_equal(at(33349), [0.0, -15.0, 5.0])
    assert np.all(at(33350) == 0.0)
    both = force_rows((Push(0.0, 1.0, (1.0, 0.0, 0.0)), Push(0.5, 1.0, (0.0, 2.0, 0.0))), 0, 2000, dt)
    np.testing.assert_array_equal(both[700], [1.0, 2.0, 0.0])  # overlapping pushes add


def test_episode_timing_is_checked() -> None:
    with pytest.raises(InvalidParameterError, match=r"push 2 begins at 33 s, not before the end of the 2 s episode"):
        run_episode(EpisodeConfig(duration_s=2.0, pushes=(Push(1.0, 0.5, (1, 0, 0)), Push(33.0, 0.3, (1, 0, 0)))), [])
    with pytest.raises(InvalidParameterError, match=r"lasts 0\.0004 s, less than half a physics step"):
        run_episode(EpisodeConfig(duration_s=2.0, pushes=(Push(1.0, 0.0004, (1, 0, 0)),)), [])
    with pytest.raises(InvalidParameterError, match=r"duration_s = 0\.0004 s is shorter than two physics steps"):
        run_episode(EpisodeConfig(duration_s=0.0004, pushes=()), [])
    late = EpisodeConfig(duration_s=2.0, pushes=(), changes=ArmChanges(payload_mass_kg=1.0, payload_at_s=5.0))
    with pytest.raises(InvalidParameterError, match=r"payload is attached at 5 s, not before the end"):
        run_episode(late, [])
    # The explicit way to a shorter look: what would come after the end is left out, and said so.
    assert late.left_out_by(2.0) == ["the payload (at 5 s) comes after the 2 s episode and is left out"]
    short = EpisodeConfig().shortened(10.0)
    assert short.duration_s == 10.0 and short.pushes == PAPER_PUSHES[:1]
    assert EpisodeConfig().left_out_by(10.0) == ["push 2 (at 33 s) begins after the 10 s episode and is left out"]


def test_calibration_formula() -> None:
    """T = 2 m_r + 10 % of 2 m_r (section 5)."""
    assert calibrate_thresholds(np.array([1.0, 0.5, 0.25])) == pytest.approx((2.2, 1.1, 0.55))
    # A near-zero envelope (an exact model's round-off) gets the floor, not a threshold of 1e-15 N m.
    assert calibrate_thresholds(np.array([1.0, 3e-15, 0.0])) == pytest.approx((2.2, THRESHOLD_FLOOR, THRESHOLD_FLOOR))
    assert calibrate_thresholds(np.array([1.0, 0.02, 0.25]), floor=0.5) == pytest.approx((2.2, 0.5, 0.55))
    with pytest.raises(InvalidParameterError, match="max_abs_residual must be >= 0"):
        calibrate_thresholds(np.array([1.0, -0.1, 0.25]))
    with pytest.raises(InvalidParameterError, match="floor must be > 0"):
        calibrate_thresholds(np.array([1.0, 0.5, 0.25]), floor=0.0)


def test_events_isolation_and_identification() -> None:
    t = np.arange(10) / 10
    r = np.zeros((10, 3))
    r[2:5, 0] = [3.0, -5.0, 2.5]
    r[3, 2] = 2.5
    r[7, 1] = -4.0
    events = find_events(t, r, np.array([2.0, 2.0, 2.0]))
    assert [(e.onset_s, e.end_s, e.joints) for e in events] == [(0.2, 0.5, (1, 3)), (0.7, 0.8, (2,))]
    assert events[0].peak_residual == (-5.0, 0.0, 2.5) and events[0].isolated_link == 3
    model = AnalyticModel()
    q = np.array([[1.2, -0.3, 1.1]])
    force = np.array([3.0, -7.0, 12.0])
    np.testing.assert_allclose(
        estimate_force(model, q, (model.ee_jacobian(q[0]).T @ force)[None])[0], force, atol=1e-10
    )


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: Push(1.0, -0.5, (1.0, 0.0, 0.0)), r"Push\.duration_s must be > 0, got -0\.5"),
        (lambda: Push(-1.0, 0.5, (1.0, 0.0, 0.0)), r"Push\.onset_s must be >= 0"),
        (lambda: Push(1.0, 0.5, (1.0, float("nan"), 0.0)), r"Push\.force_world\[1\] must be finite"),
        (lambda: SensorConfig(position_noise_std=-1e-3), r"SensorConfig\.position_noise_std must be >= 0"),
        (lambda: SensorConfig(latency_steps=1.5), r"SensorConfig\.latency_steps must be a whole number"),
        (lambda: EpisodeConfig(duration_s=-1.0), r"EpisodeConfig\.duration_s must be > 0"),
        (
            lambda: EpisodeConfig(detector_decimation=0),
            r"EpisodeConfig\.detector_decimation must be a whole number >= 1",
        ),
        (lambda: EpisodeConfig(seed=-2), r"EpisodeConfig\.seed must be a whole number >= 0"),
    ],
)
def test_bad_episode_input_is_rejected(make, message: str) -> None:
    with pytest.raises(InvalidParameterError, match=message):
        make()


def test_duplicate_detector_names_are_rejected() -> None:
    with pytest.raises(InvalidParameterError, match="detector names must differ"):
        run_episode(EpisodeConfig(duration_s=0.1), [DetectorSpec("momentum"), DetectorSpec("momentum")])


def test_a_push_on_a_link_turns_only_the_joints_before_it() -> None:
    """tau_ext = J_c^T F at the contact point (the analytic Jacobian, not MuJoCo's), 0 beyond its link."""
    pushes = (Push(0.2, 0.3, (5.0, -12.0, 7.0), point="link2"), Push(0.4, 0.3, (-3.0, 4.0, 9.0), point="link1"))
    cfg = EpisodeConfig(duration_s=0.8, pushes=pushes)
    res = run_episode(cfg, [DetectorSpec("momentum")])
    model = AnalyticModel(cfg.arm)
    for k in (250, 450, 650):  # link2 alone, both, link1 alone
        t = res.t[k]
        expected = sum(
            model.point_jacobian(res.q[k], p.point).T @ np.array(p.force_world)
            for p in pushes
            if p.onset_s <= t < p.end_s
        )
        np.testing.assert_allclose(res.tau_ext[k], expected, atol=1e-9)
        assert res.tau_ext[k][2] == 0.0  # joint 3 lies beyond both links
    np.testing.assert_allclose(res.force[450], np.add(pushes[0].force_world, pushes[1].force_world), atol=0)


def test_a_push_at_a_point_the_arm_lacks_is_refused() -> None:
    cfg = EpisodeConfig(duration_s=0.5, pushes=(Push(0.1, 0.1, (1.0, 0.0, 0.0), point="link9"),))
    with pytest.raises(InvalidParameterError, match="no contact point 'link9'"):
        run_episode(cfg, [DetectorSpec("momentum")])


def test_cache_is_invalidated_by_any_compiled_source(tmp_path, monkeypatch) -> None:
    """numba stamps a function with its own file's hash; ours hashes every file of the package."""
    assert REGISTERED
    files = [tmp_path / "a.py", tmp_path / "b.py"]
    for f in files:
        f.write_text("x = 1\n")
    monkeypatch.setattr("detector._numba_cache.sources", lambda: tuple(files))
    locator = _PackageCacheLocator.__new__(_PackageCacheLocator)
    before = locator.get_source_stamp()
    files[1].write_text("x = 22\n")
    assert locator.get_source_stamp() != before


def test_the_stamp_covers_every_source_of_the_package_and_nothing_outside_it(tmp_path, monkeypatch) -> None:
    """The sources are derived: every module of the package (none is listed by hand) but its data's; an
    outside detector's file is not in the stamp (which it would change with the import order) but in the
    key."""
    data = _numba_cache.PACKAGE / "resources"
    package = {p for p in _numba_cache.PACKAGE.rglob("*.py") if data not in p.parents}
    for module in ("model/kernels.py", "detectors/momentum.py", "detectors/adaptive.py", "episode/loop.py"):
        assert _numba_cache.PACKAGE / module in package
    assert package == set(_numba_cache.sources())
    monkeypatch.setattr(_numba_cache, "_EXTRA", {})
    locator = _PackageCacheLocator.__new__(_PackageCacheLocator)
    before = locator.get_source_stamp()
    outside = tmp_path / "mine.py"
    outside.write_text("x = 1\n")
    _numba_cache.add_source(outside, "mine")
    assert locator.get_source_stamp() == before


OUTSIDE_RECORDS = """
from typing import NamedTuple


class MineSettings(NamedTuple):
    k: float
"""


def test_a_signature_carrying_an_outside_detectors_types_is_keyed_by_its_source(tmp_path, monkeypatch) -> None:
    """The step loop's cache key: numba's own for the package's types; with a type of a module outside the
    package, also that module's name and text (an edit recompiles, a copy elsewhere does not), so the
    entries with and without it stand side by side in one index."""
    import importlib

    (tmp_path / "mine_records.py").write_text(OUTSIDE_RECORDS)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(_numba_cache, "_EXTRA", {})
    mine = importlib.import_module("mine_records")
    _numba_cache.add_source(tmp_path / "mine_records.py", "mine_records")
    kin = numba.typeof(AnalyticModel(ArmParams()).kinematics)
    own = (kin, numba.typeof(np.zeros(3)))
    theirs = (kin, numba.types.Tuple((numba.types.ListType(numba.typeof(mine.MineSettings(1.0))),)))
    cache, codegen = loop.run_chunk._cache, loop.run_chunk.targetctx.codegen()
    numba_key = type(cache)._index_key.numba_key
    assert _numba_cache.outside_key(own) == ""
    assert cache._index_key(own, codegen) == numba_key(cache, own, codegen)
    keyed = cache._index_key(theirs, codegen)
    assert keyed[:-1] == numba_key(cache, theirs, codegen) and len(keyed[-1]) == 64
    (tmp_path / "mine_records.py").write_text(OUTSIDE_RECORDS + "# edited\n")
    assert cache._index_key(theirs, codegen) != keyed
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "elsewhere" / "mine_records.py").write_text(OUTSIDE_RECORDS)
    monkeypatch.setattr(_numba_cache, "_EXTRA", {})
    _numba_cache.add_source(tmp_path / "elsewhere" / "mine_records.py", "mine_records")
    assert cache._index_key(theirs, codegen) == keyed


USER_DETECTOR = '''
import numpy as np


class PlainMomentum:
    """The momentum observer (eqs. 3.2-3.7) in plain numpy, as a user would write a detector."""

    def __init__(self, model, dt_s):
        self.model, self.dt = model, dt_s
        self.p0, self.integral = None, np.zeros(model.n)

    def update(self, q, qd, tau):
        p, beta = self.model.momentum(q, qd), self.model.beta(q, qd)
        if self.p0 is None:
            self.p0 = p
        r = 50.0 * (p - self.p0 - self.integral)
        self.integral = self.integral + self.dt * (tau - beta + r)
        return r
'''


def test_a_users_plain_python_detector_runs_beside_the_built_in_ones(tmp_path, monkeypatch) -> None:
    from detector.detectors import PythonConfig

    (tmp_path / "user_detector.py").write_text(USER_DETECTOR)
    monkeypatch.syspath_prepend(str(tmp_path))
    cfg = EpisodeConfig(duration_s=1.5, pushes=(Push(0.5, 0.5, (-25.0, 5.0, 0.0)),))
    specs = [DetectorSpec("momentum"), DetectorSpec("python", PythonConfig("user_detector:PlainMomentum"), name="mine")]
    res = run_episode(cfg, specs)
    mine, builtin = res.detectors["mine"], res.detectors["momentum"]
    np.testing.assert_allclose(mine.residual, builtin.residual, atol=1e-9)
    assert mine.metrics.pushes[0].detected and mine.metrics.pushes[0].delay_ms == builtin.metrics.pushes[0].delay_ms
    with pytest.raises(DetectorError, match=r"module 'user_detector' .* has no class or function 'Nothing'"):
        run_episode(cfg, [DetectorSpec("python", PythonConfig("user_detector:Nothing"))])
