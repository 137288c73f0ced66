"""Bad input and broken physics: one line naming the file, key or flag, a distinct exit code, no output.

Exit codes: 2 for a refused input, 3 for an episode whose physics broke (MuJoCo warned or the state became
non-finite). A few cases run the real command in a subprocess; the rest call ``main`` in this process.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from detector.cli import commands as cli
from detector.cli.commands import main
from detector.control.trajectory import HoldPath
from detector.episode.run import DetectorSpec, EpisodeConfig, run_episode
from detector.exceptions import PhysicsError, TrajectoryError
from detector.sim.pushes import Push
from detector.sweep.report import summarize_sweep, sweep_table
from detector.sweep.run import SweepConfig, load_results, load_sweep_config, run_sweep
from detector.sweep.store import _schema

QUIET = ["--no-recording", "--no-figures"]
BROKEN_PUSH = "0.5,0.2,1e9,0,0"  # MuJoCo: BADQACC, and it resets the state


def _cli(*argv: str, cwd: Path) -> subprocess.CompletedProcess:
    """The real command, as a user runs it."""
    return subprocess.run(
        [sys.executable, "-m", "detector.cli", *argv], capture_output=True, text=True, cwd=cwd, timeout=600
    )


def _error_line(err: str) -> str:
    """The command's own error: exactly one ``collision-testbed: error:`` line and no traceback."""
    assert "Traceback" not in err, err
    lines = [line for line in err.splitlines() if line.startswith("collision-testbed: error:")]
    assert len(lines) == 1, err
    return lines[0]


def _fails(argv: list[str], capsys, *needles: str, code: int = 2) -> str:
    assert main(argv) == code
    line = _error_line(capsys.readouterr().err)
    for needle in needles:
        assert needle in line, line
    assert "np.float64" not in line, line
    return line


# ---------------------------------------------------------------- broken physics
@pytest.mark.slow
def test_a_huge_push_breaks_the_physics_and_the_run_says_so(tmp_path: Path) -> None:
    out = tmp_path / "o"
    done = _cli("run", "--duration", "1", "--push", BROKEN_PUSH, *QUIET, "--out", str(out), cwd=tmp_path)
    assert done.returncode == 3, done.stderr
    line = _error_line(done.stderr)
    assert "BADQACC" in line and "step 501" in line and "t = 0.501 s" in line and "1e+09 N" in line, line
    assert not out.exists() and not list(tmp_path.glob(".o*"))
    assert "detected" not in done.stdout


def test_broken_physics_stops_at_the_step_it_broke(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)  # MuJoCo writes MUJOCO_LOG.TXT into the working directory
    cfg = EpisodeConfig(duration_s=1.0, pushes=(Push(0.5, 0.2, (1e9, 0.0, 0.0)),))
    with pytest.raises(PhysicsError) as info:
        run_episode(cfg, [DetectorSpec("momentum")])
    assert str(info.value).startswith("the physics broke at step 501 (t = 0.501 s) while a push of 1e+09 N acts")
    assert "MuJoCo warned BADQACC" in str(info.value)


def test_calibrate_with_broken_physics_exits_3_too(tmp_path: Path, capsys, monkeypatch) -> None:
    import detector.episode.run

    def broken(*args, **kwargs):
        raise PhysicsError("the physics broke at step 7 (t = 0.007 s): MuJoCo warned BADCTRL")

    monkeypatch.setattr(detector.episode.run, "run_episode", broken)
    _fails(["calibrate", "--duration", "1", "--out", str(tmp_path / "t.toml")], capsys, "BADCTRL", code=3)
    assert not (tmp_path / "t.toml").exists()


