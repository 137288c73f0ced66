"""A detector written in plain Python, named in a scenario or a sweep like the built-in ones.

A scenario names it by import path::

    [detectors.mine]
    kind = "python"
    target = "my_package.my_module:MyDetector"

``MyDetector(model, dt_s)`` is called with the detector's own nominal :class:`AnalyticModel` (built from
the scenario's arm and ``model_error``) and its sample time [s]; what it returns needs ``update(q, qd, tau)
-> r`` (r estimates tau_ext, n numbers [N m]) and may have ``parameters`` and ``adapting``. A
:class:`Detector` subclass is used as it is; any other object is wrapped in :class:`PythonDetector`. It runs
sample by sample in Python, at its own speed, beside the compiled ones (the target must be importable in
every sweep worker: installed, or on ``PYTHONPATH``).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

from detector.detectors.detector import Detector, PythonDetector
from detector.exceptions import InvalidParameterError
from detector.model.dynamics import AnalyticModel

__all__ = ["PythonConfig", "load_python_detector"]


@dataclass(frozen=True)
class PythonConfig:
    """Which Python detector to build.

    Attributes:
        target: ``"package.module:Name"``, a class or factory called as ``Name(model, dt_s)``.
    """

    target: str = ""

    def __post_init__(self) -> None:
        module, _, name = self.target.partition(":")
        if not module or not name:
            raise InvalidParameterError(
                f"PythonConfig.target must be 'package.module:Name', got {self.target!r}",
                field="target",
                problem=f"must be 'package.module:Name', got {self.target!r}",
            )


def load_python_detector(config: PythonConfig, model: AnalyticModel, dt_s: float, name: str) -> Detector:
    """Import ``config.target``, build it on ``model`` and ``dt_s``, and make it a :class:`Detector`.

    Raises:
        InvalidParameterError: the module or name cannot be imported, or building it fails (naming the
            target and the error).
    """
    module_name, _, attr = config.target.partition(":")
    try:
        factory = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError) as exc:
        raise InvalidParameterError(f"detector {name!r}: cannot import {config.target!r}: {exc}") from None
    try:
        built = factory(model, dt_s)
    except Exception as exc:
        raise InvalidParameterError(
            f"detector {name!r}: {config.target}(model, dt_s) failed: {type(exc).__name__}: {exc}"
        ) from None
    if isinstance(built, Detector):
        return built
    return PythonDetector(built, dt_s, model=model, name=name)
