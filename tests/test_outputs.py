"""Evaluation and outputs for any number of joints: events, identification, metrics, summary, figures, recording.

A full episode of a 7-joint arm needs the generic episode loop; these tests build its result from a
synthetic residual record instead (the true ``tau_ext = J_c^T F`` of the pushes plus a bias), which is
all the evaluation and the writers read.
"""

from __future__ import annotations

import numpy as np
import pytest

from detector.episode.run import DetectorSpec, DetectorTrace, EpisodeConfig, EpisodeResult
from detector.evaluation.events import estimate_force, find_events, link_contact_point
from detector.evaluation.metrics import EpisodeTruth, ResidualRecord, evaluate
from detector.evaluation.thresholds import calibrate_thresholds, paper_thresholds, validate_thresholds
from detector.exceptions import InvalidParameterError
from detector.io.summary import push_table, validate_summary
from detector.model.dynamics import AnalyticModel
from detector.robot.arm import ArmParams, random_chain
from detector.sim.pushes import Push

N = 7
CHAIN = random_chain(N, seed=N)
PUSHES = (Push(0.5, 0.4, (12.0, -6.0, 9.0), "ee"), Push(1.2, 0.4, (-15.0, 10.0, 5.0), "link4"))


def _score(t, r, thresholds, pushes, q, model, settle_s, **truth):
    """``evaluate`` of one record (``truth``: merge_gap_s, arming, load_changes of :class:`EpisodeTruth`)."""
    return evaluate(ResidualRecord(t, r, thresholds, q, model), EpisodeTruth(pushes, settle_s, **truth))


@pytest.fixture(scope="module")
def model() -> AnalyticModel:
    return AnalyticModel(CHAIN)


def _configurations(n: int, count: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-np.pi, np.pi, (count, n))


@pytest.mark.parametrize("point", ["ee", "link7", "link5", "link3"])
def test_identification_recovers_a_force_the_link_can_feel_in_full(model: AnalyticModel, point: str) -> None:
    """r = J_c^T F gives F back wherever J_c has rank 3 (here links 3 to 7 of the seeded chain)."""
    link = model.arm.point(point).link + 1
    q = _configurations(N, 20, seed=link)
    force = np.random.default_rng(1).normal(0.0, 10.0, (20, 3))
    jac = model.point_jacobians(q, link_contact_point(model.arm, link))
    assert np.all(np.linalg.matrix_rank(jac) == 3)
    r = np.einsum("nij,ni->nj", jac, force)
    np.testing.assert_allclose(estimate_force(model, q, r, link), force, atol=1e-9)


def test_identification_on_a_proximal_link_is_the_least_norm_force(model: AnalyticModel) -> None:
    """On link 1 only joint 1 moves: J_c has rank 1 and F_hat is F's part along the point's motion."""
    q = _configurations(N, 10, seed=3)
    force = np.array([5.0, -3.0, 8.0])
    jac = model.point_jacobians(q, "link1")
    assert np.all(np.linalg.matrix_rank(jac) == 1)
    f_hat = estimate_force(model, q, np.einsum("nij,i->nj", jac, force), link=1)
    u = jac[:, :, 0] / np.linalg.norm(jac[:, :, 0], axis=1, keepdims=True)  # the direction link 1 moves in
    np.testing.assert_allclose(f_hat, np.sum(u * force, axis=1, keepdims=True) * u, atol=1e-9)


def test_identification_of_the_paper_arm_is_the_inverse_jacobian() -> None:
    """The 3R end-effector: J is square, F_hat = J^-T r (an independent solve)."""
    model = AnalyticModel()
    q = _configurations(3, 10, seed=4)
    r = np.random.default_rng(5).normal(0.0, 5.0, (10, 3))
    expected = np.linalg.solve(np.swapaxes(model.ee_jacobians(q), 1, 2), r[:, :, None])[:, :, 0]
    np.testing.assert_allclose(estimate_force(model, q, r), expected, rtol=1e-9, atol=1e-9)


def test_identification_refuses_what_does_not_fit(model: AnalyticModel) -> None:
    with pytest.raises(InvalidParameterError, match=r"residual must be N x 7 for the 7-joint arm, got shape \(1, 3\)"):
        estimate_force(model, np.zeros(N), np.zeros(3))
    with pytest.raises(InvalidParameterError, match=r"link of the 7-joint arm 'chain7' \(1 to 7\), got 8"):
        estimate_force(model, np.zeros(N), np.zeros(N), link=8)