def test_a_nan_hold_point_is_refused_before_the_physics(tmp_path: Path, capsys) -> None:
    path = tmp_path / "hold.toml"
    path.write_text('[path]\ntype = "hold"\npoint_m = [nan, 0.5, 0.9]\n')
    _fails(["run", "--config", str(path), *QUIET, "--out", str(tmp_path / "o")], capsys, "key 'path.point_m[0]'", "nan")
    with pytest.raises(Exception, match=r"HoldPath\.point_m\[0\] must be finite"):
        HoldPath((float("nan"), 0.5, 0.9))


def test_a_path_that_turns_nan_is_an_error_not_a_result() -> None:
    class NanAfterHalfASecond:
        def sample(self, times):
            out = HoldPath().sample(times)
            out[np.asarray(times) >= 0.5, 0] = np.nan
            return out

        def __call__(self, t):
            row = self.sample(np.array([t]))[0]
            return row[:3], row[3:6], row[6:]

    cfg = EpisodeConfig(duration_s=1.0, pushes=(), path=NanAfterHalfASecond())
    with pytest.raises(TrajectoryError, match=r"path at 0\.500 s is not finite"):
        run_episode(cfg, [DetectorSpec("momentum")])


def test_a_sweep_point_with_broken_physics_is_failed_with_its_reason(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)  # MuJoCo writes MUJOCO_LOG.TXT into the working directory
    config = SweepConfig(
        magnitudes=(10.0, 1e9), onsets=(0.5,), durations=(0.2,), duration_s=1.0, detectors=("momentum",)
    )
    facts = run_sweep(config, tmp_path / "s", workers=1)
    assert facts["failed"] == 2 and facts["run"] == 4  # two directions, two magnitudes
    rows = load_results(tmp_path / "s").to_pylist()
    broken = [r for r in rows if r["magnitude_n"] == 1e9]
    assert len(broken) == 2 and all(r["detector"] is None for r in broken)
    assert all(
        r["error"].startswith("PhysicsError: the physics broke at step") and "BADQACC" in r["error"] for r in broken
    )
    summary = summarize_sweep(load_results(tmp_path / "s"), facts)
    momentum = summary["detectors"]["momentum"]
    assert momentum["episodes"] == 2 and momentum["failed_episodes"] == 2 and momentum["detection_rate"] == 1.0
    table = sweep_table(summary)
    assert "| diverged | failed |" in table and "(4 run, 0 resumed, 2 failed)" in table


def _row(**values) -> dict:
    base = dict.fromkeys(_schema().names)
    base.update(
        index=0,
        magnitude_n=20.0,
        onset_s=1.0,
        duration_s=0.5,
        direction_name="push1",
        seed=0,
        wall_time_s=1.0,
        detected=False,
        alarm_at_onset=False,
        false_alarms=1,
    )
    base.update(values)
    return base


def test_a_diverged_detector_is_counted_apart_not_as_missed_or_false_alarms() -> None:
    rows = [
        _row(index=0, detector="momentum", detected=True, delay_ms=5.0, false_alarms=0),
        _row(index=0, detector="paper", diverged_at_s=0.03),
        _row(index=1, detector="momentum", detected=True, delay_ms=7.0, false_alarms=0),
        _row(index=1, detector="paper", diverged_at_s=0.04),
        _row(index=2, error="PhysicsError: the physics broke at step 3 (t = 0.003 s): MuJoCo warned BADQACC"),
    ]
    table = pa.Table.from_pylist(rows, schema=_schema())
    facts = {"points": 3, "run": 3, "skipped": 0, "failed": 1, "wall_time_s": 1.0, "workers": 1}
    summary = summarize_sweep(table, facts)
    paper, momentum = summary["detectors"]["paper"], summary["detectors"]["momentum"]
    assert paper["episodes"] == 0 and paper["diverged_episodes"] == 2 and paper["failed_episodes"] == 1
    assert paper["detection_rate"] is None and paper["false_alarms_per_episode"] is None
    assert momentum["detection_rate"] == 1.0 and momentum["false_alarms_per_episode"] == 0.0
    assert "| paper | 0 | - | - | - | 2 | 1 |" in sweep_table(summary)
    assert "| momentum | 2 | 100% | 6 | 0.00 | 0 | 1 |" in sweep_table(summary)


