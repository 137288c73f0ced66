"""A detector written in plain Python, named in a scenario or a sweep like the built-in ones.

A scenario names it by import path; the table's other keys reach its factory as keyword arguments::

    [detectors.mine]
    kind = "python"
    target = "my_module:MyDetector"
    gain = 30.0                     # -> MyDetector(model, dt_s, gain=30.0)

``MyDetector(model, dt_s, **options)`` is called with the detector's own nominal :class:`AnalyticModel`
(built from the scenario's arm and ``model_error``) and its sample time [s]; what it returns needs
``update(q, qd, tau) -> r`` (r estimates tau_ext [N m]: n numbers, or one for a scalar residual, declared by
``width = 1``) and may have ``parameters`` and ``adapting``. A :class:`Detector` subclass is used as it is;
any other object is wrapped in :class:`PythonDetector`, which holds it to the residual it promised. It runs
sample by sample in Python, at its own speed, beside the compiled ones.

Naming such a detector runs its code, as running a Python script does. Its module is looked up in the
directories of :attr:`PythonConfig.search_path` (the scenario file's), then in the working directory, then
on the Python path (installed packages, ``PYTHONPATH``). A sweep's workers get the config, search path
included, and import it themselves.
"""

from __future__ import annotations

import importlib
import inspect
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from detector._validate import show
from detector.detectors.detector import Detector
from detector.exceptions import DetectorError, DivergenceError, InvalidParameterError
from detector.model.dynamics import AnalyticModel

__all__ = ["PythonConfig", "PythonDetector", "load_python_detector"]


@dataclass(frozen=True)
class PythonConfig:
    """Which Python detector to build, and how.

    Attributes:
        target: ``"package.module:Name"``, a class or factory called as ``Name(model, dt_s, **options)``.
        search_path: directories (absolute) its module is looked up in before the working directory and the
            Python path: the scenario file's directory, set by the scenario reader.
        options: keyword arguments of the factory, as ``(key, value)`` pairs (lists as tuples, so that the
            config stays hashable and pickles into sweep workers).
    """

    target: str = ""
    search_path: tuple[str, ...] = ()
    options: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        module, _, name = self.target.partition(":")
        if not module or not name:
            raise InvalidParameterError(
                f"PythonConfig.target must be 'package.module:Name', got {self.target!r}",
                field="target",
                problem=f"must be 'package.module:Name', got {self.target!r}",
            )
        object.__setattr__(self, "search_path", tuple(str(Path(p).absolute()) for p in self.search_path))
        options = dict(self.options)
        if len(options) != len(self.options) or not all(isinstance(k, str) and k.isidentifier() for k in options):
            raise InvalidParameterError(
                f"PythonConfig.options must be (keyword, value) pairs of distinct names, got {self.options!r}"
            )
        object.__setattr__(self, "options", tuple((k, _frozen(v)) for k, v in options.items()))


def _frozen(value: Any) -> Any:
    """A list as a tuple, all the way down: what a frozen, hashable config can hold."""
    return tuple(_frozen(v) for v in value) if isinstance(value, list | tuple) else value


def _import(module_name: str, search_path: tuple[str, ...], label: str) -> Any:
    """The module, looked up in ``search_path``, the working directory, then ``sys.path``.

    The directories are on ``sys.path`` only while it is imported (a module that imports its siblings at
    import time finds them; one that imports them later, inside a function, needs them installed).
    """
    where = [*search_path, os.getcwd()]
    added = [d for d in dict.fromkeys(where) if d not in sys.path]
    sys.path[0:0] = added
    importlib.invalidate_caches()  # a module written since the last import (a test's, a user's new file)
    try:
        return importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name is None or not (module_name == exc.name or module_name.startswith(exc.name + ".")):
            raise DetectorError(f"{label}: importing {module_name!r} failed: {exc}") from None
        places = ", ".join(dict.fromkeys([*search_path, f"{os.getcwd()} (the working directory)"]))
        raise DetectorError(
            f"{label}: no module {module_name!r} in {places}, nor on the Python path (installed packages, "
            "PYTHONPATH): put it beside the scenario file, or install it, or add its directory to PYTHONPATH"
        ) from None
    except Exception as exc:  # its own code failed at import: a SyntaxError, a missing dependency ...
        raise DetectorError(f"{label}: importing {module_name!r} failed: {type(exc).__name__}: {exc}") from None
    finally:
        for d in added:
            if d in sys.path:
                sys.path.remove(d)