def test_events_and_isolation_for_seven_joints() -> None:
    t = np.arange(10) / 10
    r = np.zeros((10, N))
    r[2:5, 1] = [3.0, -5.0, 2.5]
    r[3, 5] = 2.5
    r[7, 6] = -4.0
    events = find_events(t, r, np.full(N, 2.0))
    assert [(e.onset_s, e.end_s, e.joints, e.isolated_link) for e in events] == [
        (0.2, 0.5, (2, 6), 6),
        (0.7, 0.8, (7,), 7),
    ]
    assert events[0].peak_residual == (0.0, -5.0, 0.0, 0.0, 0.0, 2.5, 0.0)


def test_thresholds_for_n_joints() -> None:
    assert validate_thresholds("spec", 1.5, n=N) == (1.5,) * N
    assert paper_thresholds(N) == (2.0,) * N
    with pytest.raises(InvalidParameterError, match=r"spec\.thresholds must have 7 entries, got \[1\.0, 2\.0, 3\.0\]"):
        validate_thresholds("spec", (1.0, 2.0, 3.0), n=N)
    with pytest.raises(InvalidParameterError, match=r"spec\.thresholds\[6\] must be > 0, got -1\.0"):
        validate_thresholds("spec", (1.0,) * 6 + (-1.0,), n=N)
    m_r = np.array([1.0, 0.5, 0.25, 0.0, 2.0, 1e-15, 0.1])
    np.testing.assert_allclose(calibrate_thresholds(m_r), [2.2, 1.1, 0.55, 0.1, 4.4, 0.1, 0.22], atol=1e-12)


def _synthetic(model: AnalyticModel, dt: float = 0.005, duration: float = 2.0, bias: float = 0.3):
    """A 7-joint record: q a slow motion, the true tau_ext of PUSHES, and a residual = tau_ext + bias."""
    t = np.arange(round(duration / dt)) * dt
    q = np.array(CHAIN.q_home) + 0.3 * np.sin(np.outer(t, np.arange(1, N + 1)) * 0.7)
    tau_ext = np.zeros((len(t), N))
    force = np.zeros((len(t), 3))
    for push in PUSHES:
        on = (t >= push.onset_s - 1e-9) & (t < push.end_s - 1e-9)
        jac = model.point_jacobians(q[on], push.point)
        tau_ext[on] += np.einsum("nij,i->nj", jac, np.asarray(push.force_world))
        force[on] += push.force_world
    residual = tau_ext + bias * np.sin(np.outer(t, np.ones(N)) * 3.0)
    return t, q, tau_ext, force, residual


def test_metrics_of_pushes_on_two_links(model: AnalyticModel) -> None:
    t, q, tau_ext, _, residual = _synthetic(model)
    thresholds = np.full(N, 1.0)
    m = _score(t, residual, 1.0, PUSHES, q, model, settle_s=0.2)
    assert m.thresholds == (1.0,) * N
    ee, link4 = m.pushes
    assert (ee.point, ee.link, link4.point, link4.link) == ("ee", 7, "link4", 4)
    # Which joints cross, independently: those whose true torque plus the bias leaves the threshold.
    for push, metrics in zip(PUSHES, m.pushes, strict=True):
        on = (t >= push.onset_s - 1e-9) & (t < push.end_s + 0.2 - 1e-9)
        crossed = tuple(int(j) + 1 for j in np.flatnonzero(np.any(np.abs(residual[on]) > thresholds, axis=0)))
        assert metrics.detected and metrics.delay_ms == 0.0 and metrics.joints == crossed
        assert metrics.isolated_link == max(crossed)
    assert link4.isolated_link == 4 and link4.isolation_correct
    assert max(ee.joints) == 7 and ee.isolation_correct
    # Identification: the residual is tau_ext + bias, so F_hat - F = (J_c^T)^+ bias, computed apart here.
    for push, metrics in zip(PUSHES, m.pushes, strict=True):
        late = (t >= push.onset_s + push.duration_s / 2 - 1e-9) & (t < push.end_s - 1e-9)
        jac = model.point_jacobians(q[late], push.point)[:, :, : metrics.link]
        bias = (residual - tau_ext)[late][:, : metrics.link]
        err = np.stack([np.linalg.lstsq(j.T, b, rcond=None)[0] for j, b in zip(jac, bias, strict=True)])
        expected = np.sqrt(np.mean(np.sum(err**2, axis=1)))
        np.testing.assert_allclose(metrics.force_estimate_error_N, expected, rtol=1e-9, atol=1e-12)
        assert metrics.force_estimate_error_isolated_N == metrics.force_estimate_error_N
    # The envelope is the bias outside the push windows.
    outside = np.ones(len(t), dtype=bool)
    for push in PUSHES:
        outside &= ~((t >= push.onset_s - 1e-9) & (t < push.end_s + 0.2 - 1e-9))
    np.testing.assert_allclose(m.contact_free_max_abs_residual, np.abs(residual[outside]).max(axis=0), atol=0)
    assert m.false_alarms.count == 0


