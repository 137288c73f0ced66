"""The documentation: its numbers are the scripts' output within physical tolerances, and its commands run.

Two kinds of test:

- Tables quoted in docs/ are compared with what the command beside them prints now, number by number:
  5 % or 0.05 (N m, s, parameter units) for measured quantities, 3 ms for delays. Round-off is never
  compared as digits: the scripts print it as a bound (``< 1e-12``), and that text must match.
- Every command written in README.md, docs/*.md and experiments/README.md runs, as written, from a
  directory that looks like the repository root after ``make run`` (symlinks to the repository's files,
  ``.venv`` pointing at the environment running these tests, and a ``runs/`` of its own, so nothing is
  written into the repository's ``runs/``). The long ones run in the shortened form ``SHORTENED`` gives.

The convention the docs follow: a command is a line of a fenced ``sh`` block (``# comments`` allowed) or
an inline code span that starts with ``.venv/bin/`` or ``make `` and has an argument; each starts with
``.venv/bin/`` or ``make``. Usage synopses with placeholders go in ``text`` blocks.
"""

from __future__ import annotations

import functools
import os
import re
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from detector.cli.commands import main

pytestmark = pytest.mark.slow  # runs every command of the docs

REPO = Path(__file__).resolve().parent.parent
DOCS = [REPO / "README.md", REPO / "experiments" / "README.md", *sorted((REPO / "docs").glob("*.md"))]

# ---------------------------------------------------------------- comparing numbers
NUMBER = re.compile(r"(?<![\w.])[-+−]?\d+(?:\.\d+)?(?:e[-+]?\d+)?(?!\w)")
REL, ABS, ABS_MS = 0.05, 0.05, 3.0


def _value(text: str) -> float:
    return float(text.replace("−", "-"))


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def _ms_columns(lines: list[str], i: int) -> set[int]:
    """Columns of the Markdown table holding line ``i`` whose header says [ms]."""
    for k in range(i, 0, -1):
        if re.fullmatch(r"\|(\s*-+\s*\|)+", lines[k].strip()):
            return {c for c, head in enumerate(_cells(lines[k - 1])) if "[ms]" in head}
        if not lines[k].startswith("|"):
            break
    return set()


def _compare_text(doc: list[str], out: list[str], rel: float = REL, abs_: float = ABS) -> list[str]:
    """Differences between a quoted block and the output: words exactly, numbers within the tolerances.

    A number is a delay (tolerance ``ABS_MS``) when it is followed by `` ms`` or sits in a Markdown column
    whose header says [ms].
    """
    problems = []
    if len(doc) != len(out):
        return [f"{len(doc)} lines quoted, {len(out)} printed"]
    for i, (a, b) in enumerate(zip(doc, out, strict=True)):
        skeleton = [re.sub(r"\s+", " ", NUMBER.sub("#", line)).strip() for line in (a, b)]
        if skeleton[0] != skeleton[1]:
            problems.append(f"line {i + 1}: quoted {a!r}\n  printed {b!r}")
            continue
        ms_cols = _ms_columns(doc, i) if a.startswith("|") else set()
        for x, y in zip(NUMBER.finditer(a), NUMBER.finditer(b), strict=True):
            column = a[: x.start()].count("|") - 1
            delay = a[x.end() :].startswith(" ms") or column in ms_cols
            tol = max(rel * abs(_value(y.group())), ABS_MS if delay else abs_)
            if abs(_value(x.group()) - _value(y.group())) > tol:
                problems.append(f"line {i + 1}: {x.group()} quoted, {y.group()} printed (tolerance {tol:g})")
    return problems


