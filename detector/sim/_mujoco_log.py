"""MuJoCo's log file (``MUJOCO_LOG.TXT``) must not land in the user's working directory.

MuJoCo's default log handler prints each warning on stderr and also appends it to ``MUJOCO_LOG.TXT`` in
the current directory. :func:`no_log_file` turns the file off (MuJoCo >= 3.10: ``MjLogConfig``); the
warning still reaches stderr, and a warning handler installed elsewhere (``set_mju_user_warning``) still
takes precedence. On an older MuJoCo, where the file cannot be turned off, a warning handler that prints
on stderr is installed instead, unless one is already there.
"""

from __future__ import annotations

import sys

import mujoco

__all__ = ["no_log_file"]


def _to_stderr(message: str) -> None:
    print(f"MuJoCo warning: {message}", file=sys.stderr)


def no_log_file() -> None:
    """Stop MuJoCo from writing ``MUJOCO_LOG.TXT`` in the working directory (for this process)."""
    config_type = getattr(mujoco, "MjLogConfig", None)
    if config_type is not None:
        config = config_type.get()
        if config.logto_file:
            config.logto_file = False
            config.set()
    elif mujoco.get_mju_user_warning() is None:
        mujoco.set_mju_user_warning(_to_stderr)
