"""Files that appear whole or not at all: write to a temporary name beside the target, then rename."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from detector.exceptions import TestbedError

__all__ = ["replaced", "temporary_path"]


def temporary_path(path: Path) -> Path:
    """``.NAME.tmp-PID`` beside ``path``: where this process writes what becomes ``path`` (a file here, a run
    directory in :mod:`detector.io.runner`); :mod:`detector.io._outdir` removes those of dead processes."""
    return path.with_name(f".{path.name}.tmp-{os.getpid()}")


@contextmanager
def replaced(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; it replaces ``path`` if the block succeeds, else it is removed.

    The rename is atomic on one file system, so a reader (or a resumed sweep) never sees a half-written file.
    A ``path`` that is a directory, or a rename that fails, is a :class:`TestbedError` naming it.
    """
    path = Path(path)
    if not path.name or path.is_dir():
        # Never a directory: os.replace would fail after the work, or (an empty one) remove it.
        raise TestbedError(f"cannot write {str(path)!r}: it is a directory, not a file")
    tmp = temporary_path(path)
    try:
        yield tmp
        try:
            os.replace(tmp, path)
        except OSError as exc:
            raise TestbedError(f"cannot write {str(path)!r}: {exc.strerror}") from exc
    finally:
        tmp.unlink(missing_ok=True)
