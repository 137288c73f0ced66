"""Faults done to the real command: hostile --out paths, kills, a second writer, foreign point files.

Each fault is done to a real ``python -m detector.cli`` process (in ``tmp_path``), and the test checks
what is left on disk and in the process table afterwards; quick checks around a fault (a baseline run, a
second refusal) call ``main`` in this process. The waits below only guard against a hang; nothing here
asserts how long anything takes.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from detector.cli import commands as cli
from detector.io._outdir import MARKER

pytestmark = pytest.mark.slow  # kills and restarts real processes

CLI = [sys.executable, "-m", "detector.cli"]
QUICK_RUN = ["run", "--no-push", "--duration", "1", "--no-recording", "--no-figures"]
# 12 points of 4 s, two workers: a sweep that is still running when its first point is on disk.
GRID = ["--magnitudes", "0:60:6", "--onsets", "1", "--durations", "0.5", "--duration", "4"]
SWEEP = ["sweep", *GRID, "--detectors", "momentum,adaptive", "--workers", "2"]
HANG = 180.0  # [s] a guard against a hung subprocess, not a timing requirement
needs_proc = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads the process table in /proc")


def _cli(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, *args], cwd=cwd, capture_output=True, text=True, timeout=HANG)


def _start(cwd: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen([*CLI, *args], cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _wait_for(condition: Callable[[], object], what: str, process: subprocess.Popen | None = None):
    deadline = time.monotonic() + HANG
    while time.monotonic() < deadline:
        found = condition()
        if found:
            return found
        if process is not None and process.poll() is not None:
            pytest.fail(f"the process ended ({process.returncode}) before {what}: {process.stderr.read()}")
        time.sleep(0.02)
    pytest.fail(f"no {what}")


def _error_line(result: subprocess.CompletedProcess) -> str:
    """The one line a refused command prints."""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("collision-testbed: error: "), result.stderr
    return lines[0]


def _snapshot(path: Path) -> dict[str, bytes]:
    return {str(p.relative_to(path)): p.read_bytes() if p.is_file() else b"<dir>" for p in sorted(path.rglob("*"))}


def _children(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(entry.name))
    return out


def _ended(pid: int) -> bool:
    try:
        return (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0] in ("Z", "X")
    except OSError:
        return True


def _leftovers(directory: Path) -> list[str]:
    """This program's temporary and lock entries in ``directory``."""
    return sorted(p.name for p in directory.iterdir() if ".tmp-" in p.name or ".old-" in p.name or p.suffix == ".lock")


# ---------------------------------------------------------------- --out that is not ours
def test_out_refuses_a_folder_of_user_files(tmp_path: Path) -> None:
    user = tmp_path / "thesis"
    (user / "chapters").mkdir(parents=True)
    (user / "thesis.txt").write_text("four years of work")
    (user / "chapters" / "one.tex").write_text("\\chapter{One}")
    before = _snapshot(user)
    for command in (QUICK_RUN, [*SWEEP, "--workers", "1"]):
        result = _cli(tmp_path, *command, "--out", "thesis")
        assert result.returncode == 2
        line = _error_line(result)
        assert "holds other files" in line and "chapters" in line and "choose another --out" in line
        assert _snapshot(user) == before
        assert sorted(p.name for p in tmp_path.iterdir()) == ["thesis"]


def test_out_refuses_a_file(tmp_path: Path) -> None:
    (tmp_path / "afile.txt").write_text("mine")
    result = _cli(tmp_path, *QUICK_RUN, "--out", "afile.txt")
    assert result.returncode == 2
    assert "is an existing file" in _error_line(result)
    assert (tmp_path / "afile.txt").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile.txt"]


