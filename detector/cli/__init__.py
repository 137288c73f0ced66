"""The ``collision-testbed`` command."""

from detector.cli.commands import main

__all__ = ["main"]