def test_the_comparison_means_something() -> None:
    row = ["| push 1 | joints 1,3; 10 ms; peaks j3 -3.50 | max abs r < 1e-12 N m | 1 (36.65 s) |"]
    close = "| push 1 | joints 1,3; 12 ms; peaks j3 -3.52 | max abs r < 1e-12 N m | 1 (36.9 s) |"
    assert _compare_text(row, [close]) == []
    for wrong in (
        "| push 1 | joints 1,2,3; 10 ms; peaks j3 -3.50 | max abs r < 1e-12 N m | 1 (36.65 s) |",  # joints
        "| push 1 | joints 1,3; 14 ms; peaks j3 -3.50 | max abs r < 1e-12 N m | 1 (36.65 s) |",  # delay
        "| push 1 | joints 1,3; 10 ms; peaks j3 -3.70 | max abs r < 1e-12 N m | 1 (36.65 s) |",  # peak
        "| push 1 | joints 1,3; 10 ms; peaks j3 -3.50 | max abs r 3.1e-12 N m | 1 (36.65 s) |",  # round-off
        "| push 1 | joints 1,3; 10 ms; peaks j3 -3.50 | max abs r < 1e-12 N m | 2 (36.65 s) |",  # count
    ):
        assert _compare_text(row, [wrong]), wrong


def _as_table(lines: list[str]) -> list[str]:
    """The push table ``collision-testbed run`` prints (columns two or more spaces apart) as Markdown."""
    out = []
    for i, line in enumerate(lines):
        if i == 0 or line[:1].isdigit():
            out.append("| " + " | ".join(re.split(r"\s{2,}", line.strip())) + " |")
            if i == 0:
                out.append("|---|")
        else:
            out.append(line)
    return out


def _marked(path: Path, tag: str) -> list[str]:
    match = re.search(rf"<!-- {tag}:start -->\n(.*?)\n<!-- {tag}:end -->", path.read_text(), re.S)
    assert match is not None, f"{path.name} lost its {tag} markers"
    return match.group(1).splitlines()


def _block_after(path: Path, command: str) -> list[str]:
    """The ``text`` block that follows the ``sh`` block holding just ``command``."""
    match = re.search(rf"```sh\n{re.escape(command)}\n```\n\n```text\n(.*?)\n```", path.read_text(), re.S)
    assert match is not None, f"{path.name}: no output block after `{command}`"
    return match.group(1).splitlines()


def _script(name: str) -> dict:
    import runpy

    return runpy.run_path(str(REPO / "experiments" / f"{name}.py"), run_name=name)


@functools.cache
def _scoreboard() -> dict:
    """The scoreboard script, loaded once: its two tables share the ``all-at-once`` episodes."""
    return _script("scoreboard")


# ---------------------------------------------------------------- tables against the scripts
def test_base_parameter_table_is_the_params_output(capsys) -> None:
    assert main(["params"]) == 0
    printed = [line for line in capsys.readouterr().out.splitlines() if line.startswith("|")]
    assert _compare_text(_marked(REPO / "docs" / "arm-and-model.md", "params-table"), printed, 1e-6, 1e-9) == []


def test_reproduction_table_is_the_scripts_output() -> None:
    printed = _script("reproduction")["report"]().splitlines()
    assert _compare_text(_marked(REPO / "docs" / "reproduction.md", "reproduction"), printed) == []


def test_reproduction_prints_round_off_as_a_bound() -> None:
    module = _script("reproduction")
    assert module["_small"](3.9e-15) == module["_small"](1.9e-15) == "< 1e-12"
    assert module["_small"](9.2e-05) == "9.2e-05"


@pytest.mark.parametrize("terminal", [False, True], ids=["pipe", "terminal"])
def test_paper_gains_shows_progress_only_on_a_terminal(terminal: bool, capsys, monkeypatch) -> None:
    monkeypatch.setattr(sys.stderr, "isatty", lambda: terminal)
    _script("paper_gains")["main"](["--k", "20", "--lambda1", "150", "--lambda2", "110"])
    out, err = capsys.readouterr()
    assert "2 settings: 0 diverged, 0 missed a push" in out
    if terminal:  # one line, rewritten in place, ended once
        assert err.count("\n") == 1 and err.endswith("\n") and err.count("\r") > 1 and "100%" in err
    else:
        assert err == ""


