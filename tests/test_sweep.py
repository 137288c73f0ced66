"""Sweeps: the grid, its results table, resume, workers, Dask, and the checks before any work."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from detector import ConfigError
from detector.cli.commands import main
from detector.sweep.run import (
    SweepConfig,
    load_joint_results,
    load_results,
    load_sweep_config,
    parse_directions,
    run_sweep,
    sweep_points,
    write_tables,
)

SMALL = SweepConfig(
    scenario="paper-collision",
    magnitudes=(0.0, 60.0),
    onsets=(3.0, 11.0),
    durations=(0.5,),
    duration_s=14.0,
    detectors=("momentum", "adaptive"),
)


def _rows(out: Path) -> list[dict]:
    """The results without the wall time (which differs between runs)."""
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in load_results(out).to_pylist()]


@pytest.fixture(scope="module")
def small_sweep(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sweep") / "small"
    facts = run_sweep(SMALL, out, workers=1)
    assert facts["run"] == 8 and facts["failed"] == 0
    return out


def test_small_sweep_has_one_row_per_point_and_detector(small_sweep: Path) -> None:
    rows = _rows(small_sweep)
    points = sweep_points(SMALL)
    assert len(points) == 2 * 2 * 2  # directions x magnitudes x onsets
    assert len(rows) == len(points) * 2
    assert sorted({(r["index"], r["detector"]) for r in rows}) == sorted(
        (p.index, d) for p in points for d in ("adaptive", "momentum")
    )
    peaks = {}
    for j in load_joint_results(small_sweep).to_pylist():
        peaks.setdefault((j["index"], j["detector"]), []).append(j)
    for r in rows:
        assert r["error"] is None and r["false_alarms"] == 0 and r["point"] == "ee" and r["push_link"] == 3
        # joints.parquet: one row per joint, in order, holding what crossed its threshold.
        joints = peaks[r["index"], r["detector"]]
        assert [j["joint"] for j in joints] == [1, 2, 3] and all(j["threshold"] == 2.0 for j in joints)
        assert ",".join(str(j["joint"]) for j in joints if j["crossed"]) == r["joints"]
        if r["magnitude_n"] == 60.0:  # far above threshold: every detector, within a few ms
            assert r["detected"] and not r["alarm_at_onset"] and r["delay_ms"] < 15.0, r
            assert sum(abs(j["peak_residual"]) for j in joints) > 10.0
            assert r["isolated_link"] == 3 and r["isolation_correct"]
        else:  # zero force: nothing to detect
            assert not r["detected"] and r["delay_ms"] is None and r["joints"] == ""
            assert r["isolated_link"] is None and r["force_estimate_error_isolated_n"] is None


@pytest.fixture(scope="module")
def point_sweep(tmp_path_factory) -> Path:
    """The points axis on the paper's arm: one push at the end-effector and one on link 2, per direction."""
    out = tmp_path_factory.mktemp("sweep") / "points"
    run_sweep(replace(POINT_BASE, points=("ee", "link2")), out, workers=1)
    return out


POINT_BASE = SweepConfig(magnitudes=(60.0,), onsets=(1.0,), durations=(0.5,), duration_s=2.0, detectors=("momentum",))


def test_a_sweep_over_contact_points_has_a_row_per_point(point_sweep: Path) -> None:
    """Indices and seeds of the end-effector's points as in a grid without the axis; both tables written;
    per push its link and whether the isolation named it."""
    plain = [(p.index, p.seed) for p in sweep_points(POINT_BASE)]
    config = replace(POINT_BASE, points=("ee", "link2"))
    assert [(p.index, p.seed) for p in sweep_points(config) if p.point == "ee"] == plain
    table = write_tables(point_sweep)
    assert (point_sweep / "results.parquet").is_file() and (point_sweep / "joints.parquet").is_file()
    rows = {(r["point"], r["direction_name"]): r for r in table.to_pylist()}
    assert len(rows) == 4
    for direction in ("push1", "push2"):
        ee, link2 = rows["ee", direction], rows["link2", direction]
        assert (ee["push_link"], ee["isolated_link"], ee["isolation_correct"]) == (3, 3, True)
        assert link2["push_link"] == 2 and link2["isolation_correct"] == (link2["isolated_link"] == 2)
    long = load_joint_results(point_sweep).to_pylist()
    assert len(long) == 4 * 3 and {r["point"] for r in long} == {"ee", "link2"}
    from detector.sweep.report import summarize_sweep, sweep_table

    facts = {"points": 4, "run": 4, "skipped": 0, "failed": 0, "wall_time_s": 1.0, "workers": 1}
    summary = summarize_sweep(table, facts)
    momentum = summary["detectors"]["momentum"]
    assert set(momentum["by_point"]) == {"ee", "link2"}
    assert set(momentum["minimal_magnitude_caught_everywhere_n"]) == {
        "push1 at ee",
        "push1 at link2",
        "push2 at ee",
        "push2 at link2",
    }
    assert sweep_table(summary).splitlines()[0].endswith("| isolated to the push's link |")


