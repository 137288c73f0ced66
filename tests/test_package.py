"""The public surface: every exported name exists and imports."""

from __future__ import annotations

import importlib
import pkgutil

import pytest

import detector


def _modules() -> list[str]:
    found = [m.name for m in pkgutil.walk_packages(detector.__path__, prefix="detector.")]
    return ["detector"] + [name for name in found if not name.endswith(".__main__")]  # it runs the command


@pytest.mark.parametrize("module_name", _modules())
def test_all_names_exist(module_name: str) -> None:
    module = importlib.import_module(module_name)
    exported = getattr(module, "__all__", None)
    assert exported is not None, f"{module_name} has no __all__"
    missing = [name for name in exported if not hasattr(module, name)]
    assert missing == [], f"{module_name}.__all__ lists missing names {missing}"
    assert len(set(exported)) == len(exported), f"{module_name}.__all__ has duplicates"
