"""Output directories that only ever replace their own kind, one writer at a time, nothing left behind.

- A run or sweep directory carries a marker, ``.collision-testbed.json`` (program, kind ``run`` or
  ``sweep``, version, creation time, host and process); ``--out`` may name a path that does not exist, an
  empty directory or a directory with this program's marker of the same kind, and nothing else: a file, a
  folder of other files, the current directory (or one above it), the home directory or ``/`` are refused
  before any work, and left untouched.
- One writer at a time: an advisory lock (``flock``) on ``.NAME.lock`` beside the output ``NAME`` (beside
  it, not inside, because a run's directory is swapped whole). The lock file holds the writer's PID, so a
  second writer can say who holds it; the writer removes it when it ends (and the next writer into the
  same parent removes one left by a SIGKILLed writer).
- Temporary entries of processes that no longer exist (``.NAME.tmp-PID`` and ``.NAME.old-PID``, left by a
  process killed with SIGKILL) are removed by the next writer into the same parent: only directories of
  this program (with its marker, or empty) whose PID is dead, never anything else.
"""

from __future__ import annotations

import datetime
import errno
import fnmatch
import itertools
import json
import os
import re
import shutil
import socket
import time
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

from detector.exceptions import TestbedError
from detector.io._atomic import replaced

try:
    import fcntl
except ImportError:  # not POSIX (Windows): outputs are checked and swapped, but not locked
    fcntl = None  # type: ignore[assignment]

__all__ = [
    "MARKER",
    "OutputDirError",
    "check_output",
    "check_output_file",
    "claim",
    "output_lock",
    "read_marker",
    "remove_stale",
    "remove_stale_files",
    "write_marker",
]

MARKER = ".collision-testbed.json"
"""The file that makes a directory an output of this program."""

PROGRAM = "collision-testbed"

_TEMP = re.compile(r"^\.(?P<name>.+)\.(?P<what>tmp|old)-(?P<pid>[0-9]+)$")
_LOCK = re.compile(r"^\..+\.lock$")
_TEMP_FILE = re.compile(r"^\..+\.tmp-(?P<pid>[0-9]+)$")


class OutputDirError(TestbedError):
    """``--out`` names something this program must not replace, or another process is writing it."""


def _version() -> str:
    try:
        from importlib import metadata

        return metadata.version(PROGRAM)
    except Exception:  # not installed (a source checkout on sys.path)
        return "unknown"


def marker(kind: str) -> dict[str, Any]:
    """The marker document of an output directory of ``kind`` (``"run"`` or ``"sweep"``)."""
    return {
        "program": PROGRAM,
        "kind": kind,
        "version": _version(),
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "host": socket.gethostname(),
        "pid": os.getpid(),
    }


def write_marker(directory: Path, kind: str) -> None:
    with replaced(directory / MARKER) as tmp:
        tmp.write_text(json.dumps(marker(kind), indent=2) + "\n")


