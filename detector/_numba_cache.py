"""numba's on-disk cache, invalidated when *any* of this package's sources changes.

numba stamps a cached function with the hash of its own source file only, so ``loop.run_chunk`` would keep
the old kernels of ``kernels.py`` (or an old detector's step, inlined into it) compiled in after an edit
there, or a ``git pull`` that changes only that file. This locator stamps every compiled function of the
package with the hash of all the package's Python files and of every compiled detector registered from
outside it (:func:`add_source`, which :func:`detector.detectors.registry.register` calls): the sources
are derived, not listed. It is registered before anything compiles (``kernels`` imports this module
first). It relies on numba's ``CacheImpl._locator_classes``; where a numba release lacks it, the default
per-file caching applies.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from numba.core import caching, config

__all__ = ["PACKAGE", "sources", "add_source", "REGISTERED", "register"]

PACKAGE = Path(__file__).resolve().parent
_EXTRA: set[Path] = set()


def sources() -> tuple[Path, ...]:
    """Every file the stamp covers: the package's ``*.py`` and the registered outside detectors."""
    return tuple(sorted({*PACKAGE.rglob("*.py"), *_EXTRA}))


def add_source(path: Path) -> None:
    """Cover ``path`` (a compiled detector's module outside the package) by the stamp from now on."""
    path = Path(path).resolve()
    if PACKAGE not in path.parents:
        _EXTRA.add(path)


class _PackageCacheLocator(caching.InTreeCacheLocator):
    _stamp: tuple[tuple, bytes] | None = None

    def get_cache_path(self) -> str:
        if config.CACHE_DIR:  # honour NUMBA_CACHE_DIR, as numba's own locator does
            return os.path.join(config.CACHE_DIR, "collision-testbed")
        return super().get_cache_path()

    def get_source_stamp(self) -> bytes:
        files = sources()
        key = tuple((path, path.stat().st_mtime_ns, path.stat().st_size) for path in files)
        cached = _PackageCacheLocator._stamp
        if cached is None or cached[0] != key:
            digest = hashlib.sha256()
            for path in files:
                digest.update(str(path.relative_to(PACKAGE) if PACKAGE in path.parents else path).encode())
                digest.update(path.read_bytes())
            _PackageCacheLocator._stamp = cached = (key, digest.digest())
        return cached[1]

    @classmethod
    def from_function(cls, py_func, py_file):  # numba's signature
        path = Path(py_file).resolve()
        if PACKAGE not in path.parents and path not in _EXTRA:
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
