"""The command line and what a run leaves behind: summary, recording, time series, figures."""

from __future__ import annotations

import json
import shlex
import tomllib
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from detector.cli.commands import main
from detector.episode.run import run_episode
from detector.evaluation.thresholds import THRESHOLD_FLOOR
from detector.exceptions import ConfigError, InvalidParameterError
from detector.io.recording import recording_entities
from detector.io.scenario import SCENARIO_DIR, Scenario, builtin_scenarios, load_scenario
from detector.io.summary import validate_summary

SHORT = ["--duration", "5", "--push", "2,0.5,-25,5,0"]


FIGURES = [
    "fig01_desired_ee.png",
    "fig02_external_force.png",
    "fig08_positions.png",
    "fig09_velocities_accelerations.png",
    "fig10_parameters_adaptive.png",
    "fig10_parameters_paper.png",
    "fig11_residuals.png",
]


def _rows(path: Path) -> dict[str, int]:
    """Rows per time-indexed entity of a recording, read back with Rerun's own reader."""
    out = {}
    for line in str(rr.chunk.RrdReader(path).store().summary()).splitlines():
        entity, rest = line.split(" rows=", 1)
        rows, static = rest.split(" ", 1)
        if "static=False" in static:
            out[entity] = out.get(entity, 0) + int(rows)
    return out


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "short"
    assert main(["run", *SHORT, "--out", str(out)]) == 0
    return out


def test_run_writes_every_file(short_run: Path) -> None:
    names = sorted(p.name for p in short_run.iterdir())
    assert names == [".collision-testbed.json", "figures", "recording.rrd", "summary.json", "timeseries.npz"]
    assert not list(short_run.parent.glob(".*tmp*")), "temporary files left behind"


def test_summary_has_the_documented_shape(short_run: Path) -> None:
    summary = json.loads((short_run / "summary.json").read_text())
    assert validate_summary(summary) == []
    assert set(summary["detectors"]) == {"momentum", "paper", "adaptive"}
    assert summary["parameters"]["episode"]["duration_s"] == 5.0
    assert summary["parameters"]["episode"]["pushes"] == [
        {"onset_s": 2.0, "duration_s": 0.5, "force_world": [-25.0, 5.0, 0.0], "point": "ee"}
    ]
    for key in ("mujoco", "pin", "rerun-sdk", "numpy", "numba"):
        assert summary["software"][key]
    adaptive = summary["detectors"]["adaptive"]
    assert adaptive["pushes"][0]["detected"] and adaptive["pushes"][0]["delay_ms"] < 20
    assert adaptive["parameters"]["final_error_max_abs"] < 0.05  # exact model: X_hat stays near X
    assert summary["wall_time_s"] > 0


def test_recording_loads_back_with_every_entity(short_run: Path) -> None:
    rows = _rows(short_run / "recording.rrd")
    data = np.load(short_run / "timeseries.npz")
    n = len(data["t"])
    assert n == 5000
    # What the writer promises, and one row per sample: 1 kHz plots, 50 Hz scene.
    for entity in ("/plots/q/actual", "/plots/qd", "/plots/tau_ext", "/plots/residual/adaptive", "/plots/x_hat/paper"):
        assert rows[entity] == n, entity
    for entity in ("/world/arm/link1", "/world/arm/link3", "/world/ee", "/world/push"):
        assert rows[entity] == n // 20, entity
    assert rows["/plots/threshold/momentum"] == 2
    assert rows["/events/adaptive"] >= 1


def test_recording_entities_match_the_writer(tmp_path: Path) -> None:
    from detector.io.recording import write_recording

    scenario = builtin_scenarios()["paper-collision"]

    result = run_episode(scenario.episode.shortened(5.0), scenario.detectors)  # the first push at 4 s
    path = write_recording(result, tmp_path / "r.rrd")
    rows = _rows(path)
    for entity, n in recording_entities(result).items():
        assert rows[entity] == n, entity


