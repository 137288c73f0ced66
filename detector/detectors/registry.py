"""The detectors by the name users see: one entry per kind.

An entry names the detector's class, its config class and the config fields that command-line flags and
sweeps may set (a scenario file's ``[detectors.NAME]`` table may set every field of the config). What
numba's cache is keyed by follows from the entries (:func:`register` hands an outside detector's files to
:mod:`detector._numba_cache`), so adding a compiled detector is its module and one :func:`register` call:
in this package, one line in
:data:`KINDS` below; outside it, ``register(Kind(...))`` in the module that defines it (docs/detectors.md).
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass, fields, is_dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from detector.detectors.adaptive import AdaptiveConfig, AdaptiveResidual
from detector.detectors.compiled import CompiledDetector
from detector.detectors.detector import Detector
from detector.detectors.momentum import MomentumConfig, MomentumObserver
from detector.detectors.paper import PaperAdaptiveResidual, PaperConfig
from detector.detectors.python import PythonConfig, PythonDetector, load_python_detector
from detector.exceptions import InvalidParameterError
from detector.model.dynamics import AnalyticModel

__all__ = ["Kind", "BuildContext", "KINDS", "register", "build"]


class BuildContext(NamedTuple):
    """What an episode tells a detector it builds, besides its model, sample time and config.

    Attributes:
        name: the detector's name in outputs.
        thresholds: its fixed detection thresholds T (width,) [its unit] (the adaptive residual's gate
            is relative to them).
        announcements: ``(from, to)`` windows [s] in which the robot is told its load changes.
    """

    name: str
    thresholds: np.ndarray
    announcements: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True)
class Kind:
    """One kind of detector.

    Attributes:
        name: the name in scenario files and on the command line (``momentum``).
        detector: its class; ``detector.build(model, dt_s, config, context)`` makes one.
        config: its config class (a frozen dataclass).
        parameters: the config fields flags and sweeps may set (``k``, ``gamma`` ...).
        builder: what makes one, ``builder(model, dt_s, config, context)``; None: ``detector.build``.
    """

    name: str
    detector: type
    config: type
    parameters: tuple[str, ...] = ()
    builder: Callable[..., Detector] | None = None

    def __post_init__(self) -> None:
        if not is_dataclass(self.config):
            raise InvalidParameterError(f"detector kind {self.name!r}: its config must be a dataclass")
        known = {f.name for f in fields(self.config)}
        unknown = [p for p in self.parameters if p not in known]
        if unknown:
            raise InvalidParameterError(
                f"detector kind {self.name!r}: {self.config.__name__} has no field {unknown[0]!r}"
            )

    @property
    def compiled(self) -> bool:
        """Whether its step is compiled (and runs inside the step loop)."""
        return isinstance(self.detector, type) and issubclass(self.detector, CompiledDetector)


def _python_build(model: AnalyticModel, dt_s: float, config: PythonConfig, context: BuildContext) -> Detector:
    return load_python_detector(config, model, dt_s, context.name)


KINDS: dict[str, Kind] = {}
"""Every kind by name, in the order users see them."""


def register(kind: Kind) -> Kind:
    """Add a kind (or replace the one of that name); a compiled one from outside the package joins what
    numba's cache keys the compiled functions carrying its types by (:mod:`detector._numba_cache`)."""
    if not isinstance(kind, Kind):
        raise InvalidParameterError(f"register needs a Kind, got {type(kind).__name__}")
    KINDS[kind.name] = kind
    if kind.compiled:
        from detector import _numba_cache

        for path, module in _compiled_sources(kind.detector):
            _numba_cache.add_source(path, module)
    return kind


def _compiled_sources(detector: type) -> set[tuple[Path, str]]:
    """The files (and module names) of a compiled detector's class, records and step."""
    step = getattr(detector.step, "py_func", detector.step)
    found = set()
    for part in (detector, detector.Settings, detector.State, step):
        try:
            path = inspect.getsourcefile(part)
        except TypeError:  # defined where there is no file (an interactive session)
            path = None
        if path:
            found.add((Path(path).resolve(), part.__module__))
    return found


def build(kind: str, model: AnalyticModel, dt_s: float, config: object, context: BuildContext) -> Detector:
    """A detector of ``kind`` on ``model`` at sample time ``dt_s`` [s] with ``config``."""
    entry = KINDS[kind]
    make = entry.builder or entry.detector.build
    return make(model, dt_s, config, context)


register(Kind("momentum", MomentumObserver, MomentumConfig, ("k",)))
register(Kind("paper", PaperAdaptiveResidual, PaperConfig, ("k", "lambda1", "lambda2")))
register(Kind("adaptive", AdaptiveResidual, AdaptiveConfig, ("k", "gamma", "gate_ratio")))
register(Kind("python", PythonDetector, PythonConfig, builder=_python_build))