def test_unknown_dynamics_tables_are_the_scripts_output() -> None:
    printed = _script("unknown_dynamics")["report"]().splitlines()
    assert _compare_text(_marked(REPO / "docs" / "unknown-dynamics.md", "unknown-dynamics"), printed) == []


def test_robots_table_is_the_scripts_output() -> None:
    pytest.importorskip("detector.robot.urdf")
    module = _script("robots")
    robots = module["default_robots"]()
    if "panda" not in robots:
        pytest.skip("example-robot-data is not installed (the robots extra)")
    printed = module["report"](robots)[0].splitlines()
    assert _compare_text(_marked(REPO / "docs" / "robots.md", "robots"), printed) == []


def test_scoreboard_table_is_the_scripts_output() -> None:
    """The scenarios' scoreboard (the soak below it takes minutes and is quoted, not compared)."""
    module = _scoreboard()
    robots = module["default_robots"]()  # without the robots extra: the paper's arm's rows only
    printed = module["scenario_table"](robots).splitlines()
    quoted = _marked(REPO / "docs" / "scoreboard.md", "scoreboard")
    quoted = quoted[:2] + [line for line in quoted[2:] if line.split("|")[1].strip() in robots]
    assert _compare_text(quoted, printed) == []


def test_state_threshold_table_is_the_scripts_output() -> None:
    """The scoreboard's table of how high the state-dependent thresholds go (the rows of the robots here)."""
    module = _scoreboard()
    robots = module["default_robots"]()
    printed = module["state_threshold_table"](robots).splitlines()
    quoted = _marked(REPO / "docs" / "scoreboard.md", "state-thresholds")
    quoted = quoted[:2] + [line for line in quoted[2:] if line.split("|")[1].strip() in robots]
    assert _compare_text(quoted, printed) == []


@pytest.mark.parametrize(
    ("page", "args"),
    [("reproduction.md", []), ("reproduction.md", ["--model-error", "0.3"]), ("any-arm.md", ["--robot", "chain7"])],
    ids=["paper", "model-error", "chain7"],
)
def test_run_tables_are_the_runs_output(page: str, args: list[str], tmp_path: Path, capsys) -> None:
    command = shlex.join([".venv/bin/collision-testbed", "run", *args])
    quoted = _block_after(REPO / "docs" / page, command)
    assert main(["run", *args, "--out", str(tmp_path / "run"), "--no-recording", "--no-figures"]) == 0
    lines = capsys.readouterr().out.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("push  detector"))
    printed = [line for line in lines[start:] if not line.startswith("wrote ")]
    assert printed[0] == quoted[0], "the push table's header changed"
    assert _compare_text(_as_table(quoted), _as_table(printed)) == []


def test_docs_cite_the_paper_not_a_path() -> None:
    for path in DOCS:
        text = path.read_text()
        assert "shared/seed" not in text and "../shared" not in text, path
    readme = (REPO / "README.md").read_text()
    assert 'Piccione, "Adaptation of the residual vector for unknown dynamics"' in readme
    assert "September 9, 2024" in readme


# ---------------------------------------------------------------- every command runs
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)
SPAN = re.compile(r"`([^`]+)`")
INLINE_COMMAND = re.compile(r"(?:\.venv/bin/\S+|make)\s+\S")


def doc_commands() -> dict[str, list[str]]:
    """Every command in the docs, as written, with the files that write it."""
    found: dict[str, list[str]] = {}
    for path in DOCS:
        text = path.read_text()
        where = str(path.relative_to(REPO))
        for lang, body in FENCE.findall(text):
            if lang != "sh":
                continue
            for line in body.splitlines():
                words = shlex.split(line, comments=True)
                if words:
                    found.setdefault(shlex.join(words), []).append(where)
        for span in SPAN.findall(FENCE.sub("", text)):
            if INLINE_COMMAND.match(span):
                found.setdefault(shlex.join(shlex.split(span)), []).append(where)
    return found


COMMANDS = doc_commands()

