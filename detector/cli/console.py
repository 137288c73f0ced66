"""What the commands print besides their results: progress bars, the compile notice, paths and the
command as the user typed it."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

__all__ = ["Progress", "SweepProgress", "compile_notice", "program", "shown"]


class Progress:
    """A one-line progress bar on a terminal; silent when stderr is not a terminal."""

    def __init__(self, label: str, enabled: bool | None = None) -> None:
        self.label = label
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self.start = time.perf_counter()
        self._last = -1.0

    def __call__(self, fraction: float) -> None:
        if not self.enabled or (fraction < 1.0 and fraction - self._last < 0.01):
            return
        self._last = fraction
        width = 30
        filled = round(width * fraction)
        elapsed = time.perf_counter() - self.start
        eta = elapsed / fraction * (1 - fraction) if fraction > 0 else float("nan")
        sys.stderr.write(
            f"\r{self.label} [{'#' * filled}{'.' * (width - filled)}] {fraction:4.0%} "
            f"{elapsed:5.1f} s, {eta:4.1f} s left "
        )
        if fraction >= 1.0:
            sys.stderr.write("\n")
        sys.stderr.flush()


class SweepProgress:
    """Episodes done, rate and time left, on a terminal; silent otherwise."""

    def __init__(self, enabled: bool | None = None) -> None:
        self.enabled = sys.stderr.isatty() if enabled is None else enabled

    def __call__(self, done: int, total: int, elapsed: float) -> None:
        if not self.enabled or total == 0:
            return
        rate = done / elapsed if elapsed > 0 else 0.0
        left = (total - done) / rate if rate > 0 else float("nan")
        width = 30
        filled = round(width * done / total)
        sys.stderr.write(
            f"\rsweep [{'#' * filled}{'.' * (width - filled)}] {done}/{total} episodes, {rate * 60:.0f}/min, "
            f"{left:.0f} s left "
        )
        if done == total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def compile_notice() -> None:
    from detector.episode import loop

    if not loop.is_compiled():
        print(
            "compiling the step loop (first run after installation, a few minutes; later runs start at once)...",
            file=sys.stderr,
        )


def program() -> str:
    """The command as the user typed it (``.venv/bin/collision-testbed``), so a printed command runs as is."""
    typed = sys.argv[0] if sys.argv else ""
    return typed if Path(typed).name == "collision-testbed" else "collision-testbed"


def shown(path: str) -> str:
    """``path`` relative to the working directory where it lies below it, as a user would write it."""
    try:
        rel = os.path.relpath(path)
    except ValueError:  # another drive
        return path
    return path if rel.startswith("..") else rel
