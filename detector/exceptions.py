"""The package's exception hierarchy (one root, as mink's ``exceptions.py``).

Every error raised on purpose by the testbed derives from :class:`TestbedError`, so a caller can catch
the whole family at once, and each names the offending field or value in its message.
"""

from __future__ import annotations

__all__ = [
    "TestbedError",
    "InvalidParameterError",
    "ModelFileError",
    "ConfigError",
    "TrajectoryError",
    "SensorError",
    "DivergenceError",
]


class TestbedError(Exception):
    """Root of every error raised on purpose by this package."""

    __test__ = False  # not a pytest test class despite its name


class InvalidParameterError(TestbedError, ValueError):
    """A parameter is non-physical or out of range (negative gain, NaN mass, empty range ...)."""


class ModelFileError(TestbedError):
    """A model file (MJCF) cannot be read or does not describe the expected arm."""


class ConfigError(TestbedError):
    """A scenario or sweep configuration file is malformed, has an unknown key or a bad value."""


class TrajectoryError(TestbedError):
    """A desired path point is unreachable or singular for the arm."""


class SensorError(TestbedError):
    """A sensor reading is not finite (NaN or inf)."""


class DivergenceError(TestbedError, ArithmeticError):
    """A numerical quantity (adapted parameters, residual) became non-finite or exploded."""