def test_out_refuses_the_current_directory(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("keep")
    result = _cli(tmp_path, *QUICK_RUN, "--out", ".")
    assert result.returncode == 2
    assert "is the current directory" in _error_line(result)
    assert _snapshot(tmp_path) == {"notes.txt": b"keep"}


@pytest.mark.parametrize("out", ["..", "/", "~"])
def test_out_refuses_what_holds_the_current_directory(tmp_path: Path, out: str, capsys, monkeypatch) -> None:
    (tmp_path / "work").mkdir()
    monkeypatch.chdir(tmp_path / "work")
    monkeypatch.setenv("HOME", str(tmp_path))
    before = _snapshot(tmp_path)
    assert cli.main([*QUICK_RUN, "--out", str(Path(out).expanduser())]) == 2
    assert "choose" in capsys.readouterr().err
    assert _snapshot(tmp_path) == before


def test_out_replaces_an_earlier_run_but_not_a_sweep(tmp_path: Path, capsys) -> None:
    out = tmp_path / "o"
    assert cli.main([*QUICK_RUN, "--out", str(out)]) == 0
    marker = json.loads((out / MARKER).read_text())
    assert marker["kind"] == "run" and marker["program"] == "collision-testbed" and marker["version"]
    assert cli.main([*QUICK_RUN, "--seed", "3", "--out", str(out)]) == 0
    assert json.loads((out / "summary.json").read_text())["parameters"]["episode"]["seed"] == 3
    (out / "notes.txt").write_text("what I saw")  # put into a run directory by hand: it is not replaced
    capsys.readouterr()
    assert cli.main([*QUICK_RUN, "--out", str(out)]) == 2
    assert "also holds files it did not write (notes.txt)" in capsys.readouterr().err
    assert (out / "notes.txt").read_text() == "what I saw"
    (tmp_path / "s").mkdir()
    (tmp_path / "s" / MARKER).write_text(json.dumps({**marker, "kind": "sweep"}))
    capsys.readouterr()
    assert cli.main([*QUICK_RUN, "--out", str(tmp_path / "s")]) == 2
    assert "holds a sweep of collision-testbed, not a run" in capsys.readouterr().err
    assert _leftovers(tmp_path) == []


def test_a_failed_swap_keeps_the_new_results_and_says_where(tmp_path: Path, capsys, monkeypatch) -> None:
    import detector.io.runner

    out = tmp_path / "o"
    assert cli.main([*QUICK_RUN, "--out", str(out)]) == 0
    before = (out / "summary.json").read_text()
    real = os.replace

    def cannot_move_the_old_one(src, dst) -> None:
        if Path(src).resolve() == out.resolve():
            raise OSError(16, "Device or resource busy")
        real(src, dst)

    monkeypatch.setattr(detector.io.runner.os, "replace", cannot_move_the_old_one)
    assert cli.main([*QUICK_RUN, "--seed", "5", "--out", str(out)]) == 2
    message = capsys.readouterr().err
    assert "cannot replace the output directory" in message and "it is unchanged" in message
    kept = [p for p in tmp_path.iterdir() if p.name.startswith("o.new-")]
    assert len(kept) == 1 and str(kept[0]) in message
    assert json.loads((kept[0] / "summary.json").read_text())["parameters"]["episode"]["seed"] == 5
    assert (out / "summary.json").read_text() == before
    assert _leftovers(tmp_path) == []


# ---------------------------------------------------------------- kills of a run, a second writer
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
def test_a_killed_run_keeps_the_earlier_output_and_leaves_nothing(tmp_path: Path, sig: signal.Signals) -> None:
    runs = tmp_path / "runs"
    assert cli.main([*QUICK_RUN, "--out", str(runs / "keep")]) == 0
    before = _snapshot(runs / "keep")
    # A long run with recording and figures, killed while it works in its temporary directory.
    run = _start(tmp_path, "run", "--duration", "120", "--out", "runs/keep")
    _wait_for(lambda: list(runs.glob(f".keep.tmp-{run.pid}")), "temporary directory", run)
    if sig == signal.SIGTERM:
        # Meanwhile a second writer is refused at once, naming the first one.
        second = _cli(tmp_path, *QUICK_RUN, "--out", "runs/keep")
        assert second.returncode == 2
        assert f"being written by another collision-testbed (PID {run.pid}" in _error_line(second)
    run.send_signal(sig)
    _, err = run.communicate(timeout=HANG)
    assert _snapshot(runs / "keep") == before
    if sig == signal.SIGTERM:
        assert run.returncode == 143 and "collision-testbed: terminated (SIGTERM)" in err
        assert _leftovers(runs) == []
    else:
        assert run.returncode == -signal.SIGKILL
        assert f".keep.tmp-{run.pid}" in _leftovers(runs)
        # The next run into the same parent removes what the killed one left.
        assert _cli(tmp_path, *QUICK_RUN, "--out", "runs/other").returncode == 0
        assert _leftovers(runs) == []
        assert _snapshot(runs / "keep") == before


def test_mujoco_log_does_not_land_in_the_working_directory(tmp_path: Path) -> None:
    import mujoco

    if hasattr(mujoco, "MjLogConfig"):
        assert not mujoco.MjLogConfig.get().logto_file  # turned off by importing detector
    # A push far beyond anything physical: MuJoCo warns (unstable simulation) during the episode.
    _cli(tmp_path, "run", "--duration", "2", "--push", "0.5,0.2,1e12,0,0", "--no-recording", "--out", "o")
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


# ---------------------------------------------------------------- sweeps
def _sweep_killed(
    tmp_path: Path, sig: signal.Signals, meanwhile: Callable[[int], None] | None = None
) -> tuple[Path, str]:
    """Start the sweep into ``tmp_path/s``, kill it after its first point, check its processes are gone."""
    out = tmp_path / "s"
    sweep = _start(tmp_path, *SWEEP, "--out", "s")
    _wait_for(lambda: list((out / "points").glob("point-*.parquet")), "point file", sweep)
    # The resource tracker and both workers are up by now (the workers are started with the first tasks).
    family = _wait_for(lambda: k if len(k := _children(sweep.pid)) >= 3 else None, "worker processes", sweep)
    if meanwhile is not None:
        meanwhile(sweep.pid)
    sweep.send_signal(sig)
    _, err = sweep.communicate(timeout=HANG)
    assert sweep.returncode == (143 if sig == signal.SIGTERM else -signal.SIGKILL), err
    _wait_for(lambda: all(_ended(pid) for pid in family), f"end of the sweep's processes {family}")
    return out, err


def _points(out: Path) -> list[str]:
    return sorted(p.name for p in (out / "points").iterdir())


@needs_proc
def test_a_sigtermed_sweep_ends_its_workers_and_leaves_no_temporary_file(tmp_path: Path, capsys) -> None:
    def second_writer(pid: int) -> None:  # in this process: quicker, and the sweep is still running
        assert cli.main([*SWEEP, "--resume", "--out", str(tmp_path / "s")]) == 2
        assert f"being written by another collision-testbed (PID {pid}" in capsys.readouterr().err

    out, err = _sweep_killed(tmp_path, signal.SIGTERM, second_writer)
    assert "collision-testbed: terminated (SIGTERM)" in err
    assert _leftovers(tmp_path) == [] and _leftovers(out) == [] and _leftovers(out / "points") == []
    import pyarrow.parquet as pq

    for name in _points(out):
        assert pq.read_table(out / "points" / name).num_rows == 2  # whole files only: two detectors


@needs_proc
def test_a_sigkilled_sweep_resumes_with_its_own_points_only(tmp_path: Path, capsys) -> None:
    out, _ = _sweep_killed(tmp_path, signal.SIGKILL)
    # SIGKILL cannot be caught: a worker killed while writing leaves its temporary file, which the next
    # sweep on the directory removes (checked at the end); every other file is a finished point.
    done = [n for n in _points(out) if not n.startswith(".")]
    assert done and all(n.startswith("point-") for n in done)
    assert all(".tmp-" in n for n in _points(out) if n.startswith(".")), _points(out)
    # The lock file of the killed sweep is stale: the next writers are not refused because of it.
    before = _snapshot(out)
    # Another grid on the same directory: refused, and nothing changes.
    other = _cli(tmp_path, *SWEEP, "--magnitudes", "5,25", "--out", "s")
    assert other.returncode == 2 and "holds a sweep of another grid (magnitudes" in _error_line(other)
    assert _snapshot(out) == before
    # Likewise with --resume, and the same grid without --resume (in this process: quicker).
    assert cli.main([*SWEEP, "--magnitudes", "5,25", "--resume", "--out", str(out)]) == 2
    assert cli.main([*SWEEP, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--resume: " in err and "is a sweep with magnitudes" in err and "use --resume to continue it" in err
    assert _snapshot(out) == before
    # Plant a copy of a finished point under another index, a truncated point and a stray file.
    first = out / "points" / done[0]
    shutil.copy(first, out / "points" / "point-000011.parquet")
    (out / "points" / "point-000010.parquet").write_bytes(first.read_bytes()[:200])
    shutil.copy(first, out / "points" / "copy of point.parquet")
    resumed = _cli(tmp_path, *SWEEP, "--resume", "--workers", "1", "--out", "s")
    assert resumed.returncode == 0, resumed.stderr
    warnings = [line for line in resumed.stderr.splitlines() if line.startswith("collision-testbed: warning:")]
    assert len(warnings) == 3, resumed.stderr
    assert any("point-000011.parquet" in w and "not the 11 of its name" in w for w in warnings)
    assert any("point-000010.parquet" in w and "unreadable" in w and "run again" in w for w in warnings)
    assert any("copy of point.parquet" in w and "not a point file" in w for w in warnings)
    import pyarrow.parquet as pq

    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert sorted({r["index"] for r in rows}) == list(range(12)) and len(rows) == 12 * 2
    summary = json.loads((out / "summary.json").read_text())
    resumable = set(done) - {"point-000010.parquet", "point-000011.parquet"}
    assert summary["facts"]["points"] == 12 and summary["facts"]["skipped"] == len(resumable)
    assert sorted({r["magnitude_n"] for r in rows}) == pytest.approx([12.0 * i for i in range(6)])
    assert all(p.stat().st_size > 0 for p in (out / "figures").iterdir())
    assert _leftovers(tmp_path) == [] and _leftovers(out) == [] and _leftovers(out / "points") == []
    assert _leftovers(out / "figures") == []


def test_sweep_figures_are_written_whole_or_not_at_all(tmp_path: Path, monkeypatch) -> None:
    from matplotlib.figure import Figure

    from detector.sweep.report import summarize_sweep, write_sweep_figures
    from detector.sweep.run import SweepConfig, load_results, run_sweep

    config = SweepConfig(magnitudes=(60.0,), onsets=(1.0,), durations=(0.5,), duration_s=3.0, detectors=("momentum",))
    facts = run_sweep(config, tmp_path / "s", workers=1)
    table = load_results(tmp_path / "s")
    real = Figure.savefig
    calls = []

    def killed_while_writing(self, fname, *args, **kwargs) -> None:
        calls.append(fname)
        if len(calls) == 2:
            Path(fname).write_bytes(b"")  # the half-written second figure
            raise KeyboardInterrupt
        real(self, fname, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", killed_while_writing)
    with pytest.raises(KeyboardInterrupt):
        write_sweep_figures(table, summarize_sweep(table, facts), tmp_path / "s" / "figures")
    written = sorted((tmp_path / "s" / "figures").iterdir())
    assert len(written) == 1 and written[0].stat().st_size > 0 and not written[0].name.startswith(".")


def test_an_unreachable_scheduler_creates_nothing(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    from detector import ConfigError
    from detector.sweep.run import SweepConfig, run_sweep

    config = SweepConfig(magnitudes=(60.0,), onsets=(1.0,), durations=(0.5,), duration_s=3.0)
    with pytest.raises(ConfigError, match="cannot reach the Dask scheduler"):
        run_sweep(config, tmp_path / "runs" / "d", scheduler="tcp://127.0.0.1:9", scheduler_timeout_s=1.0)
    assert list(tmp_path.iterdir()) == []


def test_only_this_programs_leftovers_of_dead_processes_are_removed(tmp_path: Path) -> None:
    from detector.io._outdir import remove_stale, write_marker

    done = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    dead, alive = int(done.stdout), os.getppid()
    user = tmp_path / f".thesis.tmp-{dead}"  # the pattern, but a user's folder: not ours
    user.mkdir()
    (user / "chapter.txt").write_text("mine")
    for name in (f".a.tmp-{dead}", f".b.tmp-{alive}", f".c.old-{dead}", f".d.old-{dead}"):
        (tmp_path / name).mkdir()
        write_marker(tmp_path / name, "run")
    (tmp_path / "d").mkdir()  # d exists: its old copy goes; c is missing: its old copy comes back
    (tmp_path / ".e.lock").write_text(f"{dead}\n")
    (tmp_path / ".f.lock").write_text(f"{alive}\n")
    remove_stale(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == [f".b.tmp-{alive}", ".f.lock", f".thesis.tmp-{dead}", "c", "d"]
    assert (user / "chapter.txt").read_text() == "mine"


# ---------------------------------------------------------------- found by a hostile user's second pass
def test_a_run_directory_with_a_user_file_below_its_top_is_not_replaced(tmp_path: Path) -> None:
    assert _cli(tmp_path, "run", "--no-push", "--duration", "1", "--no-recording", "--out", "r").returncode == 0
    (tmp_path / "r" / "figures" / "notes.txt").write_text("mine")
    result = _cli(tmp_path, *QUICK_RUN, "--out", "r")
    assert result.returncode == 2
    assert "figures/notes.txt" in _error_line(result)
    assert (tmp_path / "r" / "figures" / "notes.txt").read_text() == "mine"


def test_calibrate_replaces_only_its_own_thresholds_files(tmp_path: Path) -> None:
    calibrate = ["calibrate", "--duration", "1", "--detectors", "momentum"]
    (tmp_path / "notes.toml").write_text("my notes\n")
    result = _cli(tmp_path, *calibrate, "--out", "notes.toml")
    assert result.returncode == 2 and "did not write" in _error_line(result)
    assert (tmp_path / "notes.toml").read_text() == "my notes\n"
    for where in (".", "r/thr.toml"):  # a directory; inside a run directory, which the next run replaces
        if where != ".":
            assert _cli(tmp_path, *QUICK_RUN, "--out", "r").returncode == 0
        result = _cli(tmp_path, *calibrate, "--out", where)
        assert result.returncode == 2, where
        assert ("is a directory" if where == "." else "replaces whole") in _error_line(result)
    assert _cli(tmp_path, *calibrate, "--out", "thr.toml").returncode == 0
    assert _cli(tmp_path, *calibrate, "--out", "thr.toml").returncode == 0, "its own file is replaced"


def test_odd_inputs_and_outputs_get_one_line(tmp_path: Path) -> None:
    empty = _cli(tmp_path, *QUICK_RUN, "--out", "")
    assert empty.returncode == 2 and "--out is an empty path" in _error_line(empty)
    endless = _cli(tmp_path, "run", "--config", "/dev/zero")
    assert endless.returncode == 2 and "larger than 16 MiB" in _error_line(endless)
    huge = _cli(tmp_path, "sweep", "--magnitudes", "10", "--onsets", "0.5", "--durations", "0.2", "--duration", "1e5")
    assert huge.returncode == 2 and "every point would fail" in _error_line(huge)
    assert list(tmp_path.iterdir()) == [], "refused before anything was created"
    with open("/dev/full", "w") as full:
        result = subprocess.run(
            [*CLI, *QUICK_RUN, "--out", "o"], cwd=tmp_path, stdout=full, stderr=subprocess.PIPE, text=True, timeout=HANG
        )
    assert result.returncode == 2
    assert result.stderr.strip().endswith("cannot write to standard output: No space left on device")
    assert "Traceback" not in result.stderr


def test_a_resume_over_damaged_sweep_files_gets_one_line(tmp_path: Path) -> None:
    grid = ["sweep", "--magnitudes", "10", "--onsets", "0.5", "--durations", "0.2", "--duration", "1"]
    sweep = [*grid, "--detectors", "momentum", "--workers", "1", "--out", "s"]
    assert _cli(tmp_path, *sweep).returncode == 0
    (tmp_path / "s" / "results.parquet").unlink()
    (tmp_path / "s" / "results.parquet").mkdir()
    result = _cli(tmp_path, *sweep, "--resume")
    assert result.returncode == 2 and "results.parquet': it is a directory" in result.stderr.splitlines()[-1]
    (tmp_path / "s" / "sweep.json").write_bytes(b"\xff\xfe\x00")
    result = _cli(tmp_path, *sweep, "--resume")
    assert result.returncode == 2 and "sweep.json: not UTF-8 text" in _error_line(result)


def test_an_output_inside_another_output_is_refused(tmp_path: Path) -> None:
    assert _cli(tmp_path, *QUICK_RUN, "--out", "r").returncode == 0
    nested = _cli(tmp_path, *QUICK_RUN, "--out", "r/sub")
    assert nested.returncode == 2 and "is inside the run directory" in _error_line(nested)
    assert not (tmp_path / "r" / "sub").exists()
    assert _cli(tmp_path, *QUICK_RUN, "--out", "r").returncode == 0, "r can still be replaced"


def test_a_failed_run_leaves_no_directory_it_made_and_a_corrupt_marker_is_named(tmp_path: Path) -> None:
    (tmp_path / "keep").mkdir()
    broken = ["run", "--duration", "1", "--push", "0.5,0.2,1e9,0,0", "--no-recording", "--no-figures"]
    result = _cli(tmp_path, *broken, "--out", "keep/a/b")
    assert result.returncode == 3 and "BADQACC" in result.stderr.strip().splitlines()[-1]  # after MuJoCo's lines
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["keep"]
    assert _cli(tmp_path, *QUICK_RUN, "--out", "r").returncode == 0
    (tmp_path / "r" / MARKER).write_text("not json")
    result = _cli(tmp_path, *QUICK_RUN, "--out", "r")
    assert result.returncode == 2 and f"its {MARKER} is not one this program wrote" in _error_line(result)


def test_a_run_killed_before_its_marker_is_in_place_leaves_nothing_after_the_next(tmp_path: Path) -> None:
    """A kill between making ``.NAME.tmp-PID`` and renaming its marker into place leaves a directory with only
    the half-written marker: the next run removes it; one holding anything else stays."""
    from detector.io._outdir import remove_stale

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    pid = int(dead.stdout)
    half = tmp_path / f".keep.tmp-{pid}"
    half.mkdir()
    (half / f".{MARKER}.tmp-{pid}").write_text("{")  # as detector.io._atomic names it
    other = tmp_path / f".other.tmp-{pid}"
    other.mkdir()
    (other / f".{MARKER}.tmp-{pid}").write_text("{")
    (other / "notes.txt").write_text("the user's")
    assert remove_stale(tmp_path) == [half]
    assert not half.exists() and (other / "notes.txt").exists()
