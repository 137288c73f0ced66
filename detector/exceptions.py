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
    "PhysicsError",
    "TrackingError",
    "DetectorError",
]


class TestbedError(Exception):
    """Root of every error raised on purpose by this package."""

    __test__ = False  # not a pytest test class despite its name


class InvalidParameterError(TestbedError, ValueError):
    """A parameter is non-physical or out of range (negative gain, NaN mass, empty range ...).

    Attributes:
        field: the offending field as the raising class names it (``duration_s``, ``force_world[0]``),
            when known; lets a caller name the key or flag the user wrote instead.
        problem: the message without its ``Owner.field`` prefix (``must be > 0, got -5.0``), when known.
    """

    def __init__(self, message: str, *, field: str | None = None, problem: str | None = None) -> None:
        super().__init__(message)
        self.field = field
        self.problem = problem if problem is not None else message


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


class PhysicsError(TestbedError, ArithmeticError):
    """The simulation itself broke: MuJoCo raised a warning (BADQACC, BADQPOS, BADQVEL, BADCTRL ...) and
    reset or patched its state, or the state became non-finite. What follows such a step is no result."""


class TrackingError(PhysicsError):
    """The arm did not do what the scenario asked, so what it measured is no result: its contact-free
    tracking error passed its bound, a joint's command sat on its effort limit for too long, or its own
    geometry touched (a contact the ground truth does not hold)."""


class DetectorError(TestbedError):
    """A user's detector misbehaved: it could not be imported or built, raised in its update, or returned
    something that is no residual (not numbers, another size than it declared, NaN or inf). The message
    names the detector and, during a run, the sample and its time; what it computed is no result."""
