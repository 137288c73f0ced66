"""The data files the program reads at run time: the MJCF models and the built-in scenarios.

They live at the top of the repository (``models/``, ``experiments/scenarios/``) and are shipped inside
the wheel as the packages ``detector.resources.models`` and ``detector.resources.scenarios``
(``[tool.setuptools.package-dir]`` in ``pyproject.toml`` maps one onto the other; an editable install maps
them the same way). They are found through :mod:`importlib.resources`, never through a path relative to
the source tree, so every command finds them wherever the package is installed.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

__all__ = ["MODELS", "SCENARIOS", "model_path", "scenario_dir"]

MODELS = "detector.resources.models"
"""The package holding the MJCF files (``models/`` in the repository)."""

SCENARIOS = "detector.resources.scenarios"
"""The package holding the built-in scenario files (``experiments/scenarios/`` in the repository)."""


def _directory(package: str) -> Path:
    # pip installs wheels unpacked, so the resources are real files; MuJoCo needs a file name to open.
    return Path(str(files(package)))


def model_path(name: str = "arm3r") -> Path:
    """The path of the shipped MJCF model ``NAME.xml``."""
    return _directory(MODELS) / f"{name}.xml"


def scenario_dir() -> Path:
    """The directory of the built-in scenario files (``*.toml``)."""
    return _directory(SCENARIOS)