# ---------------------------------------------------------------- files that are not UTF-8 TOML
ENCODINGS = {
    "latin-1": ("duration_s = 5.0  # caf\xe9\n".encode("latin-1"), "not UTF-8 text (byte 0xe9 on line 1, offset 23)"),
    "utf-16": ("duration_s = 5.0\n".encode("utf-16"), "UTF-16 or UTF-32 text"),
    "binary": (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "binary (it holds NUL bytes)"),
}


@pytest.mark.parametrize("kind", list(ENCODINGS))
def test_a_scenario_file_that_is_not_utf8_is_one_line(tmp_path: Path, capsys, kind: str) -> None:
    data, needle = ENCODINGS[kind]
    path = tmp_path / "s.toml"
    path.write_bytes(data)
    _fails(["run", "--config", str(path), "--out", str(tmp_path / "o")], capsys, str(path), "scenario file", needle)
    assert not (tmp_path / "o").exists()


def test_thresholds_and_sweep_files_that_are_not_utf8_are_one_line(tmp_path: Path, capsys) -> None:
    utf16, binary = tmp_path / "t.toml", tmp_path / "w.toml"
    utf16.write_bytes("[thresholds]\nmomentum = [1, 1, 1]\n".encode("utf-16"))
    binary.write_bytes(ENCODINGS["binary"][0])
    _fails(
        ["run", "--duration", "1", "--thresholds", str(utf16), "--out", str(tmp_path / "o")], capsys, "thresholds file"
    )
    _fails(["sweep", "--config", str(binary), "--out", str(tmp_path / "w")], capsys, "sweep file is binary")


def test_a_utf8_byte_order_mark_is_fine(tmp_path: Path) -> None:
    from detector.io.scenario import load_scenario

    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbfduration_s = 5.0\npushes = []\n")
    assert load_scenario(path).episode.duration_s == 5.0


@pytest.mark.slow
def test_a_sweep_that_is_not_a_table_is_one_line(tmp_path: Path) -> None:
    path = tmp_path / "sweep.toml"
    path.write_text("sweep = 5\n")
    done = _cli("sweep", "--config", str(path), "--out", str(tmp_path / "w"), cwd=tmp_path)
    assert done.returncode == 2
    assert "key 'sweep': must be a table ([sweep] with the keys below it), got 5" in _error_line(done.stderr)


# ---------------------------------------------------------------- the key the user wrote
KEYS = [
    (
        "[[pushes]]\nonset_s = 1.0\nduration_s = 0.5\nforce_N = [nan, 0, 0]\n",
        "key 'pushes[0].force_N[0]': must be finite, got nan",
    ),
    (
        "[[pushes]]\nonset_s = -1.0\nduration_s = 0.5\nforce_N = [1, 0, 0]\n",
        "key 'pushes[0].onset_s': must be >= 0, got -1.0",
    ),
    ("detector_decimation = 0\n", "key 'detector_decimation': must be a whole number >= 1, got 0"),
    ("log_every = -2\n", "key 'log_every': must be a whole number >= 1, got -2"),
    ("seed = -1\n", "key 'seed': must be a whole number >= 0, got -1"),
    ("event_merge_s = -0.1\n", "key 'event_merge_s': must be >= 0, got -0.1"),
    ("settle_s = nan\n", "key 'settle_s': must be finite, got nan"),
    (
        '[detectors.momentum]\non_divergence = "later"\n',
        "key 'detectors.momentum.on_divergence': must be 'stop' or 'record'",
    ),
    ("thresholds = nan\n", "key 'thresholds': must be finite, got nan"),
    ("[detectors.paper]\nthresholds = [1, -1, 1]\n", "key 'detectors.paper.thresholds[1]': must be > 0, got -1.0"),
    ("[detectors.adaptive]\ngate_ratio = -1\n", "key 'detectors.adaptive.gate_ratio': must be > 0, got -1.0"),
    ("duration_s = 5.0\n", "key 'duration_s': push 2 begins at 33 s, not before the end of the 5 s episode"),
    (
        "duration_s = 5.0\n[[pushes]]\nonset_s = 4.0\nduration_s = 2.0\nforce_N = [1, 0, 0]\n",
        "key 'pushes[0].duration_s': push 1 (at 4 s for 2 s) ends at 6 s, after the end of the 5 s episode",
    ),
    (
        "duration_s = 0.5\npushes = []\n[sensors]\nlatency_steps = 500\n",
        "key 'sensors.latency_steps': the sensor latency of 500 steps (0.5 s) is not shorter than the 0.5 s episode",
    ),
]


