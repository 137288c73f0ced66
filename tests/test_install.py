"""What a user installs: the lock agrees with the declared bounds, and the wheel works from anywhere:
built from the repository, installed into a fresh virtual environment and run from a directory outside
the repository, every subcommand finds its models and scenarios.

Nothing is downloaded: the wheel is built without build isolation (setuptools comes with the test extra)
and the fresh environment borrows this environment's already-installed dependencies through a ``.pth``
line, which puts them on ``sys.path`` without running their ``.pth`` files (so this environment's editable
install of the package is not picked up: the test checks that the package imported is the wheel's).
Its numba cache is a copy of what the suite has compiled so far (``seeded_numba_cache``): the wheel's
package has the same sources, so its runs load the step loop rather than compile it a second time (a
first compile from the wheel differs from the source tree's only in where numba keeps the result).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import tomllib
import venv
import zipfile
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

from detector.resources import scenario_dir

pytestmark = pytest.mark.slow  # builds and installs the wheel in a new environment

ROOT = Path(__file__).resolve().parent.parent
PACKAGE_FILES = ("pyproject.toml", "README.md", "LICENSE", "detector", "models", "experiments/scenarios")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    # Built from a copy: setuptools writes build/ and *.egg-info beside the sources it builds.
    src = tmp_path_factory.mktemp("src")
    for name in PACKAGE_FILES:
        origin = ROOT / name
        if origin.is_dir():
            shutil.copytree(origin, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
        else:
            shutil.copy2(origin, src / name)
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation", "-w", str(out), "."],
        cwd=src,
        check=True,
        capture_output=True,
    )
    (found,) = out.glob("collision_testbed-*.whl")
    return found


@pytest.fixture(scope="module")
def installed(wheel: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh virtual environment with only the wheel installed; returns its bin directory."""
    env_dir = tmp_path_factory.mktemp("venv")
    venv.EnvBuilder(with_pip=False).create(env_dir)
    python = env_dir / "bin" / "python"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "--python",
            str(python),
            "install",
            "--quiet",
            "--no-deps",
            "--no-index",
            str(wheel),
        ],
        check=True,
        capture_output=True,
    )
    site = Path(
        subprocess.run(
            [str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout.strip()
    )
    (site / "_borrowed_dependencies.pth").write_text("\n".join(_borrowed_site_lines()) + "\n")
    return env_dir / "bin"


def _borrowed_site_lines() -> list[str]:
    """``.pth`` lines that make this environment's dependencies importable, but not its editable install.

    Its site directory goes on the path; the ``.pth`` files in it would not run from there, so their lines
    are carried over (Pinocchio's cmeel layout adds its own directory that way), except the editable
    install's, which would bring in the source tree.
    """
    borrowed = Path(sysconfig.get_path("purelib"))
    lines = [str(borrowed)]
    for pth in sorted(borrowed.glob("*.pth")):
        if pth.name.startswith("__editable__"):
            continue
        for line in pth.read_text().splitlines():
            if line.startswith(("import ", "import\t")):
                lines.append(line)
            elif line.strip() and not line.startswith("#"):
                lines.append(str(borrowed / line.strip()))
    return lines


def _run(command: list[str], cwd: Path, cache: Path) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["NUMBA_CACHE_DIR"] = str(cache)
    return subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def test_wheel_holds_every_subpackage_the_data_and_the_licence(wheel: Path) -> None:
    names = set(zipfile.ZipFile(wheel).namelist())
    sources = {p.relative_to(ROOT).as_posix() for p in (ROOT / "detector").rglob("*.py")}
    assert sources - names == set(), "pyproject.toml's packages miss these modules"
    assert "detector/resources/models/arm3r.xml" in names
    shipped = {
        n.rsplit("/", 1)[1] for n in names if n.startswith("detector/resources/scenarios/") and n.endswith(".toml")
    }
    assert shipped == {p.name for p in scenario_dir().glob("*.toml")}
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    metadata = next(n for n in names if n.endswith(".dist-info/METADATA"))
    text = zipfile.ZipFile(wheel).read(metadata).decode()
    assert "# collision-testbed" in text, "the README is the long description"
    declared = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    shipped = [Requirement(line.split(":", 1)[1]) for line in text.splitlines() if line.startswith("Requires-Dist:")]
    shipped_plain = {canonicalize_name(r.name): r.specifier for r in shipped if r.marker is None}
    assert shipped_plain == {canonicalize_name(Requirement(d).name): Requirement(d).specifier for d in declared}


def test_installed_wheel_runs_every_subcommand_from_outside(
    installed: Path, tmp_path: Path, seeded_numba_cache: Path
) -> None:
    work = tmp_path / "elsewhere"
    work.mkdir()
    cache = seeded_numba_cache
    where = _run([str(installed / "python"), "-c", "import detector; print(detector.__file__)"], work, cache)
    assert where.returncode == 0, where.stderr
    assert Path(where.stdout.strip()).is_relative_to(installed.parent), "imported the source tree, not the wheel"

    cli = str(installed / "collision-testbed")
    helped = _run([cli, "--help"], work, cache)
    assert helped.returncode == 0, helped.stderr
    assert "run" in helped.stdout and "sweep" in helped.stdout

    listed = _run([cli, "scenarios"], work, cache)
    assert listed.returncode == 0, listed.stderr
    expected = {p.stem for p in scenario_dir().glob("*.toml")}
    assert {line.split()[0] for line in listed.stdout.splitlines() if line.strip()} >= expected

    ran = _run(
        [
            cli,
            "run",
            "payload",
            "--duration",
            "2",
            "--no-recording",
            "--no-figures",
            "--out",
            "out",
        ],
        work,
        cache,
    )
    assert ran.returncode == 0, ran.stderr
    assert (work / "out" / "summary.json").is_file()
    assert "compiling the step loop" not in ran.stderr, "the wheel's sources are stamped otherwise than the tree's"

    checked = _run([cli, "check", "--states", "5"], work, cache)
    assert checked.returncode == 0, checked.stderr
    assert "pinocchio" in checked.stdout.lower()


def _locked() -> dict[str, str]:
    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            name, version = line.split("==")
            pins[canonicalize_name(name)] = version.strip()
    return pins


def test_the_lock_pins_every_dependency_inside_its_declared_range() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    declared = [*project["dependencies"], *project["optional-dependencies"]["dev"]]
    pins = _locked()
    for text in declared:
        requirement = Requirement(text)
        name = canonicalize_name(requirement.name)
        assert name in pins, f"constraints.txt does not pin {name}"
        assert requirement.specifier.contains(pins[name]), f"the lock's {name}=={pins[name]} is outside {text!r}"
        if name in CAPPED:
            assert list(requirement.specifier.filter(["1000"])) == [], f"{text!r} has no upper bound"


# Below the next major version (the rerun-sdk's recording format changes with its minor versions, so its
# range is the tested minors). pyarrow (a new major every few months, Parquet reading stable), dask and
# the tools are not capped.
CAPPED = {"mujoco", "pin", "numpy", "numba", "rerun-sdk", "matplotlib"}