def read_marker(directory: Path) -> dict[str, Any] | None:
    """The marker of ``directory``, or None if it has none (or an unreadable one)."""
    try:
        data = json.loads((directory / MARKER).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("program") != PROGRAM:
        return None
    return data


def _normalized(out_dir: str | Path) -> Path:
    """The absolute path (``..`` resolved by name, the last component not followed), or an error."""
    text = str(out_dir)
    if not text.strip():
        raise OutputDirError("the output directory is an empty path: give a directory, e.g. --out runs/NAME")
    path = Path(os.path.abspath(text))
    if path.parent == path or not path.name:
        raise OutputDirError(f"output directory {text!r} is the root directory: choose another --out, e.g. runs/NAME")
    # The parent's symbolic links are fine (runs -> /scratch/runs); resolving them keeps the swap on one file system.
    path = path.parent.resolve() / path.name
    cwd = Path.cwd().resolve()
    if path == cwd or path in cwd.parents:
        what = "the current directory" if path == cwd else "a directory above the current one"
        raise OutputDirError(
            f"output directory {text!r} is {what}: it is left untouched; choose a new directory, e.g. --out runs/NAME"
        )
    try:
        home = Path.home().resolve()
    except (RuntimeError, KeyError, OSError):  # no HOME and no password entry
        home = None
    if home is not None and (path == home or path in home.parents):
        raise OutputDirError(
            f"output directory {text!r} is the home directory (or above it): it is left untouched; "
            "choose a new directory, e.g. --out runs/NAME"
        )
    return path


def check_output(out_dir: str | Path, kind: str, known: frozenset[str] | None = None) -> Path:
    """Refuse ``out_dir`` unless a ``kind`` output may go there; returns its absolute path.

    Allowed: a path that does not exist, an empty directory, or a directory with this program's marker of
    the same kind (and, if ``known`` is given, nothing in it that matches none of those patterns: a
    directory that is replaced whole must not hold a file someone put there since, at any depth). Everything else is an
    :class:`OutputDirError` saying why, and is left untouched.
    """
    path = _normalized(out_dir)
    text = str(out_dir)
    advice = "it is left untouched; choose another --out (a new or empty directory)"
    _refuse_nested(path, text, kind)
    if path.is_symlink():
        raise OutputDirError(f"output directory {text!r} is a symbolic link: {advice}")
    if not path.exists():
        return path
    if not path.is_dir():
        raise OutputDirError(f"output directory {text!r} is an existing file, not a directory: {advice}")
    try:
        entries = sorted(os.listdir(path))
    except OSError as exc:
        raise OutputDirError(f"cannot read the output directory {text!r}: {exc.strerror}") from exc
    if not entries:
        return path
    found = read_marker(path)
    if found is None:
        shown = ", ".join(entries[:3]) + (", ..." if len(entries) > 3 else "")
        why = f"its {MARKER} is not one this program wrote" if MARKER in entries else f"no {MARKER}"
        raise OutputDirError(
            f"output directory {text!r} holds other files ({shown}) and is not an output of {PROGRAM} ({why}): {advice}"
        )
    if found.get("kind") != kind:
        raise OutputDirError(
            f"output directory {text!r} holds a {found.get('kind')} of {PROGRAM}, not a {kind}: {advice}"
        )
    foreign = _foreign(path, known) if known is not None else []
    if foreign:
        shown = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
        raise OutputDirError(
            f"output directory {text!r} is a {kind} of {PROGRAM} but also holds files it did not write ({shown}), "
            f"which replacing it would delete: {advice}"
        )
    return path


def _refuse_nested(path: Path, text: str, kind: str) -> None:
    """An output inside another output of this program would be deleted when that one is replaced, and
    would stop it from being replaced; only a sweep's recorded point runs (``SWEEP/runs/point-N``) nest."""
    for parent in path.parents:
        if not (parent / MARKER).exists():
            continue
        found = read_marker(parent) or {}
        if kind == "run" and found.get("kind") == "sweep" and path.parent == parent / "runs":
            return
        raise OutputDirError(
            f"output directory {text!r} is inside the {found.get('kind', 'output')} directory {str(parent)!r} "
            f"of {PROGRAM}: choose a directory outside it"
        )


def check_output_file(out_file: str | Path, header: str, flag: str = "--out") -> Path:
    """Refuse ``out_file`` unless this program may write it: a new file, or one that it wrote before (its
    first line starts with ``header``), and not inside a run or sweep directory (which is replaced whole,
    so the file would be deleted by the next run). Returns the path; checked before any work."""
    path = Path(out_file)
    text = str(out_file)
    if not text.strip():
        raise OutputDirError(f"{flag} is an empty path: give a file name")
    if path.is_symlink() or (path.exists() and not path.is_file()):
        what = "a symbolic link" if path.is_symlink() else "a directory" if path.is_dir() else "not a regular file"
        raise OutputDirError(f"{flag} {text!r} is {what}: it is left untouched; choose a new file name")
    if path.exists():
        try:
            with open(path, encoding="utf-8", errors="replace") as f:
                first = f.readline(len(header) + 1)
        except OSError as exc:
            raise OutputDirError(f"cannot read {flag} {text!r}: {exc.strerror}") from exc
        if not first.startswith(header):
            raise OutputDirError(
                f"{flag} {text!r} is an existing file that {PROGRAM} did not write: it is left untouched; "
                "choose a new file name"
            )
    for parent in Path(os.path.abspath(text)).parents:
        found = read_marker(parent) if (parent / MARKER).exists() else None
        if found is not None:
            raise OutputDirError(
                f"{flag} {text!r} is inside the {found.get('kind', 'output')} directory {str(parent)!r}, which "
                f"the next {found.get('kind', 'run')} into it replaces whole: write it beside that directory"
            )
    return path


def _foreign(directory: Path, known: frozenset[str]) -> list[str]:
    """The paths below ``directory`` (relative, ``/``-separated) that match none of the ``known`` patterns
    (:func:`fnmatch.fnmatchcase`, e.g. ``figures/fig*.png``): what replacing it would delete that this
    program did not write. Symbolic links are not followed (replacing removes the link, not its target)."""
    out = []
    for root, dirs, files in os.walk(directory):
        base = Path(root).relative_to(directory)
        known_dirs = []
        for name in sorted(dirs) + sorted(files):
            relative = (base / name).as_posix()
            if not any(fnmatch.fnmatchcase(relative, pattern) for pattern in known):
                out.append(relative)
            elif name in dirs:
                known_dirs.append(name)
        dirs[:] = known_dirs  # a foreign directory is named once, not file by file
    return sorted(out)


def _pid_alive(pid: int) -> bool:
    """Whether process ``pid`` exists (``kill(pid, 0)``); on Windows, where that would end it, always yes."""
    if pid == os.getpid() or pid <= 0 or os.name == "nt":
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    except OverflowError:
        return False
    return True


# ---------------------------------------------------------------- one writer at a time
_held: dict[str, list[int]] = {}  # lock path -> [fd, depth]: a process may claim its own output again


def _lock_path(path: Path) -> Path:
    return path.parent / f".{path.name}.lock"


def _holder(fd: int) -> int | None:
    """The PID written in a lock file, or None."""
    try:
        text = os.pread(fd, 64, 0).decode(errors="replace").strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


def _lock(path: Path, lock: Path) -> int:
    """Open and lock ``lock``; the descriptor. A live holder is an error at once."""
    busy_since = None
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            pid = _holder(fd)
            os.close(fd)
            # A dead PID (or none yet) while the lock is held: a new holder about to write its own, or
            # remove_stale() looking at it; both take a moment. A live one: refused at once.
            busy_since = busy_since or time.monotonic()
            if (pid is not None and _pid_alive(pid)) or time.monotonic() - busy_since > 2.0:
                holder = f"PID {pid}" if pid is not None else "a process that has not written its PID"
                raise OutputDirError(
                    f"output directory {str(path)!r} is being written by another {PROGRAM} ({holder}, lock "
                    f"{lock.name}): wait for it to end, or choose another --out"
                ) from None
            time.sleep(0.02)
            continue
        # The file may have been removed by its last holder between our open and our lock: then retry.
        try:
            same = os.path.samestat(os.fstat(fd), os.stat(lock))
        except FileNotFoundError:
            same = False
        if same:
            return fd
        os.close(fd)


@contextmanager
def output_lock(out_dir: str | Path) -> Iterator[Path]:
    """Hold the lock of the output ``out_dir`` (absolute) for the block; a second writer is an error at once.

    The lock file ``.NAME.lock`` beside the output holds the holder's PID and is removed when the block
    ends (a SIGKILLed holder leaves it behind; the kernel has released its lock, so the next writer takes it).
    """
    path = Path(out_dir)
    lock = _lock_path(path)
    key = str(lock)
    if key in _held:
        _held[key][1] += 1
        try:
            yield path
        finally:
            _held[key][1] -= 1
        return
    if fcntl is None:
        yield path
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = _lock(path, lock)
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    except OSError as exc:
        if exc.errno in (errno.ENOLCK, errno.EOPNOTSUPP):
            raise OutputDirError(f"cannot lock the output directory {str(path)!r}: {exc.strerror}") from exc
        raise OutputDirError(f"cannot write the output directory {str(path)!r}: {exc.strerror}") from exc
    _held[key] = [fd, 1]
    try:
        yield path
    finally:
        del _held[key]
        with suppress(OSError):
            lock.unlink()
        os.close(fd)


@contextmanager
def claim(out_dir: str | Path, kind: str, known: frozenset[str] | None = None) -> Iterator[Path]:
    """Check ``out_dir`` (:func:`check_output`), lock it (:func:`output_lock`), check it again under the
    lock and remove what dead processes left beside it; yields its absolute path. Directories made for
    it are removed again if the block leaves no output."""
    path = check_output(out_dir, kind, known)
    # The directories the lock makes on the way (runs/ of a first run): gone again if nothing is written.
    created = list(itertools.takewhile(lambda p: not p.exists(), [path.parent, *path.parent.parents]))
    try:
        with output_lock(path):
            check_output(out_dir, kind, known)
            remove_stale(path.parent)
            yield path
    finally:
        if not path.exists():
            for directory in created:  # deepest first; one that holds anything stays, and so do those above
                try:
                    directory.rmdir()
                except OSError:
                    break


# ---------------------------------------------------------------- what killed processes leave behind
def _ours(entry: Path) -> bool:
    """A directory of this program made on this host (by its marker), or one that holds nothing but a
    half-written marker (a kill between making the directory and renaming its marker into place)."""
    half_written = f".{MARKER}.tmp-"
    try:
        if not entry.is_dir() or entry.is_symlink():
            return False
        if all(e.name.startswith(half_written) and e.is_file() for e in entry.iterdir()):
            return True
    except OSError:
        return False
    found = read_marker(entry)
    return found is not None and found.get("host", socket.gethostname()) == socket.gethostname()


def _remove_stale_lock(lock: Path) -> bool:
    """Remove a lock file nobody holds whose writer is dead (left by a SIGKILLed run or sweep)."""
    if fcntl is None or str(lock) in _held or lock.is_symlink():
        return False
    try:
        fd = os.open(lock, os.O_RDWR | os.O_CLOEXEC | getattr(os, "O_NOFOLLOW", 0))
    except OSError:
        return False
    try:
        pid = _holder(fd)
        if pid is None or _pid_alive(pid):
            return False
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        if not os.path.samestat(os.fstat(fd), os.stat(lock)):
            return False
        lock.unlink()
        return True
    except OSError:  # held (BlockingIOError), or gone meanwhile
        return False
    finally:
        os.close(fd)


def remove_stale(parent: Path) -> list[Path]:
    """Remove what dead processes left in ``parent``: ``.NAME.tmp-PID`` and ``.NAME.old-PID`` directories
    of this program, and lock files ``.NAME.lock`` nobody holds; a ``.NAME.old-PID`` whose ``NAME`` is
    missing (a kill between the two renames of a swap) is put back instead. Returns what it touched."""
    done = []
    try:
        entries = list(parent.iterdir())
    except OSError:
        return done
    for entry in entries:
        if _LOCK.match(entry.name):
            if _remove_stale_lock(entry):
                done.append(entry)
            continue
        m = _TEMP.match(entry.name)
        if m is None or _pid_alive(int(m["pid"])) or not _ours(entry):
            continue
        target = parent / m["name"]
        try:
            if m["what"] == "old" and not target.exists() and not target.is_symlink():
                os.replace(entry, target)  # killed between the two renames of a swap: the old output is back
            else:
                shutil.rmtree(entry)
        except OSError:
            continue
        done.append(entry)
    return done


def remove_stale_files(directory: Path) -> list[Path]:
    """Remove the half-written ``.NAME.tmp-PID`` files (of :func:`detector.io._atomic.replaced`) of dead
    processes in ``directory``, an output directory of this program."""
    done = []
    try:
        entries = list(directory.iterdir())
    except OSError:
        return done
    for entry in entries:
        m = _TEMP_FILE.match(entry.name)
        if m is None or _pid_alive(int(m["pid"])) or not entry.is_file() or entry.is_symlink():
            continue
        try:
            entry.unlink()
        except OSError:
            continue
        done.append(entry)
    return done