# Long commands, and the shortened form this test runs instead (the command as written, options added).
SHORTENED = {
    ".venv/bin/collision-testbed run": "--duration 2 --no-figures",
    ".venv/bin/collision-testbed run --model-error 0.3": "--duration 2 --no-figures",
    ".venv/bin/collision-testbed run paper-contact-free": "--duration 2 --no-figures",
    ".venv/bin/collision-testbed run recommended": "--duration 2 --no-figures",
    ".venv/bin/collision-testbed run paper-code": "--duration 2 --no-figures",
    ".venv/bin/collision-testbed run payload": "--duration 2 --no-figures",
    ".venv/bin/collision-testbed calibrate": "--duration 2",
    ".venv/bin/collision-testbed sweep": "--magnitudes 20 --onsets 3 --durations 0.35 --duration 5 --workers 1",
    ".venv/bin/collision-testbed sweep --scenario recommended": (
        "--magnitudes 20 --onsets 3 --durations 0.35 --duration 5 --workers 1"
    ),
    ".venv/bin/collision-testbed bench": "--repeats 1 --workers 1",
    ".venv/bin/collision-testbed bench --robot chain7": "--repeats 1 --workers 1",
    ".venv/bin/collision-testbed bench --robot panda": "--repeats 1 --workers 1",
    ".venv/bin/collision-testbed bench --robot tests/models/arm4_hand.xml": "--repeats 1 --workers 1",
    ".venv/bin/python experiments/paper_gains.py": "--k 20 --lambda1 150 --lambda2 110",
    ".venv/bin/python experiments/unknown_dynamics.py": "--scenarios sensor-noise",
    ".venv/bin/python experiments/long_run.py": "--hours 0.01",
    ".venv/bin/python experiments/scoreboard.py": "--robots arm3r --soak-hours 0.01",
    # About 30 s as written (33 s at the lowest versions); their tables are compared in full elsewhere.
    ".venv/bin/collision-testbed run --robot chain7": "--no-figures",
    ".venv/bin/collision-testbed run --robot panda": "--no-figures",
    ".venv/bin/python experiments/robots.py": "--robots ur5",
    ".venv/bin/python experiments/refcounts.py": "--duration 5",
}

# Commands that need a tool a machine may lack (or lack the right to use): skipped where it is missing.
NEEDS = {".venv/bin/python experiments/refcounts.py": ("perf", "refcounts: perf recorded nothing")}

# Commands this test cannot run, and why.
NOT_RUN = {
    "make run": "it creates the environment this test runs in",
    "make test": "it runs this test",
    "make test-fast": "it runs the suite this test belongs to",
    "make lock": "it rewrites the repository's constraints.txt from the environment installed now",
    ".venv/bin/python -m pytest tests/test_in_loop.py": "it is a module of this suite, which runs it anyway",
    ".venv/bin/rerun runs/paper-collision-arm3r/recording.rrd": (
        "it opens a window; `rerun rrd verify` on the file runs"
    ),
    ".venv/bin/python experiments/menagerie.py --menagerie ../mujoco_menagerie": (
        "it needs a copy of MuJoCo Menagerie with its meshes, which CI does not have"
    ),
    ".venv/bin/collision-testbed run --robot ../mujoco_menagerie/unitree_z1/z1.xml --no-push --no-recording "
    "--no-figures": "it needs a copy of MuJoCo Menagerie, which CI does not have",
    ".venv/bin/collision-testbed run docs/examples/viscous-desired.toml --robot ../mujoco_menagerie/unitree_z1/z1.xml "
    "--no-push --no-recording --no-figures": "it needs a copy of MuJoCo Menagerie, which CI does not have",
}

AS_IS_LIMIT_S = 30.0  # a command that takes longer belongs in SHORTENED


def test_the_docs_write_commands_only_by_the_convention() -> None:
    assert COMMANDS, "no command found in the docs"
    for command, where in COMMANDS.items():
        assert command.startswith((".venv/bin/", "make ")), f"{where}: `{command}` is not run from .venv/bin"


def test_every_listed_command_is_still_in_the_docs() -> None:
    stale = sorted((set(SHORTENED) | set(NOT_RUN)) - set(COMMANDS))
    assert stale == [], f"listed in test_docs.py but in no doc any more: {stale}"