@pytest.mark.parametrize(("text", "needle"), KEYS, ids=[k[1].split("'")[1] for k in KEYS])
def test_errors_name_the_key_that_was_wrong(tmp_path: Path, capsys, text: str, needle: str) -> None:
    path = tmp_path / "s.toml"
    path.write_text(text)
    _fails(["run", "--config", str(path), "--out", str(tmp_path / "o")], capsys, f"{path}: {needle}")


# ---------------------------------------------------------------- flags as typed
@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--eta", "-5"], "--eta: must be > 0, got -5.0"),
        (["--k", "-5"], "--k: must be > 0, got -5.0"),
        (["--lambda1", "-5"], "--lambda1: must be > 0, got -5.0"),
        (["--gamma", "adaptive=-1"], "--gamma (detector 'adaptive'): must be >= 0, got -1.0"),
        (["--thresholds", "-1"], "--thresholds: must be > 0, got -1.0"),
        (["--noise-torque", "-0.1"], "--noise-torque: must be >= 0, got -0.1"),
        (["--seed", "-3"], "--seed: must be a whole number >= 0, got -3"),
        (["--model-error", "-2"], "--model-error: must be a fraction > -1, got -2.0"),
        (["--push", "-1,0.5,1,0,0"], "--push -1,0.5,1,0,0: ONSET must be >= 0, got -1.0"),
        (["--push", "1,0.5,nan,0,0"], "--push 1,0.5,nan,0,0: FX must be finite, got nan"),
        (["--latency-steps", "3000"], "the sensor latency of 3000 steps (3 s) is not shorter than the 1 s episode"),
        (["--push", "0.5,2,1,0,0"], "push 1 (at 0.5 s for 2 s) ends at 2.5 s, after the end of the 1 s episode"),
    ],
)
def test_flags_are_named_as_typed(tmp_path: Path, capsys, argv: list[str], needle: str) -> None:
    line = _fails(["run", "--duration", "1", *argv, *QUIET, "--out", str(tmp_path / "o")], capsys, needle)
    assert "gate_ratio" not in line and "Config" not in line


def test_negative_numbers_after_flags_are_values() -> None:
    parser = cli._parser()
    argv = ["sweep", "--directions", "-1,0,0", "--model-error", "-0.2,0.2", "--onsets", "1", "--", "x"]
    joined = cli._join_negative_values(parser, argv)
    assert joined[:5] == ["sweep", "--directions=-1,0,0", "--model-error=-0.2,0.2", "--onsets", "1"]
    args = parser.parse_args(cli._join_negative_values(parser, argv[:-2]))
    assert args.directions == "-1,0,0" and args.model_error == "-0.2,0.2"
    config = load_sweep_config(None, {"directions": args.directions, "model_error": args.model_error})
    assert config.directions == (("d1", (-1.0, 0.0, 0.0)),) and config.model_error == (-0.2, 0.2)
    run = parser.parse_args(
        cli._join_negative_values(parser, ["run", "--push", "4,1,-25,5,0", "--model-error", "-0.2"])
    )
    assert run.push == ["4,1,-25,5,0"] and run.model_error == -0.2
    # A value that does not look like a number is still an option: a missing value is argparse's error.
    assert cli._join_negative_values(parser, ["run", "--k", "--eta", "1"]) == ["run", "--k", "--eta", "1"]


