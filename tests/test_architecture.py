"""The package's shape, read from its source with :mod:`ast`: the layers' import order and function sizes.

Layers, lowest first: ``robot``, ``model``, ``sim``, ``control``, ``detectors``, ``evaluation``, ``episode``,
``io``, ``sweep``, ``cli``. A module may import its own layer and those below it, never one above; ``model``
and ``detectors`` never import ``mujoco`` (the detector sees what a real robot gives it). The shared
utilities at the top level (``_validate``, ``exceptions``, ``_numba_cache``, ``resources``) may be imported
by every layer and import none. Imports under ``if TYPE_CHECKING:`` count: an annotation is a dependency
of the reader too.
"""

from __future__ import annotations

import ast
from pathlib import Path
from typing import NamedTuple

import detector

PACKAGE = Path(detector.__file__).parent
LAYERS = ("robot", "model", "sim", "control", "detectors", "evaluation", "episode", "io", "sweep", "cli")
SHARED = ("_validate", "exceptions", "_numba_cache", "resources")
NO_MUJOCO = ("model", "detectors")

# Imports that run against the layer order, in files whose owners are rewriting them. This list must only
# shrink: remove an entry when its import goes, never add one. Each is (importing file, imported module).
KNOWN_LAYER_EXCEPTIONS = {
    # Only for the annotation of score()'s argument (under TYPE_CHECKING): evaluation sits below episode.
    ("evaluation/scoreboard.py", "detector.episode.run"),
}

MAX_LINES = 80
MAX_PARAMS = 8

# Functions over MAX_LINES lines or MAX_PARAMS parameters, in files whose owners are rewriting them, with
# the (lines, parameters) they had when the check was added. This list must only shrink: an entry may not
# grow, and is removed when its function fits; a new function never joins it.
KNOWN_LARGE_FUNCTIONS: dict[str, tuple[int, int]] = {}


def _sources() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def _relative(path: Path) -> str:
    return path.relative_to(PACKAGE).as_posix()


def _home(path: Path) -> str | None:
    """The layer or shared utility a file belongs to (None for the package's own ``__init__``)."""
    parts = path.relative_to(PACKAGE).parts
    if len(parts) == 1:
        stem = path.stem
        return None if stem in ("__init__", "__main__") else stem
    return parts[0]


def _imported(path: Path) -> list[str]:
    return _imports_in(path.read_text(encoding="utf-8"), ["detector", *path.relative_to(PACKAGE).parts[:-1]])