RUN = sorted(set(COMMANDS) - set(NOT_RUN))


def _make_root(root: Path) -> Path:
    """``root`` laid out like the repository root: symlinks to its files, ``.venv`` to this environment."""
    root.mkdir(parents=True)
    for entry in REPO.iterdir():
        if entry.name not in {".venv", "runs"} and not entry.name.startswith("."):
            (root / entry.name).symlink_to(entry)
    (root / ".venv").symlink_to(Path(sys.prefix))
    return root


def _shell(command: str, cwd: Path) -> tuple[int, str, float]:
    """Exit code, the end of the output, and the wall time of ``command`` run in ``cwd``."""
    env = {**os.environ, "MPLBACKEND": "Agg"}
    start = time.perf_counter()
    done = subprocess.run(shlex.split(command), cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    return done.returncode, f"{done.stdout[-2000:]}\n{done.stderr[-2000:]}", time.perf_counter() - start


def _snapshot(path: Path) -> dict[str, int]:
    return {str(p): p.stat().st_mtime_ns for p in path.rglob("*")} if path.exists() else {}


@pytest.fixture(scope="module")
def ran(tmp_path_factory) -> dict[str, tuple[int, str, float]]:
    """Every doc command run, two at a time, each in its own copy of the state after ``make run``."""
    if sys.prefix == sys.base_prefix or not (Path(sys.prefix) / "bin" / "collision-testbed").exists():
        pytest.skip("the doc commands need the tests to run in the installed .venv (make test)")
    from concurrent.futures import ThreadPoolExecutor

    base = _make_root(tmp_path_factory.mktemp("docs") / "after-make-run")
    first = ".venv/bin/collision-testbed run"  # what make run leaves in runs/, shortened
    code, output, _ = _shell(f"{first} {SHORTENED[first]}", base)
    assert code == 0, f"`{first}` failed:\n{output}"

    def one(item: tuple[int, str]) -> tuple[int, str, float]:
        k, command = item
        cwd = _make_root(base.parent / f"command-{k}")
        shutil.copytree(base / "runs", cwd / "runs", symlinks=True)
        return _shell(f"{command} {SHORTENED[command]}" if command in SHORTENED else command, cwd)

    before = _snapshot(REPO / "runs")
    with ThreadPoolExecutor(max_workers=2) as pool:
        results = dict(zip(RUN, pool.map(one, enumerate(RUN)), strict=True))
    assert _snapshot(REPO / "runs") == before, "a doc command wrote into the repository's runs/"
    return results


@pytest.mark.parametrize("command", RUN)
def test_doc_command_runs(command: str, ran: dict[str, tuple[int, str, float]]) -> None:
    code, output, took = ran[command]
    if command in NEEDS:
        tool, refused = NEEDS[command]
        if shutil.which(tool) is None or refused in output:
            pytest.skip(f"`{command}` needs {tool}, which this machine lacks or does not let it use")
    assert code == 0, f"`{command}` exited {code}:\n{output}"
    if command not in SHORTENED:
        assert took < AS_IS_LIMIT_S, f"`{command}` took {took:.0f} s: give it a shortened form in SHORTENED"


LINK = re.compile(r"\]\(([^)\s]+)\)")


def _anchors(path: Path) -> set[str]:
    """GitHub's anchors of a Markdown file's headings."""
    heads = re.findall(r"^#+ (.+)$", FENCE.sub("", path.read_text()), re.M)
    return {re.sub(r"[^\w\- ]", "", h.lower()).replace(" ", "-") for h in heads}


def test_links_between_the_docs_resolve() -> None:
    for path in DOCS:
        for target in LINK.findall(path.read_text()):
            if "://" in target:
                continue
            file, _, anchor = target.partition("#")
            dest = (path.parent / file).resolve() if file else path
            assert dest.exists(), f"{path.name}: link to missing {target}"
            if anchor:
                assert anchor in _anchors(dest), f"{path.name}: no heading for #{anchor} in {dest.name}"
