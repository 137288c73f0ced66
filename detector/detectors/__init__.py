"""The detector family: one interface, one module per detector (as mink's ``tasks/``), one registry.

A compiled detector's module holds its config (a frozen dataclass), its settings and state (NamedTuples of
arrays) and its compiled per-sample step (:mod:`.compiled`), for any number of joints; :class:`Detector`
is the interface (``update`` one sample, ``run`` a block), :class:`PythonDetector` runs any object with
``update(q, qd, tau)`` beside the built-ins, and :mod:`.registry` names the kinds:

=========== ============================= =========================================================
name        class                         what
=========== ============================= =========================================================
momentum    :class:`MomentumObserver`     fixed-parameter generalized-momentum residual (eqs. 3.2-3.7)
paper       :class:`PaperAdaptiveResidual` the paper's residual and adaptation, as written (3.8, 3.9)
adaptive    :class:`AdaptiveResidual`     acceleration-free adaptive residual with a collision gate
python      :class:`PythonDetector`       a user's detector in plain Python (:mod:`.python`), by import path
=========== ============================= =========================================================
"""

from collections.abc import Iterator, Mapping

from detector.detectors.adaptive import AdaptiveConfig, AdaptiveResidual
from detector.detectors.compiled import CompiledDetector
from detector.detectors.detector import Detector, Divergence
from detector.detectors.momentum import MomentumConfig, MomentumObserver
from detector.detectors.paper import PaperAdaptiveResidual, PaperConfig
from detector.detectors.python import PythonConfig, PythonDetector, load_python_detector
from detector.detectors.registry import KINDS, BuildContext, Kind, register

__all__ = [
    "Detector",
    "CompiledDetector",
    "PythonDetector",
    "Divergence",
    "MomentumConfig",
    "MomentumObserver",
    "PaperConfig",
    "PaperAdaptiveResidual",
    "AdaptiveConfig",
    "AdaptiveResidual",
    "PythonConfig",
    "load_python_detector",
    "Kind",
    "KINDS",
    "BuildContext",
    "register",
    "DETECTOR_KINDS",
]


class _KindsView(Mapping):
    """A live view of :data:`KINDS`: each kind's (class, config class)."""

    def __getitem__(self, name: str) -> tuple[type, type]:
        kind = KINDS[name]
        return kind.detector, kind.config

    def __iter__(self) -> Iterator[str]:
        return iter(KINDS)

    def __len__(self) -> int:
        return len(KINDS)


DETECTOR_KINDS = _KindsView()
