"""One number or one per joint: the one validator (detector._validate.per_joint), the scenario file's
per-joint gains and the command line's ``--k`` and ``--thresholds``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from detector._validate import per_joint, per_joint_vector
from detector.cli.commands import main
from detector.detectors import AdaptiveConfig, MomentumConfig, PaperConfig
from detector.exceptions import InvalidParameterError
from detector.io.scenario import load_scenario

QUIET = ["--no-recording", "--no-figures"]


def test_a_number_stays_a_number_and_a_list_a_tuple() -> None:
    assert per_joint("C", "k", 20) == 20.0
    assert isinstance(per_joint("C", "k", 20), float)
    assert per_joint("C", "k", [20, 30, 40], 3) == (20.0, 30.0, 40.0)
    assert per_joint("C", "k", np.array([1.0])) == (1.0,)
    np.testing.assert_allclose(per_joint_vector("C", "k", 5.0, 3), [5.0, 5.0, 5.0], atol=0)
    np.testing.assert_allclose(per_joint_vector("C", "k", (1, 2, 3), 3), [1.0, 2.0, 3.0], atol=0)


@pytest.mark.parametrize(
    ("value", "n", "minimum", "message"),
    [
        ("20", None, None, r"^C\.k must be a number or one per joint, got '20'$"),
        ([], None, None, r"^C\.k must be a number or one per joint, got \[\]$"),
        ([1.0, 2.0], 3, None, r"^C\.k must have one entry per joint \(3\), got \[1\.0, 2\.0\]$"),
        ([1.0, float("nan")], None, None, r"^C\.k\[1\] must be finite, got nan$"),
        ([1.0, "a"], None, None, r"^C\.k\[1\] must be a number, got 'a'$"),
        (-1.0, None, 0.0, r"^C\.k must be > 0, got -1\.0$"),
        ([1.0, 0.0], None, 0.0, r"^C\.k\[1\] must be > 0, got 0\.0$"),
        (True, None, None, r"^C\.k must be a number or one per joint, got True$"),
    ],
)
def test_what_is_refused_is_named(value: object, n: int | None, minimum: float | None, message: str) -> None:
    with pytest.raises(InvalidParameterError, match=message):
        per_joint("C", "k", value, n, minimum)


def test_non_strict_minimum_allows_the_bound() -> None:
    assert per_joint("C", "f", [0.0, 1.0], minimum=0.0, strict=False) == (0.0, 1.0)
    with pytest.raises(InvalidParameterError, match=r"C\.f\[0\] must be >= 0, got -0\.5"):
        per_joint("C", "f", [-0.5, 1.0], minimum=0.0, strict=False)


@pytest.mark.parametrize("config", [MomentumConfig, PaperConfig, AdaptiveConfig])
def test_every_detector_config_takes_per_joint_gains_through_the_one_rule(config: type) -> None:
    assert config(k=[1.0, 2.0, 3.0]).k == (1.0, 2.0, 3.0)
    with pytest.raises(InvalidParameterError, match=rf"{config.__name__}\.k\[2\] must be > 0, got -3\.0"):
        config(k=[1.0, 2.0, -3.0])


def _scenario_file(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "gains.toml"
    path.write_text("duration_s = 0.3\npushes = []\n" + body)
    return path


def test_per_joint_k_of_every_detector_is_read_from_a_scenario_file(tmp_path: Path) -> None:
    path = _scenario_file(
        tmp_path,
        "[detectors.momentum]\nk = [20.0, 30.0, 40.0]\n"
        "[detectors.paper]\nk = [0.2, 0.3, 0.4]\n"
        "[detectors.adaptive]\nk = [20, 30, 40]\n",
    )
    scenario = load_scenario(path)
    assert [d.config.k for d in scenario.detectors] == [(20.0, 30.0, 40.0), (0.2, 0.3, 0.4), (20.0, 30.0, 40.0)]


def test_a_scenario_file_with_per_joint_k_runs(tmp_path: Path, capsys) -> None:
    path = _scenario_file(tmp_path, "[detectors.momentum]\nk = [20.0, 30.0, 40.0]\n")
    assert main(["run", str(path), *QUIET, "--out", str(tmp_path / "out")]) == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["parameters"]["detectors"]["momentum"]["config"]["k"] == [20.0, 30.0, 40.0]


@pytest.mark.parametrize(
    ("k", "needle"),
    [
        ("[20.0, 30.0]", "key 'detectors.momentum.k': must have one entry per joint (3), got [20.0, 30.0]"),
        ("[20.0, -30.0, 1.0]", "key 'detectors.momentum.k[1]': must be > 0, got -30.0"),
        ('"fast"', "key 'detectors.momentum.k': must be a number or a list of numbers, one per joint, got 'fast'"),
    ],
)
def test_a_wrong_per_joint_k_in_a_file_is_one_line(tmp_path: Path, capsys, k: str, needle: str) -> None:
    path = _scenario_file(tmp_path, f"[detectors.momentum]\nk = {k}\n")
    assert main(["run", str(path), *QUIET, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert needle in err, err
    assert not (tmp_path / "out").exists()


def test_k_flag_takes_one_gain_per_joint(tmp_path: Path) -> None:
    out = tmp_path / "out"
    argv = ["run", "--no-push", "--duration", "0.3", "--detectors", "momentum,adaptive", "--k", "20,30,40"]
    assert main([*argv, *QUIET, "--out", str(out)]) == 0
    detectors = json.loads((out / "summary.json").read_text())["parameters"]["detectors"]
    assert detectors["momentum"]["config"]["k"] == [20.0, 30.0, 40.0]
    assert detectors["adaptive"]["config"]["k"] == [20.0, 30.0, 40.0]


def test_k_flag_names_a_detector_for_its_own_per_joint_gains(tmp_path: Path) -> None:
    out = tmp_path / "out"
    argv = ["run", "--no-push", "--duration", "0.3", "--k", "momentum=20,30,40,paper=0.5"]
    assert main([*argv, *QUIET, "--out", str(out)]) == 0
    detectors = json.loads((out / "summary.json").read_text())["parameters"]["detectors"]
    assert detectors["momentum"]["config"]["k"] == [20.0, 30.0, 40.0]
    assert detectors["paper"]["config"]["k"] == 0.5
    assert detectors["adaptive"]["config"]["k"] == AdaptiveConfig().k


@pytest.mark.parametrize(
    ("flags", "needle"),
    [
        (["--k", "20,30"], "--k: must have one entry per joint (3), got [20.0, 30.0]"),
        (["--k", "-1"], "--k: must be > 0, got -1.0"),
        (["--k", "fast"], "--k needs a number, one per joint or NAME=NUMBER, got 'fast'"),
        (["--k", "20,nan,30"], "--k[1]: must be finite, got nan"),
        (["--gamma", "1,2"], "--gamma takes one number per detector (NAME=NUMBER,...), got '1,2'"),
        (["--thresholds", "1,2"], "--thresholds: must have one entry per joint (3), got [1.0, 2.0]"),
    ],
)
def test_a_wrong_per_joint_flag_is_one_line(tmp_path: Path, capsys, flags: list[str], needle: str) -> None:
    out = tmp_path / "out"
    assert main(["run", "--no-push", "--duration", "0.3", *flags, *QUIET, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith("collision-testbed: error:")]
    assert "Traceback" not in err and len(lines) == 1, err
    assert needle in lines[0], err
    assert not out.exists()
