"""numba's on-disk cache, invalidated when *any* of this package's sources changes, and keyed by the
sources of the detectors registered from outside it that a compiled function's types come from.

numba stamps a cached function with the hash of its own source file only, so ``loop.run_chunk`` would keep
the old kernels of ``kernels.py`` (or an old detector's step, inlined into it) compiled in after an edit
there, or a ``git pull`` that changes only that file. This locator stamps every compiled function of the
package with the hash of all the package's Python files (:func:`sources`: derived, not listed), so that a
wheel installed from the same sources loads what the source tree compiled.

A compiled detector registered from outside the package (:func:`add_source`, which
:func:`detector.detectors.registry.register` calls) is inlined into the package's step loop and block
runner, whose signatures then carry its ``Settings`` and ``State`` types. Such a signature's cache entry is
keyed, besides numba's own key, by the hash of every registered outside detector's source (its module's
name and text, not its path), so that editing one recompiles what inlines it, and the package-only entry
of the same function stays beside it in the same index: a run with a user's detector and one without do
not evict each other's compiled loop. The stamp itself never depends on outside files, so the order in
which modules are imported does not change it.

Both rely on numba internals: ``CacheImpl._locator_classes`` (where a release lacks it, the default
per-file caching applies) and ``Cache._index_key`` (where a release lacks it, outside detectors are not
part of the key: their edits then need the package's cache cleared).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from numba.core import caching, config, types

__all__ = ["PACKAGE", "sources", "add_source", "outside_key", "REGISTERED", "register"]

PACKAGE = Path(__file__).resolve().parent
_EXTRA: dict[Path, str] = {}  # an outside detector's file -> its module's name


def sources() -> tuple[Path, ...]:
    """Every file the stamp covers: the package's ``*.py`` but those of ``resources/``, which holds data
    and no compiled code (and, installed, ``__init__.py`` files that the source tree keeps elsewhere)."""
    data = PACKAGE / "resources"
    return tuple(sorted(p for p in PACKAGE.rglob("*.py") if data not in p.parents))


def add_source(path: Path, module: str) -> None:
    """Key the compiled functions whose types come from ``module`` (a compiled detector's module outside
    the package, defined in ``path``) by that file's text from now on."""
    path = Path(path).resolve()
    if PACKAGE not in path.parents:
        _EXTRA[path] = module


def _from_outside(ty: types.Type, seen: set[int]) -> bool:
    """Whether numba type ``ty`` is made of a record class of a module outside the package."""
    if id(ty) in seen:
        return False
    seen.add(id(ty))
    module = getattr(getattr(ty, "instance_class", None), "__module__", None)
    if isinstance(ty, types.BaseNamedTuple) and module and module.split(".")[0] != PACKAGE.name:
        return True
    parts = list(getattr(ty, "types", ()) if isinstance(ty, types.BaseTuple) else ())
    parts += [getattr(ty, name) for name in ("item_type", "dtype") if isinstance(getattr(ty, name, None), types.Type)]
    return any(_from_outside(part, seen) for part in parts)


def outside_key(sig: tuple) -> str:
    """The hash of every registered outside detector's module name and source if a type of ``sig`` comes
    from a module outside the package, else '' (the key of the package's own signatures is numba's)."""
    seen: set[int] = set()
    if not any(_from_outside(ty, seen) for ty in sig if isinstance(ty, types.Type)):
        return ""
    digest = hashlib.sha256()
    for path, module in sorted(_EXTRA.items(), key=lambda item: item[1]):
        digest.update(module.encode())
        digest.update(path.read_bytes() if path.is_file() else b"")
    return digest.hexdigest()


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
        if PACKAGE not in Path(py_file).resolve().parents:
            return None
        return super().from_function(py_func, py_file)


def _keyed(index_key):
    def key(self, sig, codegen):
        found = index_key(self, sig, codegen)
        if not isinstance(getattr(self._impl, "locator", None), _PackageCacheLocator):
            return found
        outside = outside_key(sig)
        return (*found, outside) if outside else found

    key.numba_key = index_key  # numba's own, which this one extends
    return key


def register() -> bool:
    """Put the locator first in numba's list and the outside detectors into the key (once); False where
    numba has no such list."""
    classes = getattr(getattr(caching, "CacheImpl", None), "_locator_classes", None)
    if not isinstance(classes, list):
        return False
    if _PackageCacheLocator not in classes:
        classes.insert(0, _PackageCacheLocator)
    index_key = getattr(caching.Cache, "_index_key", None)
    if callable(index_key) and not hasattr(index_key, "numba_key"):
        caching.Cache._index_key = _keyed(index_key)
    return True


REGISTERED = register()
