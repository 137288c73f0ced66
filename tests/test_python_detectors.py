"""A user's detector in plain Python, held to the project's promises: what it does wrong is one line naming
it, the sample and the time (never a traceback, never a result); its module is found beside the scenario
file or in the working directory; the table's other keys reach its factory; a scalar residual has width 1."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from detector.cli.commands import main
from detector.detectors.python import PythonConfig, PythonDetector, load_python_detector
from detector.exceptions import DetectorError, InvalidParameterError, TestbedError
from detector.io.scenario import load_scenario
from detector.model.dynamics import AnalyticModel
from detector.robot.arm import ArmParams

QUIET = ["--no-recording", "--no-figures"]

USER_MODULE = '''
import numpy as np


class Det:
    """Zero, then from sample ``at`` on what ``mode`` says."""

    def __init__(self, model, dt_s, mode="ok", at=3, gain=1.0):
        self.n, self.mode, self.at, self.gain, self.i = model.n, mode, at, gain, 0

    def update(self, q, qd, tau):
        self.i += 1
        r = np.zeros(self.n)
        if self.i <= self.at or self.mode == "ok":
            return self.gain * r
        if self.mode == "nan":
            r[0] = np.nan
        elif self.mode == "inf":
            r[1] = np.inf
        elif self.mode == "raise":
            raise RuntimeError("my bug")
        elif self.mode == "string":
            return "zero"
        elif self.mode == "strings":
            return ["a", "b", "c"]
        elif self.mode == "short":
            return r[:2]
        elif self.mode == "none":
            return None
        return r


class Scalar:
    """An energy-like scalar residual: width 1."""

    width = 1

    def __init__(self, model, dt_s):
        self.k = 0

    def update(self, q, qd, tau):
        self.k += 1
        return float(self.k)


class Picky:
    def __init__(self, model, dt_s, gain):
        self.gain = gain

    def update(self, q, qd, tau):
        return np.zeros(len(q))
'''

_names = itertools.count()


def _module(directory: Path) -> str:
    """A fresh module (a new name each time: the interpreter caches modules by name) in ``directory``."""
    name = f"user_det_{next(_names)}_{abs(hash(str(directory))) % 10**8}"
    directory.mkdir(parents=True, exist_ok=True)
    (directory / f"{name}.py").write_text(USER_MODULE)
    return name


def _scenario(directory: Path, module: str, extra: str = "", cls: str = "Det") -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / "mine.toml"
    path.write_text(
        f'duration_s = 0.3\npushes = []\n[detectors.mine]\nkind = "python"\ntarget = "{module}:{cls}"\n{extra}'
    )
    return path


def _one_error_line(err: str) -> str:
    assert "Traceback" not in err, err
    lines = [line for line in err.splitlines() if line.startswith("collision-testbed: error:")]
    assert len(lines) == 1, err
    return lines[0]


@pytest.mark.parametrize(
    ("mode", "needle"),
    [
        ("nan", "returned a non-finite residual at sample 3 (t = 0.003 s): [nan, 0.0, 0.0]"),
        ("inf", "returned a non-finite residual at sample 3 (t = 0.003 s): [0.0, inf, 0.0]"),
        ("raise", "raised RuntimeError at sample 3 (t = 0.003 s): my bug"),
        ("string", "returned 'zero' at sample 3 (t = 0.003 s), not a residual (3 numbers)"),
        ("strings", "returned ['a', 'b', 'c'] at sample 3 (t = 0.003 s), not numbers"),
        ("none", "returned None at sample 3 (t = 0.003 s), not a residual (3 numbers)"),
        ("short", "returned a residual of shape (2,) at sample 3 (t = 0.003 s), expected (3,): [0.0, 0.0]"),
    ],
)
def test_a_misbehaving_detector_is_one_line_and_no_result(
    tmp_path: Path, capsys, monkeypatch, mode: str, needle: str
) -> None:
    monkeypatch.chdir(tmp_path)
    module = _module(tmp_path)
    path = _scenario(tmp_path, module, f'mode = "{mode}"\n')
    out = tmp_path / "out"
    assert main(["run", str(path), *QUIET, "--out", str(out)]) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert f"detector 'mine' ({module}:Det) {needle}" in line, line
    assert not out.exists()  # nothing of it is reported as a result


def test_a_well_behaved_detector_gets_its_options_and_runs(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    module = _module(tmp_path / "scen")
    path = _scenario(tmp_path / "scen", module, "gain = 30.0\nat = 2\n")
    config = load_scenario(path).detectors[0].config
    assert config == PythonConfig(f"{module}:Det", (str((tmp_path / "scen").absolute()),), (("gain", 30.0), ("at", 2)))
    built = load_python_detector(config, AnalyticModel(ArmParams()), 0.001, "mine")
    assert (built.detector.gain, built.detector.at) == (30.0, 2)
    out = tmp_path / "out"
    assert main(["run", str(path), *QUIET, "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["detectors"]["mine"]["false_alarms"]["count"] == 0
    assert summary["parameters"]["detectors"]["mine"]["config"]["options"] == [["gain", 30.0], ["at", 2]]


def test_a_key_the_factory_does_not_take_is_named(tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    module = _module(tmp_path)
    path = _scenario(tmp_path, module, "gian = 30.0\n", cls="Picky")
    assert main(["run", str(path), *QUIET, "--out", str(tmp_path / "out")]) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert f"detector 'mine' ({module}:Picky)" in line and "gian" in line, line


def test_a_table_as_an_option_is_refused_at_its_key(tmp_path: Path, capsys) -> None:
    path = _scenario(tmp_path, "m", "[detectors.mine.extra]\na = 1\n")
    assert main(["run", str(path), *QUIET, "--out", str(tmp_path / "out")]) == 2
    assert "key 'detectors.mine.extra': is a table" in _one_error_line(capsys.readouterr().err)


def test_a_module_found_nowhere_says_where_it_looked(tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    path = _scenario(tmp_path / "scen", "no_such_user_module")
    assert main(["run", str(path), *QUIET, "--out", str(tmp_path / "out")]) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert "no module 'no_such_user_module' in " in line, line
    assert str((tmp_path / "scen").absolute()) in line and "PYTHONPATH" in line, line


def test_the_module_beside_the_scenario_file_is_found_from_another_directory(tmp_path: Path) -> None:
    module = _module(tmp_path / "scen")
    path = _scenario(tmp_path / "scen", module)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    done = subprocess.run(
        [sys.executable, "-m", "detector.cli", "run", str(path), *QUIET, "--out", "o"],
        capture_output=True,
        text=True,
        cwd=elsewhere,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    assert "mine" in json.loads((elsewhere / "o" / "summary.json").read_text())["detectors"]


def test_the_module_in_the_working_directory_is_found(tmp_path: Path, monkeypatch) -> None:
    module = _module(tmp_path / "work")
    monkeypatch.chdir(tmp_path / "work")
    config = PythonConfig(f"{module}:Det")
    det = load_python_detector(config, AnalyticModel(ArmParams()), 0.001, "mine")
    assert isinstance(det, PythonDetector)
    assert str(tmp_path / "work") not in sys.path  # only while it was imported


def test_a_scalar_residual_has_width_one_through_run(tmp_path: Path, monkeypatch) -> None:
    module = _module(tmp_path)
    monkeypatch.chdir(tmp_path)
    det = load_python_detector(PythonConfig(f"{module}:Scalar"), AnalyticModel(ArmParams()), 0.001, "energy")
    assert det.width == 1
    m = 5
    q, qd, tau = np.zeros((m, 3)), np.zeros((m, 3)), np.zeros((m, 3))
    residual, adapting = np.zeros((m, 1)), np.zeros(m, dtype=np.bool_)
    assert det.run(q, qd, tau, residual, adapting) is None
    np.testing.assert_allclose(residual[:, 0], [1.0, 2.0, 3.0, 4.0, 5.0], atol=0)
    np.testing.assert_allclose(det.update(q[0], qd[0], tau[0]), [6.0], atol=0)
    with pytest.raises(InvalidParameterError, match=r"residual must be a float64 array of shape \(5, 1\)"):
        det.run(q, qd, tau, np.zeros((m, 3)), adapting)


def test_a_declared_width_is_held_to(tmp_path: Path) -> None:
    class Wide:
        width = 1

        def update(self, q, qd, tau):
            return np.zeros(3)

    class Odd:
        width = 2

        def update(self, q, qd, tau):
            return np.zeros(2)

    model = AnalyticModel(ArmParams())
    det = PythonDetector(Wide(), 0.001, model=model, name="w")
    with pytest.raises(DetectorError, match=r"^detector 'w' \(Wide\) returned a residual of shape \(3,\) at sample 0"):
        det.update(np.zeros(3), np.zeros(3), np.zeros(3))
    with pytest.raises(DetectorError, match=r"width must be 1 \(a scalar residual\) or 3 \(one per joint\), got 2"):
        PythonDetector(Odd(), 0.001, model=model, name="o")


def test_python_config_stays_hashable_and_refuses_bad_options() -> None:
    config = PythonConfig("m:D", ("rel",), (("gains", [1.0, [2.0]]),))
    assert hash(config) == hash(PythonConfig("m:D", ("rel",), (("gains", (1.0, (2.0,))),)))
    assert config.search_path == (str(Path("rel").absolute()),)
    with pytest.raises(InvalidParameterError, match="options must be"):
        PythonConfig("m:D", options=(("a", 1), ("a", 2)))


def test_a_sweep_of_a_scenario_file_runs_its_python_detector_in_the_workers(
    tmp_path: Path, capsys, monkeypatch
) -> None:
    from detector.sweep.run import load_results

    module = _module(tmp_path / "scen")
    path = _scenario(tmp_path / "scen", module, "gain = 2.0\n[detectors.momentum]\n")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)  # the module is found beside the file, in every worker
    argv = ["sweep", "--scenario", str(path), "--magnitudes", "5,10", "--onsets", "0.1", "--durations", "0.1"]
    argv += ["--directions", "1,0,0", "--duration", "0.3", "--workers", "2"]
    assert main(argv) == 0, capsys.readouterr().err
    out = elsewhere / "runs" / "sweep-mine-arm3r"  # named after the file's stem
    rows = load_results(out).to_pylist()
    assert sorted((r["magnitude_n"], r["detector"]) for r in rows) == [
        (5.0, "mine"),
        (5.0, "momentum"),
        (10.0, "mine"),
        (10.0, "momentum"),
    ]
    assert all(r["error"] is None for r in rows)
    assert not any(r["detected"] for r in rows if r["detector"] == "mine")  # it returns zeros


def test_a_sweep_of_a_scenario_file_keeps_its_robot_table_and_refuses_an_edited_file(tmp_path: Path) -> None:
    from detector.sweep.run import SweepConfig, run_sweep

    path = tmp_path / "chain.toml"
    path.write_text('duration_s = 0.3\npushes = []\n[robot]\nname = "chain4"\n[detectors.momentum]\n')
    config = SweepConfig(
        scenario=str(path),
        magnitudes=(5.0,),
        onsets=(0.1,),
        durations=(0.1,),
        duration_s=0.3,
        directions=(("x", (1.0, 0.0, 0.0)),),
    )
    assert config.resolve_scenario().episode.arm.n == 4
    assert config.robot == ""  # the file's robot
    out = tmp_path / "out"
    assert run_sweep(config, out, workers=1)["failed"] == 0
    path.write_text('duration_s = 0.3\npushes = []\n[robot]\nname = "chain5"\n[detectors.momentum]\n')
    with pytest.raises(TestbedError, match="scenario_sha256"):
        run_sweep(config, out, workers=1, resume=True)