@pytest.mark.slow
def test_a_thinned_log_still_writes_every_output(tmp_path: Path) -> None:
    scenario = tmp_path / "thin.toml"
    scenario.write_text(
        'description = "thin"\nduration_s = 6.0\nlog_every = 5\n'
        "[[pushes]]\nonset_s = 4.0\nduration_s = 1.0\nforce_N = [-25.0, 5.0, 3.0]\n"
    )
    out = tmp_path / "o"
    assert main(["run", "--config", str(scenario), "--out", str(out)]) == 0
    data = np.load(out / "timeseries.npz")
    assert len(data["t"]) == 1200 and data["t"][1] == pytest.approx(0.005)
    assert len(data["adaptive/t"]) == 6000  # residuals stay at the detector rate
    assert len(data["adaptive/parameters_t"]) == len(data["adaptive/parameters"]) == 1200
    rows = _rows(out / "recording.rrd")
    assert rows["/plots/q/actual"] == 1200 and rows["/plots/residual/adaptive"] == 6000
    assert rows["/plots/x_hat/adaptive"] == 1200 and rows["/world/ee"] == 300  # 50 Hz scene
    assert sorted(p.name for p in (out / "figures").iterdir()) == FIGURES


def test_figures_are_non_empty_images(short_run: Path) -> None:
    import matplotlib.image as mpimg

    names = sorted(p.name for p in (short_run / "figures").iterdir())
    assert names == FIGURES
    for name in names:
        image = mpimg.imread(short_run / "figures" / name)
        assert image.shape[0] > 300 and image.shape[1] > 500
        assert image[..., :3].std() > 0.05, f"{name} is blank"


@pytest.mark.slow
def test_contact_free_run_gets_the_contact_free_figure_numbers(tmp_path: Path) -> None:
    assert main(["run", "paper-contact-free", "--duration", "2", "--no-recording", "--out", str(tmp_path / "cf")]) == 0
    names = {p.name for p in (tmp_path / "cf" / "figures").iterdir()}
    assert {"fig04_positions.png", "fig05_velocities_accelerations.png", "fig07_residuals.png"} <= names
    assert "fig02_external_force.png" not in names
    assert not (tmp_path / "cf" / "recording.rrd").exists()