def test_a_push_on_link_2_is_isolated_to_link_2_where_joint_2_feels_it(point_sweep: Path) -> None:
    """Joint 3 never feels a push on link 2. Push 2's direction turns joint 2 by 6.4 N m, past its threshold:
    isolated to link 2. Push 1's turns it by only -1.2 N m at the start pose (horizontal force, horizontal
    lever about a horizontal axis), under the 2 N m threshold: the most distal joint that crosses is 1, and
    isolation can name no more than link 1 (a limit of isolation by thresholds, not a loop error)."""
    rows = {r["direction_name"]: r for r in load_results(point_sweep).to_pylist() if r["point"] == "link2"}
    for r in rows.values():
        assert "3" not in r["joints"].split(","), r
    assert rows["push2"]["isolated_link"] == 2 and rows["push2"]["isolation_correct"]
    assert rows["push1"]["isolated_link"] == 1 and not rows["push1"]["isolation_correct"]


@pytest.mark.slow
def test_killed_sweep_resumes_to_the_same_table(small_sweep: Path, tmp_path: Path) -> None:
    out = tmp_path / "killed"
    seen = []

    def kill_after_three(index: int) -> None:
        seen.append(index)
        if len(seen) == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(SMALL, out, workers=1, on_point=kill_after_three)
    assert len(list((out / "points").glob("point-*.parquet"))) == 3
    with pytest.raises(ConfigError, match="already holds 3 points of a sweep: use --resume"):
        run_sweep(SMALL, out, workers=1)
    facts = run_sweep(SMALL, out, workers=1, resume=True)
    assert (facts["run"], facts["skipped"]) == (5, 3)
    rows = _rows(out)
    assert rows == _rows(small_sweep)
    assert len({(r["index"], r["detector"]) for r in rows}) == len(rows)  # no duplicates


def test_resume_refuses_another_grid(small_sweep: Path, tmp_path: Path) -> None:
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(small_sweep, out)
    assert json.loads((out / "sweep.json").read_text())["magnitudes"] == [0.0, 60.0]
    with pytest.raises(
        ConfigError, match=r"is a sweep with magnitudes = \[0\.0, 60\.0\], this one has \[0\.0, 30\.0\]"
    ):
        run_sweep(replace(SMALL, magnitudes=(0.0, 30.0)), out, workers=1, resume=True)
    facts = run_sweep(SMALL, out, workers=1, resume=True)
    assert (facts["run"], facts["skipped"]) == (0, 8)


def test_a_diverging_detector_is_recorded_and_the_point_kept(tmp_path: Path) -> None:
    config = SweepConfig(
        magnitudes=(40.0,), onsets=(1.0,), durations=(0.5,), duration_s=2.0, detectors=("momentum", "paper"), k=(20.0,)
    )
    facts = run_sweep(config, tmp_path / "d", workers=1)
    assert facts["failed"] == 0
    rows = {(r["index"], r["detector"]): r for r in _rows(tmp_path / "d")}
    for index in (0, 1):
        paper, momentum = rows[index, "paper"], rows[index, "momentum"]
        assert paper["error"] is None and paper["diverged_at_s"] == pytest.approx(0.035, abs=0.01)  # k = 20
        assert momentum["diverged_at_s"] is None and momentum["detected"] and momentum["delay_ms"] < 15.0


def test_a_sweep_where_every_point_failed_exits_non_zero(tmp_path: Path, capsys, monkeypatch) -> None:
    import detector.episode.run
    from detector.exceptions import SensorError

    def broken_sensor(*args, **kwargs):
        raise SensorError("joint 2 velocity sensor read nan at t = 0.001 s")

    monkeypatch.setattr(detector.episode.run, "run_episode", broken_sensor)
    argv = ["sweep", "--magnitudes", "10", "--onsets", "1", "--durations", "0.5", "--duration", "2"]
    assert main([*argv, "--workers", "1", "--out", str(tmp_path / "f")]) == 1
    err = capsys.readouterr().err
    assert "2 point(s) failed; the first: SensorError: joint 2 velocity sensor read nan" in err


