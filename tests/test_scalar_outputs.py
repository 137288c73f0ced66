"""A residual of one number in the outputs: summary.json, the console table, the figures, the recording,
the scoreboard and the sweep report.

A short real episode of the paper's arm gives the result; one more trace is the true power of the external
force, ``P = tau_ext . qd`` [W] (what an ideal energy-based residual converges to), a residual of one
number scored by ``evaluate`` like the episode's own.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from detector.episode.run import DetectorSpec, EpisodeConfig, EpisodeResult, run_episode
from detector.evaluation.metrics import ResidualRecord, evaluate
from detector.evaluation.scoreboard import score
from detector.exceptions import InvalidParameterError
from detector.io.scenario import builtin_scenarios
from detector.io.summary import push_table, summarize, validate_summary
from detector.model.dynamics import AnalyticModel
from detector.sim.pushes import Push
from detector.sweep.report import summarize_sweep, sweep_table

PUSH = Push(0.8, 0.3, (-25.0, 5.0, 0.0), "ee")
T_W = 0.5  # the power residual's threshold [W]


@pytest.fixture(scope="module")
def result() -> EpisodeResult:
    config = EpisodeConfig(duration_s=1.5, pushes=(PUSH,))
    out = run_episode(config, [DetectorSpec("momentum")])
    base = out.detectors["momentum"]
    power = np.sum(out.tau_ext * out.qd, axis=1, keepdims=True)  # the detector samples are the log's here
    record = ResidualRecord(base.t, power, T_W, base.q_sensed, AnalyticModel(config.arm), name="energy", unit="W")
    trace = replace(base, spec=DetectorSpec("momentum", name="energy"), residual=power)
    trace.metrics = evaluate(record, config.truth())
    trace.unit = "W"  # the attribute the episode's traces carry once they report a unit
    out.detectors["energy"] = trace
    return out


def _expected_delay_ms(result: EpisodeResult) -> float:
    """The first sample of the push window with |P| > T, independently of evaluate."""
    t, p = result.t, np.abs(np.sum(result.tau_ext * result.qd, axis=1))
    window = (t >= PUSH.onset_s - 1e-9) & (t < PUSH.end_s + result.config.settle_s - 1e-9) & (p > T_W)
    return float((t[np.flatnonzero(window)[0]] - PUSH.onset_s) * 1e3)


def test_summary_of_a_scalar_detector(result: EpisodeResult) -> None:
    summary = summarize(builtin_scenarios()["paper-collision"], result, "compiled")
    assert validate_summary(summary) == []
    energy, momentum = summary["detectors"]["energy"], summary["detectors"]["momentum"]
    assert (energy["per_joint"], energy["unit"], energy["thresholds"]) == (False, "W", [T_W])
    assert (momentum["per_joint"], momentum["unit"], len(momentum["thresholds"])) == (True, "N m", 3)
    (push,) = energy["pushes"]
    assert push["detected"] and push["delay_ms"] == pytest.approx(_expected_delay_ms(result), abs=1e-9)
    assert len(push["peak_residual"]) == 1 and len(energy["contact_free_max_abs_residual"]) == 1
    for key in ("isolated_link", "isolation_correct", "force_estimate_error_N", "force_estimate_error_isolated_N"):
        assert push[key] is None, key
    assert all(e["isolated_link"] is None for e in energy["events"])
    # The momentum observer of the same episode is isolated and identified as before.
    first = momentum["pushes"][0]
    assert first["isolated_link"] == max(first["joints"]) and first["force_estimate_error_N"] > 0
    # A document that says one number but carries three thresholds is not valid.
    energy["thresholds"] = [1.0, 1.0, 1.0]
    assert "detectors.energy.thresholds: not a list of 1 (the residual is one number)" in validate_summary(summary)


def test_push_table_prints_a_dash_for_what_one_number_cannot_say(result: EpisodeResult) -> None:
    summary = summarize(builtin_scenarios()["paper-collision"], result, "compiled")
    lines = push_table(summary).splitlines()
    assert lines[0] == "push  detector    detected  delay [ms]  joints  peak residual [N m]"
    row = lines[2].split()
    peak = summary["detectors"]["energy"]["pushes"][0]["peak_residual"][0]
    delay = f"{_expected_delay_ms(result):.0f}"
    assert row == ["1", "energy", "yes", delay, "-", f"{peak:+7.2f}".strip(), "W"]
    assert lines[1].split()[:4] == ["1", "momentum", "yes", lines[1].split()[3]] and len(lines[1].split()) == 8
    # With a push at another link the isolation column shows "-" for the scalar detector.
    for det in summary["detectors"].values():
        det["pushes"][0]["point"] = "link2"
    row = push_table(summary).splitlines()[2].split()
    assert row[4:6] == ["-", "-"]


def test_figures_draw_one_curve_for_one_number(result: EpisodeResult, tmp_path, monkeypatch) -> None:
    import detector.io.figures as figures

    figs = []
    monkeypatch.setattr(figures, "_save", lambda fig, path: figs.append(fig) or path)
    figures.residuals_figure(result, tmp_path / "r.png", "test")
    axes = figs[0].axes
    momentum, energy = axes  # one panel per detector on the 3R
    assert energy.get_ylabel() == "energy\nr [W]" and momentum.get_ylabel() == "momentum\nr [N m]"
    solid = [line.get_label() for line in energy.get_lines() if not line.get_label().startswith("_")]
    assert solid == ["r [W]"]  # no joint curves, no tau_ext

    # One curve and +-T, where the per-joint panel has 3 x (r, tau_ext) and 3 x +-T (the vertical lines
    # are the events).
    def kinds(ax):
        lines = ax.get_lines()
        curves = [line for line in lines if len(line.get_xdata()) > 2]
        levels = [float(line.get_ydata()[0]) for line in lines if np.ptp(line.get_ydata()) == 0]
        return len(curves), sorted(levels)

    assert kinds(energy) == (1, [-T_W, T_W])
    assert kinds(momentum) == (6, [-2.0] * 3 + [2.0] * 3)


@pytest.mark.slow
def test_all_figures_write_with_a_scalar_detector(result: EpisodeResult, tmp_path) -> None:
    import matplotlib.image as mpimg

    from detector.io.figures import write_figures

    paths = write_figures(result, tmp_path)
    assert "fig11_residuals.png" in {p.name for p in paths}
    for path in paths:
        assert mpimg.imread(path)[..., :3].std() > 0.05, path.name


def test_recording_holds_one_series_for_one_number(result: EpisodeResult, tmp_path) -> None:
    import rerun as rr

    from detector.io.recording import recording_entities, write_recording

    path = write_recording(result, tmp_path / "r.rrd")
    store = str(rr.chunk.RrdReader(path).store().summary())
    rows: dict[str, int] = {}
    for line in store.splitlines():
        entity, rest = line.split(" rows=", 1)
        count, static = rest.split(" ", 1)
        if "static=False" in static:
            rows[entity] = rows.get(entity, 0) + int(count)
    for entity, n in recording_entities(result).items():
        assert rows[entity] == n, entity
    assert rows["/plots/residual/energy"] == len(result.detectors["energy"].t)


def test_a_residual_of_another_width_is_refused_by_the_writers(result: EpisodeResult, tmp_path) -> None:
    from detector.io.figures import residuals_figure

    bad = replace(result, detectors={"pair": replace(result.detectors["momentum"], residual=np.zeros((10, 2)))})
    with pytest.raises(InvalidParameterError, match="detector 'pair': its residual has 2 entries"):
        residuals_figure(bad, tmp_path / "r.png", "test")


def test_scoreboard_owes_no_push_to_one_number(result: EpisodeResult) -> None:
    cells = {s.detector: s for s in score(result)}
    energy, momentum = cells["energy"], cells["momentum"]
    assert (energy.owed, energy.missed, energy.worst_delay_ratio, energy.worst_identification_N) == (0, 0, None, None)
    assert energy.false_alarms == result.detectors["energy"].metrics.false_alarms.count
    assert momentum.owed == 1 and momentum.worst_identification_N is not None


class _Table:
    """What the sweep report reads of a results table."""

    def __init__(self, rows: list[dict]) -> None:
        self.rows = rows

    def to_pylist(self) -> list[dict]:
        return self.rows


def _row(detector: str, point: str, detected: bool, isolation: bool | None, **extra) -> dict:
    row = dict(
        index=0, error=None, diverged_at_s=None, detector=detector, magnitude_n=20.0, onset_s=1.0,
        direction_name="push1", point=point, detected=detected, alarm_at_onset=False, delay_ms=10.0,
        false_alarms=0, k=None, gamma=None, thresholds=None, model_error=None,
    )  # fmt: skip
    if isolation is not None:  # a scalar detector's row: no isolation, no identification
        row |= {"isolation_correct": isolation, "force_estimate_error_n": 1.5}
    return row | extra


def test_sweep_report_with_rows_without_isolation() -> None:
    rows = [
        _row("momentum", "ee", True, True),
        _row("momentum", "link2", True, False),
        _row("energy", "ee", True, None),
        _row("energy", "link2", False, None, isolation_correct=None, force_estimate_error_n=None),
    ]
    summary = summarize_sweep(_Table(rows), {"points": 2, "run": 2, "skipped": 0, "failed": 0, "wall_time_s": 1.0})
    energy, momentum = summary["detectors"]["energy"], summary["detectors"]["momentum"]
    assert (energy["detection_rate"], energy["isolation_rate"], energy["median_force_estimate_error_n"]) == (
        0.5,
        None,
        None,
    )
    assert energy["by_point"]["ee"]["isolation_rate"] is None
    assert (momentum["isolation_rate"], momentum["median_force_estimate_error_n"]) == (0.5, 1.5)
    table = sweep_table(summary | {"facts": summary["facts"] | {"workers": 1}})
    cells = {line.split(" | ")[0].strip("| "): line.split(" | ") for line in table.splitlines()[2:4]}
    assert cells["energy"][-1].strip(" |") == "-" and cells["momentum"][-1].strip(" |") == "50%"