def load_python_detector(config: PythonConfig, model: AnalyticModel, dt_s: float, name: str) -> Detector:
    """Import ``config.target``, build it on ``model``, ``dt_s`` and ``config.options``, and make it a
    :class:`Detector` (wrapped in :class:`PythonDetector` unless it is one).

    Raises:
        DetectorError: the module or name cannot be imported (saying where it was looked for), the factory
            does not take a key of the options (naming it), or building it fails (naming the error).
    """
    label = f"detector {name!r} ({config.target})"
    module_name, _, attr = config.target.partition(":")
    module = _import(module_name, config.search_path, label)
    factory = getattr(module, attr, None)
    if factory is None or not callable(factory):
        where = getattr(module, "__file__", None) or module_name
        raise DetectorError(f"{label}: module {module_name!r} ({where}) has no class or function {attr!r}")
    options = dict(config.options)
    try:
        inspect.signature(factory).bind(model, dt_s, **options)
    except TypeError as exc:
        keys = ", ".join(options) or "none"
        raise DetectorError(
            f"{label}: cannot be called as {attr}(model, dt_s, **options) with the options {keys}: {exc}"
        ) from None
    except ValueError:  # no signature to read (a builtin): the call itself says what is wrong
        pass
    try:
        built = factory(model, dt_s, **options)
    except Exception as exc:
        raise DetectorError(f"{label}: {attr}(model, dt_s) failed: {type(exc).__name__}: {exc}") from None
    if isinstance(built, Detector):
        return built
    return PythonDetector(built, dt_s, model=model, name=name, target=config.target)


class PythonDetector(Detector):
    """Any object with ``update(q, qd, tau) -> r`` as a :class:`Detector`, run sample by sample in Python,
    and held to the residual it promises.

    Its ``parameters`` and ``adapting`` are read from the object when it has them (None and False
    otherwise). A :class:`DivergenceError` it raises stops it like a built-in detector. Anything else it
    does wrong ends the run with one :class:`DetectorError` naming the detector, the sample and its time: an
    exception from its ``update``, a result that is not numbers, of another size than ``width``, or not
    finite. Nothing it computed is then a result.

    Args:
        detector: the object; its ``update`` gets 1-D arrays of n entries and returns ``width`` numbers
            [N m]; ``width`` is its attribute of that name, 1 (a scalar residual, e.g. an energy-based one)
            or n (the default).
        dt_s: its sample time [s].
        model: its nominal model, if it has one (used by the evaluation to isolate and identify a contact).
        name: the label in outputs (default the object's ``name`` attribute, else its class name).
        target: its import path, named in errors (default its class name).
    """

    def __init__(
        self,
        detector: Any,
        dt_s: float,
        model: AnalyticModel | None = None,
        name: str | None = None,
        target: str | None = None,
    ) -> None:
        if not callable(getattr(detector, "update", None)):
            raise InvalidParameterError(
                f"PythonDetector needs an object with update(q, qd, tau), got {type(detector).__name__}"
            )
        super().__init__(model, dt_s)
        self.detector = detector
        self.name = name or str(getattr(detector, "name", type(detector).__name__))
        self.label = f"detector {self.name!r} ({target or type(detector).__name__})"
        self._width = self._declared_width(getattr(detector, "width", None))

    def _declared_width(self, width: object) -> int | None:
        """The object's ``width``: 1 or the model's n; None (not declared, or no model): n of the samples."""
        n = self.model.n if self.model is not None else None
        if width is None:
            return n
        allowed = (1,) if n is None else (1, n)
        if isinstance(width, bool) or not isinstance(width, int | np.integer) or width not in allowed:
            joints = "" if n is None else f" or {n} (one per joint)"
            raise DetectorError(f"{self.label}: width must be 1 (a scalar residual){joints}, got {width!r}")
        return int(width)

    @property
    def width(self) -> int | None:
        """The residual's size: 1 (a scalar residual) or n (one per joint); None until known (no model
        and no declared width: the n of the first sample)."""
        return self._width

    def update(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Take one sample and return the object's residual, ``width`` numbers [N m].

        Raises:
            DivergenceError: the object raised it (then and at every later call).
            DetectorError: the object raised anything else or returned no finite residual of ``width``.
        """
        if self._divergence is not None:
            raise DivergenceError(self._divergence.message)
        at = f"at sample {self.samples} (t = {self.time_s:.3f} s)"
        try:
            r = self.detector.update(q, qd, tau)
        except DivergenceError:
            raise
        except Exception as exc:
            raise DetectorError(f"{self.label} raised {type(exc).__name__} {at}: {exc}") from None
        width = self._width if self._width is not None else np.shape(q)[-1]
        residual = self._residual(r, width, at)
        self._advance()
        return residual

    def _residual(self, r: object, width: int, at: str) -> np.ndarray:
        """``r`` as ``width`` finite floats, or the :class:`DetectorError` that says what it is instead."""
        if r is None or isinstance(r, str | bytes | dict):
            raise DetectorError(f"{self.label} returned {show(r)} {at}, not a residual ({width} numbers)")
        try:
            residual = np.asarray(r, dtype=float)
        except (TypeError, ValueError):
            raise DetectorError(f"{self.label} returned {show(r)} {at}, not numbers") from None
        if width == 1 and residual.shape in ((), (1,)):
            residual = residual.reshape(1)
        if residual.shape != (width,):
            raise DetectorError(
                f"{self.label} returned a residual of shape {residual.shape} {at}, expected ({width},): "
                f"{show(residual)}"
            )
        if not np.all(np.isfinite(residual)):
            raise DetectorError(f"{self.label} returned a non-finite residual {at}: {show(residual)}")
        return residual

    @property
    def parameters(self) -> np.ndarray | None:
        x = getattr(self.detector, "parameters", None)
        return None if x is None else np.asarray(x, dtype=float)

    @property
    def adapting(self) -> bool:
        return bool(getattr(self.detector, "adapting", False))