@pytest.mark.slow
def test_results_do_not_depend_on_workers_or_order(small_sweep: Path, tmp_path: Path) -> None:
    out = tmp_path / "two"
    run_sweep(SMALL, out, workers=2)
    assert _rows(out) == _rows(small_sweep)
    # Seeds follow from each point's values, not its position: a sample keeps them.
    sample = {p.index: p.seed for p in sweep_points(SweepConfig(**{**SMALL.__dict__, "sample": 3, "seed": 0}))}
    full = {p.index: p.seed for p in sweep_points(SMALL)}
    assert all(full[i] == seed for i, seed in sample.items())


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_rows(small_sweep: Path, tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        out = tmp_path / "dask"
        facts = run_sweep(SMALL, out, scheduler=cluster.scheduler_address)
        assert facts["workers"].startswith("dask")
    assert _rows(out) == _rows(small_sweep)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"magnitudes": "5:50:0"}, "is an empty range"),
        ({"magnitudes": "50:5:4"}, "is inverted"),
        ({"onsets": "-1,2"}, "must be finite and >= 0"),
        ({"directions": "0,0,0"}, "is a zero vector"),
        ({"directions": "1,2"}, "is not 3 finite numbers"),
        ({"detectors": "momentum,kalman"}, "unknown detector 'kalman'"),
        ({"scenario": "nowhere"}, "unknown scenario 'nowhere'"),
        ({"onsets": "39", "durations": "2"}, "ends after the episode"),
        ({"k": "20:5:3"}, "is inverted"),
        ({"k": "0,20"}, r"value 0 in '0,20' must be finite and > 0"),
        ({"thresholds": "0"}, "must be finite and > 0"),
        ({"gamma": "-1"}, "must be finite and >= 0"),
        ({"model_error": "-1,0.3"}, "must be finite and > -1"),
        ({"seed": -1}, "must be a whole number >= 0"),
        ({"points": "ee,link9"}, "unknown contact point 'link9'; the arm of paper-collision has link1, link2"),
        ({"points": "ee,ee"}, r"points repeat: \['ee', 'ee'\]"),
    ],
)
def test_bad_sweeps_are_refused_before_any_work(overrides: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        load_sweep_config(None, overrides)


@pytest.mark.slow
def test_unreachable_scheduler_is_refused_before_any_work(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    with pytest.raises(ConfigError, match=r"cannot reach the Dask scheduler at 'tcp://127\.0\.0\.1:9'"):
        run_sweep(SMALL, tmp_path / "x", scheduler="tcp://127.0.0.1:9", scheduler_timeout_s=2.0)
    assert not list((tmp_path / "x").glob("points/*.parquet"))


def test_sweep_file(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text('[sweep]\nmagnitudes = "10:30:3"\ndirections = [[1, 0, 0], [0, 0, -2]]\nk = [20, 50]\n')
    config = load_sweep_config(path)
    assert config.magnitudes == (10.0, 20.0, 30.0)
    assert [name for name, _ in config.directions] == ["d1", "d2"]
    np.testing.assert_allclose(config.directions[1][1], (0.0, 0.0, -1.0))
    assert config.k == (20.0, 50.0)
    assert len(sweep_points(config)) == 2 * 2 * 3 * 10 * 2
    path.write_text("[sweep]\nmagnitude = [1]\n")
    with pytest.raises(ConfigError, match=r"s\.toml: key 'sweep\.magnitude': unknown key"):
        load_sweep_config(path)
    path.write_text("magnitudes = [1]\n")
    with pytest.raises(ConfigError, match="goes in a \\[sweep\\] table"):
        load_sweep_config(path)
    path.write_text("[sweep]\ndirections = [1, 0, 0]\n")
    with pytest.raises(ConfigError, match=r"sweep\.directions': must be a set name, 'x,y,z;\.\.\.' or a list of"):
        load_sweep_config(path)
    with pytest.raises(ConfigError, match=r"sweep: k value 0\.0 must be finite and > 0"):
        SweepConfig(k=(0.0,))
    assert parse_directions("axes")[0] == ("+x", (1.0, 0.0, 0.0))


@pytest.mark.slow
def test_sweep_command_writes_results_summary_and_figures(tmp_path: Path, capsys) -> None:
    out = tmp_path / "cli"
    argv = ["sweep", "--magnitudes", "0,60", "--onsets", "3", "--durations", "0.5", "--duration", "8"]
    argv += ["--detectors", "momentum,adaptive", "--k", "20,50", "--workers", "1", "--out", str(out), "--record"]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "| detector | episodes | detection rate |" in printed and "episodes per minute" in printed
    summary = json.loads((out / "summary.json").read_text())
    assert summary["facts"]["points"] == 2 * 2 * 2
    momentum = summary["detectors"]["momentum"]
    assert momentum["detection_rate"] == 1.0 and set(momentum["by_setting"]) == {"k"}
    assert momentum["minimal_magnitude_caught_everywhere_n"] == {"push1": 60.0, "push2": 60.0}
    names = {p.name for p in (out / "figures").iterdir()}
    assert {
        "detection_rate_momentum.png",
        "median_delay_adaptive.png",
        "minimal_magnitude.png",
        "tradeoff.png",
    } <= names
    assert (out / "results.parquet").stat().st_size > 0
    assert len(list((out / "runs").iterdir())) == 8  # --record: one run directory per episode
    assert main(argv[:-1]) == 2  # the same --out without --resume
    assert "use --resume" in capsys.readouterr().err
