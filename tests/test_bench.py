"""The benchmark: its figures exist and its ratio is the median of interleaved pairs (no timing asserted)."""

from __future__ import annotations

import math

import pytest


@pytest.mark.slow
def test_bench_prints_every_figure_as_json(capsys) -> None:
    """The benchmark's figures exist and are sane (no timing is asserted: the machine is shared)."""
    import json

    from detector.cli.commands import main

    assert main(["bench", "--json", "--repeats", "1", "--workers", "1"]) == 0
    figures = json.loads(capsys.readouterr().out)
    for key in ("mujoco_only_s", "episode_s", "ratio", "rerun_write_s", "first_episode_s"):
        assert figures[key] > 0, key
    # The controller's cost is a difference with the kinematics replay (0.2 us on the paper's arm), which
    # one repetition on a shared machine can put below zero: only finite, like the stages below.
    assert math.isfinite(figures["controller_us"]) and figures["controller_us"] == figures["stage_us"]["controller"]
    assert set(figures["detector_update_us"]) == {"momentum", "paper", "adaptive"}
    stages = figures["stage_us"]
    assert list(stages) == ["sensing", "desired_motion", "kinematics", "controller", "momentum", "paper", "adaptive"]
    # Timed alone, each costs something; the controller and the detectors are differences with the
    # kinematics pass (timed apart), so only finite (the machine is shared).
    assert all(stages[s] > 0 for s in ("sensing", "desired_motion", "kinematics")), stages
    assert all(v is not None and math.isfinite(v) for v in stages.values()), stages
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