def test_a_wrong_isolation_is_told_and_identified_at_the_isolated_link(model: AnalyticModel) -> None:
    """A push on link 4 seen as on link 5 (a residual on joint 5 above its threshold): isolation is wrong,
    and F_hat at link 5's point differs from F_hat at link 4's."""
    t, q, _, _, residual = _synthetic(model)
    residual = residual.copy()
    on = (t >= 1.2) & (t < 1.6)
    residual[on, 4] = 3.0
    m = _score(t, residual, 1.0, PUSHES, q, model, settle_s=0.2)
    push = m.pushes[1]
    assert push.isolated_link == 5 and push.isolation_correct is False
    late = (t >= 1.4 - 1e-9) & (t < 1.6 - 1e-9)
    f_hat = estimate_force(model, q[late], residual[late], 5)
    expected = np.sqrt(np.mean(np.sum((f_hat - np.asarray(PUSHES[1].force_world)) ** 2, axis=1)))
    np.testing.assert_allclose(push.force_estimate_error_isolated_N, expected, rtol=1e-12)
    assert push.force_estimate_error_isolated_N > push.force_estimate_error_N + 1.0


def test_evaluate_refuses_what_does_not_fit(model: AnalyticModel) -> None:
    t, q, _, _, residual = _synthetic(model)
    with pytest.raises(InvalidParameterError, match=r"q_sensed must be M x 7 for the 7-joint model, got \(400, 3\)"):
        _score(t, residual[:, :3], 1.0, PUSHES, q[:, :3], model, settle_s=0.2)
    with pytest.raises(
        InvalidParameterError,
        match=r"^detector 'detector': its residual has 3 entries; it must have 7 \(one per joint of the 7-joint arm\) "
        r"or 1 \(one number\)$",
    ):
        _score(t, residual[:, :3], 1.0, PUSHES, q, model, settle_s=0.2)
    with pytest.raises(InvalidParameterError, match=r"thresholds must be one number or 7 \(one per joint\)"):
        _score(t, residual, (1.0, 1.0, 1.0), PUSHES, q, model, settle_s=0.2)
    with pytest.raises(InvalidParameterError, match="has no contact point 'link9'"):
        _score(t, residual, 1.0, (Push(0.5, 0.4, (1.0, 0.0, 0.0), "link9"),), q, model, settle_s=0.2)


@pytest.fixture(scope="module")
def seven_joint_result(model: AnalyticModel) -> EpisodeResult:
    t, q, tau_ext, force, residual = _synthetic(model, dt=0.001)
    config = EpisodeConfig(duration_s=2.0, arm=CHAIN, controller_arm=CHAIN, pushes=PUSHES)
    traces = {}
    for name, scale in (("momentum", 1.0), ("adaptive", 0.8)):
        r = residual * scale
        metrics = _score(t, r, 1.0, PUSHES, q, model, settle_s=0.2)
        traces[name] = DetectorTrace(
            spec=DetectorSpec("momentum", name=name, thresholds=1.0),
            t=t,
            residual=r,
            parameters=None,
            adapting=np.zeros(len(t), dtype=bool),
            q_sensed=q,
            metrics=metrics,
            base_names=model.base.names,
        )
    ee = model.point_positions(q)
    zeros = np.zeros_like(q)
    return EpisodeResult(
        config=config,
        t=t,
        q=q,
        qd=np.gradient(q, t, axis=0),
        q_sensed=q,
        qd_sensed=zeros,
        q_des=q,
        qd_des=zeros,
        qdd_des=zeros,
        tau=zeros,
        tau_ext=tau_ext,
        force=force,
        ee=ee,
        ee_des=ee,
        detectors=traces,
        wall_time_s=1.0,
        mujoco_warnings={},
    )


def test_summary_shape_and_push_table_for_seven_joints(seven_joint_result: EpisodeResult) -> None:
    from detector.io.summary import _json

    dets = {name: {"kind": "momentum", **tr.metrics.to_dict()} for name, tr in seven_joint_result.detectors.items()}
    summary = _json({"scenario": {}, "parameters": {}, "software": {}, "wall_time_s": 1.0, "detectors": dets})
    summary["robot"] = {"name": "chain7", "joints": N, "points": [p.name for p in CHAIN.description().points]}
    assert validate_summary(summary) == []
    push = summary["detectors"]["momentum"]["pushes"][1]
    assert (push["point"], push["link"], push["isolated_link"], push["isolation_correct"]) == ("link4", 4, 4, True)
    assert len(push["peak_residual"]) == N
    summary["robot"]["joints"] = 3
    assert "detectors.momentum.thresholds: not a list of 3 (one per joint)" in validate_summary(summary)
    lines = push_table({"detectors": dets}).splitlines()
    assert lines[0] == "push  detector    detected  delay [ms]  joints         isolated  peak residual [N m]"
    assert lines[3].split()[:6] == ["2", "momentum", "yes", "0", "1,2,3,4", "link"]
    assert len(lines[3].split()) == 7 + N
    assert lines[-1] == "pushes 1 at ee (link 7), 2 at link4 (link 4); ! isolated to another link"


