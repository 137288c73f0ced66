"""numba's on-disk cache, invalidated when *any* of this package's compiled sources changes.

numba stamps a cached function with the hash of its own source file only, so ``loop.run_chunk``
would keep the old kernels of ``kernels.py`` compiled in after an edit there (or a ``git pull`` that
changes only that file). This locator, used for the files in :data:`SOURCES` alone, stamps each with the
hash of all of them. It is registered before any of them is compiled (``kernels`` imports this module
first). It relies on numba's ``CacheImpl._locator_classes``; where a numba release lacks it, the default
per-file caching applies.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from numba.core import caching, config

__all__ = ["SOURCES", "REGISTERED", "register"]

_HERE = Path(__file__).resolve().parent
SOURCES = tuple(
    _HERE / name
    for name in (
        "model/kernels.py",
        "control/ik.py",
        "control/excitation.py",
        "control/controller.py",
        "detectors/detector.py",
        "detectors/momentum.py",
        "detectors/paper.py",
        "detectors/adaptive.py",
        "episode/loop.py",
        "cli/bench.py",
    )
)


class _PackageCacheLocator(caching.InTreeCacheLocator):
    def get_cache_path(self) -> str:
        if config.CACHE_DIR:  # honour NUMBA_CACHE_DIR, as numba's own locator does
            return os.path.join(config.CACHE_DIR, "collision-testbed")
        return super().get_cache_path()

    def get_source_stamp(self) -> bytes:
        digest = hashlib.sha256()
        for path in SOURCES:
            digest.update(path.read_bytes())
        return digest.digest()

    @classmethod
    def from_function(cls, py_func, py_file):  # numba's signature
        if Path(py_file).resolve() not in SOURCES:
            return None
        return super().from_function(py_func, py_file)


def register() -> bool:
    """Put the locator first in numba's list (once); False where numba has no such list."""
    classes = getattr(getattr(caching, "CacheImpl", None), "_locator_classes", None)
    if not isinstance(classes, list):
        return False
    if _PackageCacheLocator not in classes:
        classes.insert(0, _PackageCacheLocator)
    return True


REGISTERED = register()
