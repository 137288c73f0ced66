"""The command's process plumbing: exit codes, SIGTERM and SIGHUP handled like Ctrl-C, a closed or full
standard output, and every error of the package as one line."""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Callable
from typing import Any

from detector.exceptions import PhysicsError, TestbedError

__all__ = ["EXIT_BAD_INPUT", "EXIT_BROKEN_PHYSICS", "run_command"]

EXIT_BAD_INPUT = 2
"""Exit code of a refused input: a bad flag, file, key or value, or a file that cannot be read or written."""
EXIT_BROKEN_PHYSICS = 3
"""Exit code of an episode whose physics broke (a MuJoCo warning or a non-finite state): no result."""


class _Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised like Ctrl-C so that the same cleanup runs."""


_TERMINATING = tuple(getattr(signal, name) for name in ("SIGTERM", "SIGHUP") if hasattr(signal, name))


def _terminate(signum: int, frame: object) -> None:
    # Once: a second signal during the cleanup would cut it short (SIGKILL still ends the process).
    for sig in _TERMINATING:
        signal.signal(sig, signal.SIG_IGN)
    raise _Terminated(signum)


def handle_termination() -> dict[int, object]:
    """Handle SIGTERM (what ``timeout`` and job schedulers send) and SIGHUP like Ctrl-C; the previous handlers."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    previous = {}
    for sig in _TERMINATING:
        if signal.getsignal(sig) is not signal.SIG_IGN:  # nohup's ignored SIGHUP stays ignored
            previous[sig] = signal.signal(sig, _terminate)
    return previous


class _StdoutError(OSError):
    """Writing to standard output failed (a closed pipe, a full disk): told in one line, not a traceback."""


class _Stdout:
    """Standard output whose write errors are :class:`_StdoutError`, so they are told apart from the
    errors of the files a command writes."""

    def __init__(self, stream) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        try:
            return self._stream.write(text)
        except OSError as exc:
            raise _StdoutError(exc.errno, exc.strerror) from exc

    def flush(self) -> None:
        try:
            self._stream.flush()
        except OSError as exc:
            raise _StdoutError(exc.errno, exc.strerror) from exc

    def __getattr__(self, name: str):
        return getattr(self._stream, name)


def run_command(command: Callable[[Any], int], args: Any) -> int:
    """Run ``command(args)`` and return its exit code: 0 done, 1 a sweep whose every point failed, 2 bad
    input (any :class:`TestbedError`, a user's detector that misbehaved included), 3 broken physics, 130
    interrupted, 143 terminated (SIGTERM), 129 hung up (SIGHUP); each error is one line on stderr."""
    previous = handle_termination()
    stdout, sys.stdout = sys.stdout, _Stdout(sys.stdout)
    try:
        code = int(command(args))
        sys.stdout.flush()  # here, so that a closed or full stdout is told below, not at exit
        return code
    except _StdoutError as exc:
        with contextlib.suppress(OSError):  # nothing more goes to it, not even at exit
            os.dup2(os.open(os.devnull, os.O_WRONLY), stdout.fileno())
        if isinstance(exc.__cause__, BrokenPipeError):  # `... | head`: stop quietly, as a shell tool does
            return 128 + signal.SIGPIPE
        print(f"collision-testbed: error: cannot write to standard output: {exc.strerror}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except PhysicsError as exc:
        print(f"collision-testbed: error: {exc}", file=sys.stderr)
        return EXIT_BROKEN_PHYSICS
    except TestbedError as exc:
        print(f"collision-testbed: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except _Terminated as exc:
        signum = int(exc.args[0])
        print(f"collision-testbed: terminated ({signal.Signals(signum).name})", file=sys.stderr)
        return 128 + signum
    except KeyboardInterrupt:
        print("collision-testbed: interrupted", file=sys.stderr)
        return 130
    finally:
        sys.stdout = stdout
        for sig, handler in previous.items():
            if handler is not None:
                signal.signal(sig, handler)  # type: ignore[arg-type]