def _imports_in(source: str, package: list[str]) -> list[str]:
    """Every module a source imports, anywhere in it, as absolute dotted names (``from detector import x``
    as ``detector.x``); ``package``: the dotted parts of the package the source is in, for relative ones."""
    found: list[str] = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package[: len(package) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            if base == "detector":
                found += [f"detector.{alias.name}" for alias in node.names]
            else:
                found.append(base)
    return found


def _target(module: str) -> str | None:
    """The layer or shared utility a ``detector`` module is in; ``"detector"`` for the package itself or a
    name it re-exports; None outside the package."""
    parts = module.split(".")
    if parts[0] != "detector":
        return None
    if len(parts) > 1 and parts[1] in (*LAYERS, *SHARED):
        return parts[1]
    return "detector"


def _layer_violations() -> set[tuple[str, str]]:
    bad: set[tuple[str, str]] = set()
    for path in _sources():
        home = _home(path)
        if home is None:
            continue
        if home not in (*LAYERS, *SHARED):
            bad.add((_relative(path), "(a module in no layer: add it to LAYERS or SHARED)"))
            continue
        for module in _imported(path):
            if module.split(".")[0] == "mujoco" and home in NO_MUJOCO:
                bad.add((_relative(path), module))
            target = _target(module)
            if target is None or target in SHARED or target == home:
                continue
            if home in SHARED or target == "detector" or LAYERS.index(target) > LAYERS.index(home):
                bad.add((_relative(path), module))
    return bad


def test_layers_import_only_downwards() -> None:
    bad = _layer_violations()
    new = sorted(bad - KNOWN_LAYER_EXCEPTIONS)
    assert new == [], f"imports against the layer order {' < '.join(LAYERS)} (file, module): {new}"


def test_known_layer_exceptions_still_exist() -> None:
    gone = sorted(KNOWN_LAYER_EXCEPTIONS - _layer_violations())
    assert gone == [], f"fixed: remove these from KNOWN_LAYER_EXCEPTIONS: {gone}"


def test_the_import_reader() -> None:
    """The checker itself, on a source written here: nested, relative and TYPE_CHECKING imports are seen."""
    source = (
        "from typing import TYPE_CHECKING\n"
        "import mujoco\n"
        "from detector import _validate, ArmParams\n"
        "from ..episode import run\n"
        "from .kernels import jit\n"
        "if TYPE_CHECKING:\n"
        "    from detector.cli.commands import main\n"
        "def f():\n"
        "    import detector.sweep.run\n"
    )
    found = _imports_in(source, ["detector", "model"])
    assert found == [
        "typing",
        "mujoco",
        "detector._validate",
        "detector.ArmParams",
        "detector.episode",
        "detector.model.kernels",
        "detector.cli.commands",
        "detector.sweep.run",
    ]
    assert [_target(m) for m in found] == [None, None, "_validate", "detector", "episode", "model", "cli", "sweep"]
    assert _home(PACKAGE / "model" / "kernels.py") == "model"
    assert _home(PACKAGE / "_validate.py") == "_validate"
    assert _home(PACKAGE / "__init__.py") is None


class Size(NamedTuple):
    """One function's size: its qualified name, lines (``def`` to its last line) and parameters."""

    name: str
    lines: int
    params: int


def _sizes(source: str) -> list[Size]:
    """Every function and method of a source, nested ones too; parameters count ``*args``, ``**kwargs``
    and keyword-only ones, not ``self`` or ``cls``."""
    sizes: list[Size] = []

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                a = child.args
                names = [x.arg for x in (*a.posonlyargs, *a.args, *a.kwonlyargs)]
                names += [x.arg for x in (a.vararg, a.kwarg) if x is not None]
                params = len([x for x in names if x not in ("self", "cls")])
                qualname = prefix + child.name
                sizes.append(Size(qualname, child.end_lineno - child.lineno + 1, params))
                visit(child, qualname + ".")
            elif isinstance(child, ast.ClassDef):
                visit(child, prefix + child.name + ".")
            else:
                visit(child, prefix)

    visit(ast.parse(source), "")
    return sizes


def _large_functions() -> dict[str, tuple[int, int]]:
    return {
        f"{_relative(path)}::{s.name}": (s.lines, s.params)
        for path in _sources()
        for s in _sizes(path.read_text(encoding="utf-8"))
        if s.lines > MAX_LINES or s.params > MAX_PARAMS
    }


def test_functions_are_small() -> None:
    large = _large_functions()
    new = sorted(f"{name} {size}" for name, size in large.items() if name not in KNOWN_LARGE_FUNCTIONS)
    assert new == [], f"functions over {MAX_LINES} lines or {MAX_PARAMS} parameters (lines, params): {new}"
    grown = sorted(
        f"{name} {size} > {KNOWN_LARGE_FUNCTIONS[name]}"
        for name, size in large.items()
        if name in KNOWN_LARGE_FUNCTIONS and _grew(size, KNOWN_LARGE_FUNCTIONS[name])
    )
    assert grown == [], f"allowed large functions grew (lines, params): {grown}"


def _grew(size: tuple[int, int], allowed: tuple[int, int]) -> bool:
    """Over its allowance: more lines than both the limit and its recorded lines, or so for parameters."""
    return size[0] > max(MAX_LINES, allowed[0]) or size[1] > max(MAX_PARAMS, allowed[1])


def test_known_large_functions_still_exist() -> None:
    gone = sorted(set(KNOWN_LARGE_FUNCTIONS) - set(_large_functions()))
    assert gone == [], f"these fit now: remove them from KNOWN_LARGE_FUNCTIONS: {gone}"


def test_the_size_check_measures() -> None:
    """The checker itself, on a source written here: lines and parameters as the limits count them."""
    source = (
        "class A:\n"
        "    def f(self, a, /, b, *c, d, **e):\n"
        "        def g(cls, x):\n"
        "            return x\n"
        "        return g\n"
        "async def h():\n"
        "    pass\n"
    )
    assert _sizes(source) == [Size("A.f", 4, 5), Size("A.f.g", 2, 1), Size("h", 2, 0)]