def test_a_negative_push_force_runs(tmp_path: Path) -> None:
    out = tmp_path / "o"
    argv = ["run", "--duration", "1", "--push", "0.5,0.2,-25,5,0", "--model-error", "-0.2", *QUIET, "--out", str(out)]
    assert main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["parameters"]["episode"]["pushes"][0]["force_world"] == [-25.0, 5.0, 0.0]


# ---------------------------------------------------------------- the schedule and the memory
def test_duration_cuts_a_push_that_would_run_past_the_new_end_and_says_so(capsys) -> None:
    longer = EpisodeConfig()
    short = longer.shortened(4.5)
    assert short.pushes == (Push(4.0, 0.5, (-25.0, 5.0, 0.0)),)
    notes = longer.left_out_by(4.5)
    assert notes[0] == "push 1 (at 4 s for 1 s) would end after the 4.5 s episode and is cut to 0.5 s"
    assert notes[1] == "push 2 (at 33 s) begins after the 4.5 s episode and is left out"


def test_an_episode_too_long_for_memory_is_refused_before_any_work(tmp_path: Path, capsys, monkeypatch) -> None:
    import detector.episode.plan

    monkeypatch.setattr(detector.episode.plan, "available_memory_bytes", lambda: 2**30)
    line = _fails(["run", "--duration", "1e5", *QUIET, "--out", str(tmp_path / "o")], capsys, "a 100000 s episode")
    assert "GiB of logs in memory, more than the 1.0 GiB available" in line and "shorten the episode" in line
    assert not (tmp_path / "o").exists()


def test_the_refusal_suggests_log_every_when_it_would_fit(tmp_path: Path, capsys, monkeypatch) -> None:
    import detector.episode.plan

    monkeypatch.setattr(detector.episode.plan, "available_memory_bytes", lambda: 20 * 2**30)
    _fails(["run", "--duration", "1e5", *QUIET, "--out", str(tmp_path / "o")], capsys, "log_every = 10 needs about")


def test_an_absurd_duration_is_refused_by_the_real_command(tmp_path: Path) -> None:
    done = _cli("run", "--duration", "1e9", *QUIET, "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert done.returncode == 2
    assert "would keep about" in _error_line(done.stderr) and not (tmp_path / "o").exists()


# ---------------------------------------------------------------- the end of a sweep
def test_a_failed_figure_write_ends_a_sweep_with_one_line_and_keeps_the_results(
    tmp_path: Path, capsys, monkeypatch
) -> None:
    out = tmp_path / "w"
    import detector.sweep.report

    def no_room(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(detector.sweep.report, "write_sweep_figures", no_room)
    argv = ["sweep", "--magnitudes", "10", "--onsets", "0.5", "--durations", "0.2", "--duration", "1"]
    _fails(
        [*argv, "--detectors", "momentum", "--workers", "1", "--out", str(out)],
        capsys,
        "cannot write the sweep figures",
        "No space left on device",
    )
    assert (out / "results.parquet").is_file() and (out / "summary.json").is_file()
    assert len(list((out / "points").glob("point-*.parquet"))) == 2


@pytest.mark.parametrize("argv", [["check", "--states", "0"], ["check", "--states", "-1"], ["bench", "--repeats", "0"]])
def test_a_count_of_nothing_is_refused_not_reported_as_agreement(argv: list[str], capsys) -> None:
    with pytest.raises(SystemExit) as done:
        main(argv)
    assert done.value.code == 2
    err = capsys.readouterr().err
    assert "at least 1" in err and "Traceback" not in err