def test_the_paper_table_keeps_its_layout() -> None:
    """Pushes at the end-effector of the 3R: the header and columns docs/reproduction.md quotes."""
    model = AnalyticModel(ArmParams())
    t = np.arange(200) * 0.01
    q = np.tile(ArmParams().q_home, (200, 1))
    r = np.zeros((200, 3))
    r[50:80] = [14.7, -1.1, -4.3]
    push = Push(0.5, 0.3, (-25.0, 5.0, 0.0))
    dets = {"momentum": {"kind": "momentum", **_score(t, r, 2.0, (push,), q, model, 0.2).to_dict()}}
    assert push_table({"detectors": dets}).splitlines() == [
        "push  detector    detected  delay [ms]  joints  peak residual [N m]",
        "1     momentum    yes                0  1,3      +14.70   -1.10   -4.30",
        "false alarms: momentum 0",
        "armed at: momentum 0.00 s",  # evaluate's default: armed from the first sample
    ]


@pytest.mark.slow
def test_figures_for_seven_joints_have_a_panel_per_joint(seven_joint_result: EpisodeResult, tmp_path) -> None:
    import matplotlib.image as mpimg

    from detector.io.figures import write_figures

    paths = write_figures(seven_joint_result, tmp_path)
    assert sorted(p.name for p in paths) == [
        "fig01_desired_ee.png",
        "fig02_external_force.png",
        "fig08_positions.png",
        "fig09_velocities_accelerations.png",
        "fig11_residuals.png",
    ]
    residuals = mpimg.imread(tmp_path / "fig11_residuals.png")
    # 7 rows of joint panels at 1.6 in each and 110 dpi: readable, not 7 lines squeezed into one panel.
    assert residuals.shape[0] >= 7 * 1.6 * 110 and residuals.shape[1] >= 2 * 4.6 * 110
    for path in paths:
        assert mpimg.imread(path)[..., :3].std() > 0.05, path.name


def test_recording_of_seven_joints(seven_joint_result: EpisodeResult, tmp_path) -> None:
    import rerun as rr

    from detector.io.recording import recording_entities, write_recording

    path = write_recording(seven_joint_result, tmp_path / "r.rrd")
    rows: dict[str, int] = {}
    for line in str(rr.chunk.RrdReader(path).store().summary()).splitlines():
        entity, rest = line.split(" rows=", 1)
        count, static = rest.split(" ", 1)
        if "static=False" in static:
            rows[entity] = rows.get(entity, 0) + int(count)
    expected = recording_entities(seven_joint_result)
    assert {f"/world/arm/link{i}" for i in range(1, N + 1)} <= set(expected)
    for entity, n in expected.items():
        assert rows[entity] == n, entity


def test_a_residual_of_one_number_takes_one_panel_of_the_grid(
    seven_joint_result: EpisodeResult, model: AnalyticModel, tmp_path, monkeypatch
) -> None:
    """Seven joints: a column per detector, a row per joint; the scalar detector's column has one panel,
    labelled r [W], and its other six are hidden."""
    from dataclasses import replace

    import detector.io.figures as figures

    base = seven_joint_result.detectors["momentum"]
    r = np.linalg.norm(base.residual, axis=1, keepdims=True)
    metrics = evaluate(ResidualRecord(base.t, r, 3.0, base.q_sensed, model, "norm", "W"), EpisodeTruth(PUSHES, 0.2))
    scalar = replace(base, residual=r, metrics=metrics)
    scalar.unit = "W"
    result = replace(seven_joint_result, detectors={"norm": scalar, **seven_joint_result.detectors})
    figs = []
    monkeypatch.setattr(figures, "_save", lambda fig, path: figs.append(fig) or path)
    figures.residuals_figure(result, tmp_path / "r.png", "test")
    grid = np.array(figs[0].axes[: 7 * 3]).reshape(7, 3)
    assert [ax.get_visible() for ax in grid[:, 0]] == [True] + [False] * 6
    assert grid[0, 0].get_ylabel() == "r [W]" and grid[0, 0].get_title() == "norm"
    assert all(ax.get_visible() for ax in grid[:, 1:].ravel())
    assert [ax.get_ylabel() for ax in grid[:, 1]] == [f"joint {k}\nr [N m]" for k in range(1, 8)]
