"""The detectors: momentum observer, the paper's adaptive residual and the acceleration-free one.

Closed-form references where the physics gives one (the first-order response to a constant external
torque, on MuJoCo's arm and on an arm integrated from the model's own Newton-Euler dynamics), the momentum
observer as the reference of the adaptive residual with frozen parameters, and the interface: a block
through ``run`` is the same as its samples through ``update``, and a plain-Python detector runs through
``run`` like the built-ins. Parametrized over the paper's 3R and a 7-joint chain.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import mujoco
import numpy as np
import pytest

from detector import AnalyticModel, ArmParams, DivergenceError, InvalidParameterError
from detector.detectors import (
    DETECTOR_KINDS,
    AdaptiveConfig,
    AdaptiveResidual,
    Detector,
    Divergence,
    MomentumConfig,
    MomentumObserver,
    PaperAdaptiveResidual,
    PaperConfig,
    PythonDetector,
)
from detector.robot.mjcf import to_mjcf
from detector.robot.registry import load_robot

DT = 1e-3
ROBOTS = ["arm3r", "chain7"]


def _wrong(arm: ArmParams, error: float = 0.3) -> ArmParams:
    """The arm with masses, centres of mass and inertias ``error`` off (the detectors' nominal model)."""
    scale = (1.0 + error,) * len(arm.masses)
    return replace(arm, mass_scale=scale, com_scale=scale, inertia_scale=scale)


def _computed_torque(model: AnalyticModel, q, qd, q_des, qd_des, qdd_des) -> np.ndarray:
    """``tau = M (qdd_des + kp e + kd e_dot) + C qd + G + f_v qd``: every joint a stable 2nd-order loop."""
    command = qdd_des + 100.0 * (q_des - q) + 20.0 * (qd_des - qd)
    return model.mass_matrix(q) @ command + model.inverse_dynamics(q, qd, np.zeros(model.n))


def _simulate(arm: ArmParams, duration_s: float, tau_ext=None, onset_s: float = 0.0, amplitude: float = 0.0):
    """q, qd, tau (N x n) of the arm under computed torque around q_home (plus ``amplitude`` rad of sine
    motion on every joint), with the constant joint torque ``tau_ext`` from ``onset_s`` on.

    The plant is the model's own forward dynamics ``M qdd = tau + tau_ext - (C qd + G + f_v qd)`` (mass
    matrix and Newton-Euler inverse dynamics, not the momentum kernels the detectors use), integrated like
    MuJoCo's semi-implicit Euler: ``qd += dt qdd``, then ``q += dt qd``.
    """
    model = AnalyticModel(arm)
    n = model.n
    q0 = np.array(arm.q_home)
    q, qd = q0.copy(), np.zeros(n)
    ext = np.zeros(n) if tau_ext is None else np.asarray(tau_ext, dtype=float)
    steps = round(duration_s / DT)
    out = np.zeros((3, steps, n))
    w, phase = 2.0, np.arange(n)
    for k in range(steps):
        t = k * DT
        s, c = np.sin(w * t + phase) - np.sin(phase), np.cos(w * t + phase)
        tau = _computed_torque(
            model, q, qd, q0 + amplitude * s, amplitude * w * c, -amplitude * w * w * (s + np.sin(phase))
        )
        out[:, k] = q, qd, tau
        push = ext if t >= onset_s else 0.0
        qdd = np.linalg.solve(model.mass_matrix(q), tau + push - model.inverse_dynamics(q, qd, np.zeros(n)))
        qd = qd + DT * qdd
        q = q + DT * qd
    return out[0], out[1], out[2]


def _simulate_mujoco(arm: ArmParams, duration_s: float, tau_ext, onset_s: float):
    """As :func:`_simulate` (held, no motion) but MuJoCo steps the arm, the torque pushed as ``qfrc_applied``."""
    mj = mujoco.MjModel.from_xml_string(to_mjcf(arm))
    data = mujoco.MjData(mj)
    control = AnalyticModel(arm)
    q0 = np.array(arm.q_home)
    data.qpos[:] = q0
    mujoco.mj_forward(mj, data)
    steps = round(duration_s / DT)
    out = np.zeros((3, steps, len(q0)))
    zero = np.zeros(len(q0))
    for k in range(steps):
        q, qd = data.qpos.copy(), data.qvel.copy()
        tau = _computed_torque(control, q, qd, q0, zero, zero)
        out[:, k] = q, qd, tau
        data.ctrl[:] = tau
        data.qfrc_applied[:] = tau_ext if k * DT >= onset_s else 0.0
        mujoco.mj_step(mj, data)
    return out[0], out[1], out[2]


def _run(det: Detector, q, qd, tau, log_every: int = 1, edges: tuple[int, ...] = ()):
    """Residual, gate, X_hat log and divergences of ``det`` over the stream, in blocks cut at ``edges``."""
    m, n = q.shape
    r, adapting = np.zeros((m, n)), np.zeros(m, dtype=bool)
    x = np.zeros((det.logged_rows(m, log_every), det.parameters.size)) if det.parameters is not None else None
    cuts = [0, *edges, m]
    divergences, row = [], 0
    for a, b in itertools.pairwise(cuts):
        rows = det.logged_rows(b - a, log_every)
        block_x = None if x is None else np.zeros((rows, x.shape[1]))
        divergences.append(det.run(q[a:b], qd[a:b], tau[a:b], r[a:b], adapting[a:b], block_x, log_every))
        if x is not None:
            x[row : row + rows] = block_x
        row += rows
    return r, adapting, x, divergences


@pytest.fixture(scope="module", params=ROBOTS)
def wrong_model_stream(request):
    """2 s of sine motion of an arm whose detectors' model is 30 % off, no push."""
    arm = load_robot(request.param)
    return arm, _simulate(arm, 2.0, amplitude=0.3)


# ---------------------------------------------------------------- closed-form references
@pytest.mark.parametrize(
    ("robot", "plant", "k"), [("arm3r", "mujoco", 20.0), ("arm3r", "mujoco", 50.0), ("chain7", "model", 50.0)]
)
def test_constant_push_gives_the_first_order_response(robot: str, plant: str, k: float) -> None:
    """With an exact model, r(t) = tau_ext (1 - exp(-K t)) for a constant external torque (eqs. 3.5, 3.7)."""
    arm = load_robot(robot)
    n = len(arm.masses)
    # A torque the arm's own inertia scales (3 rad/s^2 and -2 rad/s^2 on alternate joints): the
    # controller then yields by 0.03 rad on every joint, whatever the link.
    onset = 0.3
    tau_ext = AnalyticModel(arm).mass_matrix(np.array(arm.q_home)) @ np.where(np.arange(n) % 2 == 0, 3.0, -2.0)
    simulate = _simulate_mujoco if plant == "mujoco" else _simulate
    q, qd, tau = simulate(arm, 0.6, tau_ext, onset)
    r, adapting, _, _ = _run(MomentumObserver(AnalyticModel(arm), DT, MomentumConfig(k=k)), q, qd, tau)
    assert not adapting.any()
    t = np.arange(len(q)) * DT
    t_rel = np.maximum(t - onset, 0.0)
    closed_form = tau_ext * (1.0 - np.exp(-k * t_rel))[:, None]
    # The discrete filter (1 - k dt)^N against exp(-k N dt) differs by at most k dt / (2e) of tau_ext
    # (0.92 % for k = 50), plus the O(dt) mismatch between the observer's Euler sum and the plant's Euler
    # (0.2 % allowed). Measured: 0.37 % (k = 20), 0.94 % (k = 50, both arms) of max |tau_ext|.
    atol = (k * DT / (2.0 * math.e) + 2e-3) * np.abs(tau_ext).max()
    np.testing.assert_allclose(r, closed_form, atol=atol)


def test_adaptive_with_frozen_parameters_is_the_momentum_observer(wrong_model_stream) -> None:
    """gamma = 0: r = Phi X - z is, to round-off, the momentum observer's residual, and X_hat never moves."""
    arm, (q, qd, tau) = wrong_model_stream
    model = AnalyticModel(_wrong(arm))
    r_mom, _, _, _ = _run(MomentumObserver(model, DT), q, qd, tau)
    adaptive = AdaptiveResidual(model, DT, AdaptiveConfig(gamma=0.0))
    r_ada, adapting, x, _ = _run(adaptive, q, qd, tau)
    assert np.abs(r_mom).max() > 1.0  # the wrong model shows
    assert adapting.any()  # the gate opened: the step ran, with gamma = 0
    np.testing.assert_allclose(r_ada, r_mom, atol=1e-9)
    # With gamma = 0 and X_hat = X_0 the step subtracts exactly 0: the parameters stay to the bit.
    np.testing.assert_array_equal(x, np.broadcast_to(model.parameters(), x.shape))


def test_exact_model_keeps_every_residual_quiet(wrong_model_stream) -> None:
    arm, (q, qd, tau) = wrong_model_stream
    model = AnalyticModel(arm)
    for cls in (MomentumObserver, PaperAdaptiveResidual, AdaptiveResidual):
        r, _, _, _ = _run(cls(model, DT), q, qd, tau)
        # The O(dt) floor between the observers' discretizations and the plant's Euler step, 1e-4 of the
        # largest torque (measured 2e-5 on the 3R, 6e-5 on the chain); the paper's residual differences the
        # velocity, which the semi-implicit step makes exact (measured < 1e-14 N m).
        atol = 1e-9 if cls is PaperAdaptiveResidual else 1e-4 * np.abs(tau).max()
        np.testing.assert_allclose(r, 0.0, atol=atol, err_msg=cls.name)


def test_adaptive_learns_a_wrong_model(wrong_model_stream) -> None:
    arm, (q, qd, tau) = wrong_model_stream
    r, _, _, _ = _run(AdaptiveResidual(AnalyticModel(_wrong(arm)), DT), q, qd, tau)
    r_fixed, _, _, _ = _run(MomentumObserver(AnalyticModel(_wrong(arm)), DT), q, qd, tau)
    late = slice(len(q) // 2, None)
    assert np.abs(r[late]).max() < 0.2 * np.abs(r_fixed[late]).max()


# ---------------------------------------------------------------- the interface
@pytest.mark.parametrize("kind", ["momentum", "paper", "adaptive"])
def test_run_on_blocks_equals_update_sample_by_sample(kind: str, wrong_model_stream) -> None:
    arm, (q, qd, tau) = wrong_model_stream
    cls, _ = DETECTOR_KINDS[kind]
    model = AnalyticModel(_wrong(arm))
    blocks = cls(model, DT)
    r, adapting, x, divergences = _run(blocks, q, qd, tau, log_every=7, edges=(1, 2, 500, 1333))
    assert divergences == [None] * 5
    single = cls(model, DT)
    for i in range(len(q)):
        # The same compiled loop on the same numbers: equal to the bit (this is not a round-off tolerance).
        np.testing.assert_array_equal(single.update(q[i], qd[i], tau[i]), r[i])
        assert single.adapting == adapting[i]
        if x is not None and i % 7 == 0:
            np.testing.assert_array_equal(single.parameters, x[i // 7])
    assert blocks.samples == single.samples == len(q)
    assert blocks.time_s == pytest.approx(len(q) * DT, abs=1e-12)
    if kind != "momentum":
        assert adapting.any()


class _Lowpass(Detector):
    """A user's detector in plain Python: r = low-pass of (tau - G(q)), frozen 'parameters' it adapts."""

    name = "lowpass"

    def __init__(self, model: AnalyticModel, dt_s: float) -> None:
        super().__init__(model, dt_s)
        self.r = np.zeros(model.n)
        self.x = np.zeros(2)

    def update(self, q, qd, tau):
        self.r = self.r + 0.1 * (tau - self.model.gravity(q) - self.r)
        self.x = self.x + 1.0
        return self.r

    @property
    def parameters(self):
        return self.x.copy()


class _Plain:
    """Not a Detector at all: an object with update(q, qd, tau)."""

    def __init__(self) -> None:
        self.calls = 0

    def update(self, q, qd, tau):
        self.calls += 1
        if self.calls == 300:
            raise DivergenceError("the plain detector gave up at its 300th sample")
        return np.asarray(tau) * 0.5


def test_a_plain_python_detector_runs_through_run(wrong_model_stream) -> None:
    arm, (q, qd, tau) = wrong_model_stream
    model = AnalyticModel(arm)
    m = 1000
    det = _Lowpass(model, DT)
    r, adapting, x, divergences = _run(det, q[:m], qd[:m], tau[:m], log_every=10, edges=(3, 400))
    assert divergences == [None] * 3 and det.samples == m
    expected = np.zeros(model.n)
    for i in range(m):
        expected = expected + 0.1 * (tau[i] - model.gravity(q[i]) - expected)
        np.testing.assert_allclose(r[i], expected, atol=1e-12)
    np.testing.assert_allclose(x[:, 0], np.arange(1, m + 1, 10), atol=0)
    assert not adapting.any()

    plain = PythonDetector(_Plain(), DT)
    r, _, _, divergences = _run(plain, q[:m], qd[:m], tau[:m], edges=(500,))
    first = divergences[0]
    assert isinstance(first, Divergence) and first.sample == 299 and first.parameter == -1
    assert first.time_s == pytest.approx(0.299, abs=1e-12) and "300th sample" in first.message
    assert divergences[1] is first  # stopped: later calls return the same record without running
    np.testing.assert_allclose(r[:299], 0.5 * tau[:299], atol=0)
    assert np.isnan(r[299:]).all()
    with pytest.raises(DivergenceError, match="300th sample"):
        plain.update(q[0], qd[0], tau[0])


@pytest.mark.parametrize("kind", ["paper", "adaptive"])
def test_divergence_is_reported_with_the_parameter(kind: str, wrong_model_stream) -> None:
    arm, (q, qd, tau) = wrong_model_stream
    model = AnalyticModel(_wrong(arm, error=-0.5))
    if kind == "paper":  # k = 20 makes eq. 3.9 run away (its r_dot term grows with k)
        det, name, limit = PaperAdaptiveResidual(model, DT, PaperConfig(k=20.0)), "paper's adaptive residual", 1e4
    else:  # a limit just above the nominal parameters, which the adaptation to the heavier arm crosses
        limit = 1.1 * np.abs(model.parameters()).max()
        det, name = AdaptiveResidual(model, DT, AdaptiveConfig(divergence_limit=limit)), "adaptive residual"
    r, _, x, divergences = _run(det, q, qd, tau, edges=(1000,))
    d = divergences[0]
    assert isinstance(d, Divergence), "expected a divergence"
    assert divergences[1] is d and det.divergence is d
    assert abs(d.value) > limit and d.name == model.base.names[d.parameter]
    # X_hat was within the limit at the sample before, and the detector stopped at this one.
    assert np.all(np.abs(x[d.sample - 1]) <= limit)
    assert np.isnan(x[d.sample :]).all() and np.isnan(r[d.sample :]).all() and np.isfinite(r[: d.sample]).all()
    assert d.time_s == pytest.approx(d.sample * DT, abs=1e-12)
    assert d.message.startswith(f"the {name} diverged at t = {d.time_s:.3f} s: X_hat[{d.parameter}] ({d.name}) = ")
    with pytest.raises(DivergenceError, match=rf"X_hat\[{d.parameter}\]"):
        det.update(q[0], qd[0], tau[0])


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: MomentumConfig(k=-1.0), r"^MomentumConfig\.k must be > 0, got -1\.0$"),
        (lambda: MomentumConfig(k=(50.0, -1.0, 50.0)), r"^MomentumConfig\.k\[1\] must be > 0, got -1\.0$"),
        (lambda: MomentumConfig(k=float("nan")), r"^MomentumConfig\.k must be finite"),
        (lambda: MomentumConfig(k=()), r"^MomentumConfig\.k must be a number or one per joint, got \[\]$"),
        (lambda: PaperConfig(lambda1=0.0), r"^PaperConfig\.lambda1 must be > 0"),
        (lambda: AdaptiveConfig(gamma=-3.0), r"^AdaptiveConfig\.gamma must be >= 0"),
        (
            lambda: MomentumObserver(AnalyticModel(load_robot("chain7")), DT, MomentumConfig(k=(50.0, 50.0, 50.0))),
            r"^MomentumConfig\.k must have one entry per joint \(7\), got \[50\.0, 50\.0, 50\.0\]$",
        ),
        (
            lambda: AdaptiveResidual(AnalyticModel(), DT, thresholds=(2.0, 0.0, 2.0)),
            r"^AdaptiveResidual\.thresholds\[1\] must be > 0, got 0\.0$",
        ),
        (
            lambda: AdaptiveResidual(AnalyticModel(), 1e-3, AdaptiveConfig(gamma=2500.0)),
            r"gamma = 2500 1/s is unstable at the detector's dt = 0\.001 s",
        ),
        (
            lambda: MomentumObserver(AnalyticModel(), 0.1),
            r"^MomentumConfig\.k = 50 1/s is unstable at the detector's dt = 0\.1 s",
        ),
        (lambda: MomentumObserver(AnalyticModel(), -1e-3), r"^MomentumObserver\.dt_s must be > 0, got -0\.001$"),
        (
            lambda: PythonDetector(object(), DT),
            r"^PythonDetector needs an object with update\(q, qd, tau\), got object$",
        ),
    ],
)
def test_bad_detector_settings_are_rejected(make, message: str) -> None:
    with pytest.raises(InvalidParameterError, match=message):
        make()


def test_bad_blocks_are_rejected() -> None:
    det = AdaptiveResidual(AnalyticModel(), DT)
    q = np.zeros((10, 3))
    good = {"q": q, "qd": q, "tau": q, "residual": np.zeros((10, 3)), "adapting": np.zeros(10, dtype=bool)}
    for key, bad, message in [
        ("q", np.zeros((10, 7)), r"AdaptiveResidual\.run\.q must have one column per joint of the model \(3\), got 7"),
        (
            "tau",
            np.zeros((9, 3)),
            r"AdaptiveResidual\.run\.tau must be a float64 array of shape \(10, 3\), got float64",
        ),
        ("qd", np.zeros((3, 10)).T, r"AdaptiveResidual\.run\.qd must be C-contiguous"),
        ("adapting", np.zeros(10), r"AdaptiveResidual\.run\.adapting must be a bool or uint8 array of shape \(10,\)"),
    ]:
        with pytest.raises(InvalidParameterError, match=message):
            det.run(**{**good, key: bad})
    with pytest.raises(InvalidParameterError, match=r"AdaptiveResidual\.run\.parameters must be .* of shape \(4, 21\)"):
        det.run(**good, parameters=np.zeros((3, 18)), log_every=3)
    with pytest.raises(InvalidParameterError, match=r"AdaptiveResidual\.run\.log_every must be a whole number >= 1"):
        det.run(**good, log_every=0)
    assert det.samples == 0  # nothing ran


def test_uint8_gate_and_a_log_period() -> None:
    q, qd, tau = _simulate(ArmParams(), 0.05, amplitude=0.2)
    m = len(q)
    det = AdaptiveResidual(AnalyticModel(_wrong(ArmParams())), DT)
    r, gate, x = np.zeros((m, 3)), np.zeros(m, dtype=np.uint8), np.zeros((math.ceil(m / 4), 21))
    assert det.run(q, qd, tau, r, gate, x, log_every=4) is None
    assert set(np.unique(gate)) <= {0, 1} and gate[1:].all()  # the warm-up: the gate is open
    assert not np.isnan(x).any()