def test_run_prints_the_push_table(tmp_path: Path, capsys) -> None:
    assert main(["run", *SHORT, "--no-recording", "--no-figures", "--out", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    assert "push  detector    detected  delay [ms]" in out
    assert "1     adaptive    yes" in out


def test_a_shorter_run_says_which_pushes_it_leaves_out(tmp_path: Path, capsys) -> None:
    assert main(["run", "--duration", "6", "--no-recording", "--no-figures", "--out", str(tmp_path / "o")]) == 0
    captured = capsys.readouterr()
    assert "note: push 2 (at 33 s) begins after the 6 s episode and is left out" in captured.err
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert [p["onset_s"] for p in summary["detectors"]["adaptive"]["pushes"]] == [4.0]
    # Pushes given on the command line are the user's own: they must fit.
    _fails(
        ["run", "--duration", "6", "--push", "7,0.5,10,0,0", "--out", str(tmp_path / "p")],
        capsys,
        "push 1 begins at 7 s",
    )


def test_scenarios_are_listed_name_first(capsys) -> None:
    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.splitlines()
    names = [line.split()[0] for line in lines]
    assert {"paper-collision", "paper-contact-free", "recommended", "paper-code"} <= set(names)


@pytest.mark.parametrize("path", sorted(SCENARIO_DIR.glob("*.toml")), ids=lambda p: p.stem)
def test_every_builtin_scenario_loads_and_runs(path: Path) -> None:

    scenario = load_scenario(path)
    assert scenario.name == path.stem and scenario.description
    result = run_episode(scenario.episode, scenario.detectors)
    for name, trace in result.detectors.items():
        # A recorded divergence (paper-code's 0.1 s step) leaves NaN from its sample on and nowhere before.
        finite = np.all(np.isfinite(trace.residual), axis=1)
        n = int(finite.sum())
        assert finite[:n].all(), name
        if trace.diverged_at_s is None:
            assert n == len(finite), name
        else:
            assert trace.t[n] == pytest.approx(trace.diverged_at_s), name
        assert len(trace.metrics.pushes) == len(scenario.episode.pushes), name


def test_paper_collision_file_is_the_embedded_default() -> None:
    from_file = load_scenario(SCENARIO_DIR / "paper-collision.toml")
    assert from_file.episode == Scenario().episode
    assert from_file.detectors == Scenario().detectors


def test_calibrate_then_run_with_its_thresholds(tmp_path: Path) -> None:
    thr = tmp_path / "thr.toml"
    assert main(["calibrate", "--duration", "3", "--detectors", "momentum,paper", "--out", str(thr)]) == 0
    text = thr.read_text()
    assert "[thresholds]" in text and '"momentum" = [' in text
    out = tmp_path / "o"
    args = ["run", "--duration", "3", "--detectors", "momentum,paper", "--thresholds", str(thr), "--out", str(out)]
    assert main([*args, "--no-recording", "--no-figures"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    import tomllib

    written = tomllib.loads(text)["thresholds"]
    for name in ("momentum", "paper"):
        np.testing.assert_allclose(summary["detectors"][name]["thresholds"], written[name], rtol=1e-5)


def test_calibration_survives_the_run_it_suggests_and_has_a_floor(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["calibrate", "--duration", "2", "--detectors", "momentum,paper"]) == 0
    out, err = capsys.readouterr()
    thr = Path("runs") / "paper-collision-arm3r-thresholds.toml"
    written = tomllib.loads(thr.read_text())["thresholds"]
    # The exact model leaves the paper's residual at round-off: the floor stands in, with a warning.
    # So does the momentum observer's (about 1e-3 N m over 2 s): both get the floor, with a warning.
    assert written["paper"] == written["momentum"] == [THRESHOLD_FLOOR] * 3
    assert "warning: the floor of 0.1 N m replaces the paper's formula for momentum (joint 1, 2, 3); " in err
    assert "paper (joint 1, 2, 3)" in err
    suggested = shlex.split(out.splitlines()[-1])
    assert suggested[:2] == ["collision-testbed", "run"] and suggested[-2:] == ["--thresholds", str(thr)]
    assert main([*suggested[1:], "--no-recording", "--no-figures"]) == 0
    assert tomllib.loads(thr.read_text())["thresholds"] == written, "the run replaced the calibration"
    summary = json.loads((Path("runs") / "paper-collision-arm3r" / "summary.json").read_text())
    assert summary["detectors"]["paper"]["false_alarms"]["count"] == 0
    np.testing.assert_allclose(summary["detectors"]["momentum"]["thresholds"], written["momentum"], rtol=1e-5)


def test_a_scenario_names_its_thresholds_file_relative_to_itself(tmp_path: Path, monkeypatch) -> None:
    (tmp_path / "cal").mkdir()
    (tmp_path / "cal" / "thr.toml").write_text('[thresholds]\n"paper" = [0.5, 0.6, 0.7]\nmomentum = [1, 2, 3]\n')
    (tmp_path / "cal" / "top.toml").write_text('thresholds = "thr.toml"\nduration_s = 1.0\npushes = []\n')
    (tmp_path / "cal" / "own.toml").write_text(
        'duration_s = 1.0\npushes = []\n[detectors.paper]\nthresholds = "thr.toml"\n[detectors.adaptive]\n'
    )
    monkeypatch.chdir(tmp_path)  # not the scenario's directory: the path is the file's, not the cwd's
    top = {d.name: d.thresholds for d in load_scenario("cal/top.toml").detectors}
    assert top["paper"] == (0.5, 0.6, 0.7) and top["momentum"] == (1.0, 2.0, 3.0)
    assert top["adaptive"] == (2.0, 2.0, 2.0)  # not in the file: the paper's
    own = {d.name: d.thresholds for d in load_scenario("cal/own.toml").detectors}
    assert own == {"paper": (0.5, 0.6, 0.7), "adaptive": (2.0, 2.0, 2.0)}
    (tmp_path / "cal" / "missing.toml").write_text('duration_s = 1.0\npushes = []\nthresholds = "nowhere.toml"\n')
    with pytest.raises(ConfigError, match=r"cal/missing.toml: key 'thresholds': cannot read thresholds file .*nowhere"):
        load_scenario("cal/missing.toml")
    (tmp_path / "cal" / "other.toml").write_text(
        'duration_s = 1.0\npushes = []\n[detectors.adaptive]\nthresholds = "thr.toml"\n'
    )
    with pytest.raises(ConfigError, match=r"key 'detectors.adaptive.thresholds': the thresholds file has no line"):
        load_scenario("cal/other.toml")


def test_calibrated_thresholds_of_any_detector_name_read_back(tmp_path: Path) -> None:
    scenario = tmp_path / "named.toml"
    scenario.write_text('duration_s = 2.0\npushes = []\n[detectors."arm 1.momentum"]\nkind = "momentum"\n')
    thr = tmp_path / "thr.toml"
    assert main(["calibrate", "--config", str(scenario), "--out", str(thr)]) == 0
    out = tmp_path / "o"
    args = ["run", "--config", str(scenario), "--thresholds", str(thr), "--no-recording", "--no-figures"]
    assert main([*args, "--out", str(out)]) == 0
    import tomllib

    written = tomllib.loads(thr.read_text())["thresholds"]["arm 1.momentum"]
    summary = json.loads((out / "summary.json").read_text())
    np.testing.assert_allclose(summary["detectors"]["arm 1.momentum"]["thresholds"], written, rtol=1e-5)


def test_overrides_reach_the_episode(tmp_path: Path) -> None:
    out = tmp_path / "o"
    args = ["run", "--duration", "2", "--no-push", "--detectors", "adaptive,paper", "--k", "paper=0.5,adaptive=20"]
    args += ["--model-error", "0.3", "--gamma", "10", "--seed", "4", "--noise-velocity", "0.001"]
    assert main([*args, "--no-recording", "--no-figures", "--out", str(out)]) == 0
    p = json.loads((out / "summary.json").read_text())["parameters"]
    assert p["episode"]["pushes"] == [] and p["episode"]["seed"] == 4
    assert p["episode"]["sensors"]["velocity_noise_std"] == 0.001
    assert set(p["detectors"]) == {"adaptive", "paper"}
    assert p["detectors"]["paper"]["config"]["k"] == 0.5  # one number: the same on every joint
    assert p["detectors"]["adaptive"]["config"]["k"] == 20.0
    assert p["detectors"]["adaptive"]["config"]["gamma"] == 10.0
    assert p["detectors"]["adaptive"]["arm"]["mass_scale"] == [1.3, 1.3, 1.3]


def _fails(argv: list[str], capsys, *needles: str) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    for needle in needles:
        assert needle in err, err


def test_malformed_toml_is_a_clear_error(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("duration_s = = 3\n")
    out = tmp_path / "out"
    _fails(["run", "--config", str(bad), "--out", str(out)], capsys, "bad.toml", "not valid TOML")
    assert not out.exists()


@pytest.mark.parametrize(
    ("text", "needles"),
    [
        ("durations_s = 3\n", ["key 'durations_s': unknown key"]),
        ("duration_s = -1.0\n", ["duration_s", "must be > 0"]),
        ("duration_s = 'long'\n", ["key 'duration_s': must be a number"]),
        ("[arm]\nmasses = [15, 10]\n", ["key 'arm.masses': must be a list of 3 numbers"]),
        ("[detectors.momentum]\nk = -5\n", ["key 'detectors.momentum.k': must be > 0, got -5.0"]),
        ("[detectors.kalman]\n", ["key 'detectors.kalman.kind': unknown detector 'kalman'"]),
        (
            "[[pushes]]\nonset_s = 1\nduration_s = -2\nforce_N = [1, 0, 0]\n",
            ["key 'pushes[0].duration_s': must be > 0, got -2.0"],
        ),
        ("[sensors]\nvelocity_noise_std = -0.1\n", ["key 'sensors.velocity_noise_std': must be >= 0, got -0.1"]),
        ("[path]\ntype = 'circle'\n", ["key 'path.type': must be one of ellipse, hold, excitation"]),
        ("[detectors]\n", ["key 'detectors': is an empty table"]),
        ("seed = 1.5\n", ["key 'seed': must be a whole number"]),
    ],
)
def test_bad_scenario_files_name_key_and_file(tmp_path: Path, capsys, text: str, needles: list[str]) -> None:
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    out = tmp_path / "out"
    _fails(["run", "--config", str(path), "--out", str(out)], capsys, "scenario.toml", *needles)
    assert not out.exists() and not list(tmp_path.glob(".out*"))


def test_bad_command_line_values(tmp_path: Path, capsys) -> None:
    out = str(tmp_path / "o")
    _fails(["run", "--duration", "-3", "--out", out], capsys, "--duration: must be > 0, got -3.0")
    _fails(["run", "--push", "1,2,3", "--out", out], capsys, "--push needs ONSET,DURATION,FX,FY,FZ")
    _fails(["run", "--detectors", "kalman", "--out", out], capsys, "unknown detector 'kalman'")
    _fails(["run", "--k", "paper=-1", "--out", out], capsys, "--k (detector 'paper'): must be > 0, got -1.0")
    _fails(["run", "--lambda1", "momentum=3", "--out", out], capsys, "has no setting 'lambda1'")
    _fails(["run", "no-such-scenario", "--out", out], capsys, "unknown scenario 'no-such-scenario'")
    assert not Path(out).exists()


def test_unwritable_output_directory_leaves_nothing(tmp_path: Path, capsys) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    _fails(["run", "--duration", "1", "--out", str(blocker / "run")], capsys, "cannot write the output directory")
    assert blocker.read_text() == "not a directory"


def test_a_failing_run_keeps_the_previous_output(tmp_path: Path, capsys) -> None:
    out = tmp_path / "o"
    assert main(["run", "--duration", "1", "--no-recording", "--no-figures", "--out", str(out)]) == 0
    before = (out / "summary.json").read_text()
    # k = 20 for the paper's law diverges during the episode, before anything is written.
    _fails(["run", "--duration", "1", "--k", "paper=20", "--out", str(out)], capsys, "diverged")
    assert (out / "summary.json").read_text() == before
    assert not list(tmp_path.glob(".o.*"))


def test_a_run_failing_halfway_through_writing_keeps_the_previous_output(tmp_path: Path, capsys, monkeypatch) -> None:
    import detector.io.figures
    from detector.exceptions import TestbedError

    out = tmp_path / "o"
    assert main(["run", "--duration", "1", "--no-recording", "--no-figures", "--out", str(out)]) == 0
    before = (out / "summary.json").read_text()

    def fail_after_one_figure(result, directory: Path, name: str) -> None:
        directory.mkdir()
        (directory / "fig01_desired_ee.png").write_bytes(b"half")
        raise TestbedError("the disk is full")

    monkeypatch.setattr(detector.io.figures, "write_figures", fail_after_one_figure)
    # Summary, time series and recording are written by now; the figures fail.
    _fails(["run", "--duration", "2", "--out", str(out)], capsys, "the disk is full")
    assert (out / "summary.json").read_text() == before
    assert sorted(p.name for p in out.iterdir()) == [".collision-testbed.json", "summary.json", "timeseries.npz"]
    assert not list(tmp_path.glob(".o.*"))


@pytest.mark.parametrize("command", ["run", "calibrate", "scenarios", "check", "params"])
def test_help_explains_options(command: str, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    if command in ("run", "calibrate"):
        for needle in ("--duration", "[s]", "--k", "default", "--model-error", "paper-tuned"):
            assert needle in text, needle
    if command == "run":
        for needle in ("--push", "[N]", "--no-push", "--thresholds"):
            assert needle in text, needle
    if command == "calibrate":  # it runs without pushes and computes the thresholds
        options = text.split("options:", 1)[1]
        for needle in ("--push", "--no-push", "--thresholds FILE|T"):
            assert needle not in options, needle
        assert "--floor" in text and "--margin" in text
    _usage, _, rest = text.partition("\n\n")
    assert rest.strip() and not rest.lstrip().startswith(("options", "positional")), "no description"


def test_a_file_is_replaced_whole_or_not_at_all(tmp_path) -> None:
    from detector.io._atomic import replaced

    target = tmp_path / "summary.json"
    target.write_text("old")
    with pytest.raises(RuntimeError), replaced(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("interrupted")
    assert target.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]
    with replaced(target) as tmp:
        tmp.write_text("new")
    assert target.read_text() == "new" and sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]


# ---------------------------------------------------------------- the scoreboard
def test_theory_delay_is_the_first_order_crossing() -> None:
    """``-ln(1 - T/|tau|)/k`` on the first joint to cross; None when no joint exceeds its threshold."""
    import math

    from detector.evaluation.scoreboard import theory_delay_s

    assert theory_delay_s(np.array([4.0, -8.0, 0.5]), np.array([2.0, 2.0, 2.0]), np.array([50.0, 50.0, 50.0])) == (
        pytest.approx(-math.log(1.0 - 2.0 / 8.0) / 50.0, rel=1e-12)
    )
    assert theory_delay_s(np.array([1.0, -1.5]), np.array([2.0, 2.0]), np.array([50.0, 50.0])) is None


def test_scoreboard_scores_the_paper_episode() -> None:
    """The paper's collision run: both pushes owed; the momentum observer and the adaptive residual catch
    them within 1.2 x theory + one step (1.09 and 1.22 x theory: the 4 ms push 1 is one step past 3 ms),
    the paper's law at k = 0.2 is 1.35 x theory late on both; identification within 0.4 N for the first
    two, 22 N for the paper's law (its residual has not converged)."""
    from detector.evaluation.scoreboard import score

    s = builtin_scenarios()["paper-collision"]
    scores = {x.detector: x for x in score(run_episode(s.episode, s.detectors))}
    for name in ("momentum", "adaptive"):
        x = scores[name]
        assert (x.false_alarms, x.owed, x.missed) == (0, 2, 0), x
        assert 1.0 <= x.worst_delay_ratio <= 1.3 and x.worst_identification_N < 0.5, x
    paper = scores["paper"]
    assert (paper.owed, paper.missed) == (2, 2) and paper.worst_delay_ratio == pytest.approx(1.35, abs=0.05)
    # Hours armed: from 0.519 s (the first full 20-sample average at 0.019 s, then the 0.5 s window) to the
    # end of the 40 s episode.
    assert paper.armed_at_s == pytest.approx(0.519, abs=1e-9)
    assert paper.false_alarms_per_hour == 0.0 and paper.hours == pytest.approx((40.0 - 0.519) / 3600.0, rel=1e-9)


@pytest.mark.slow
def test_scoreboard_script_prints_every_robot_scenario_and_detector() -> None:
    """The script's table has one row per scenario and detector of each robot (the paper's arm here), and
    three more for the adaptive residual's options (``adaptive-load``, ``adaptive-state``,
    ``adaptive-state-load``)."""
    import runpy

    module = runpy.run_path(str(Path(__file__).resolve().parent.parent / "experiments" / "scoreboard.py"))
    table = module["scenario_table"](["arm3r"]).splitlines()
    rows = [line for line in table[2:] if line.startswith("| arm3r |")]
    scenarios = builtin_scenarios()
    assert len(rows) == sum(len(scenarios[name].detectors) + 3 for name in module["SCENARIOS"])
    for option in ("adaptive-load", "adaptive-state", "adaptive-state-load"):
        assert sum(f"| {option} |" in row for row in rows) == len(module["SCENARIOS"])


def test_calibration_has_a_noise_floor() -> None:
    """sigma from first differences of white noise; a threshold is at least noise_sigmas sigma even where
    the paper's 2 m_r + 10 % is smaller (a short calibration run that never saw a noise peak)."""
    from detector.evaluation.thresholds import calibrate_thresholds, residual_noise

    rng = np.random.default_rng(3)
    noise = rng.normal(0.0, [0.05, 0.2], size=(200_000, 2))
    sigma = residual_noise(noise)
    np.testing.assert_allclose(sigma, [0.05, 0.2], rtol=0.01)
    m_r = np.array([0.15, 0.3])  # as if the run saw only 3 and 1.5 sigma
    assert calibrate_thresholds(m_r, 0.1, 0.1, sigma, 6.0) == pytest.approx((0.33, 6 * sigma[1]), rel=1e-12)
    assert calibrate_thresholds(m_r, 0.1, 0.1, sigma, 0.0) == pytest.approx((0.33, 0.66), rel=1e-12)
    with pytest.raises(InvalidParameterError, match="noise_sigmas must be >= 0"):
        calibrate_thresholds(m_r, 0.1, 0.1, sigma, -1.0)
