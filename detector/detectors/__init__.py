"""The detector family: one abstract interface, one module per detector (as mink's ``tasks/``).

Each module holds its config (a frozen dataclass), its state (a NamedTuple of arrays) and its compiled
block loop, for any number of joints; :class:`Detector` is the interface (``update`` one sample, ``run`` a
block), and :class:`PythonDetector` runs any object with ``update(q, qd, tau)`` beside the built-ins.

=========== ============================= =========================================================
name        class                         what
=========== ============================= =========================================================
momentum    :class:`MomentumObserver`     fixed-parameter generalized-momentum residual (eqs. 3.2-3.7)
paper       :class:`PaperAdaptiveResidual` the paper's residual and adaptation, as written (3.8, 3.9)
adaptive    :class:`AdaptiveResidual`     acceleration-free adaptive residual with a collision gate
python      :class:`PythonDetector`       a user's detector in plain Python (:mod:`.python`), by import path
=========== ============================= =========================================================
"""

from detector.detectors.adaptive import AdaptiveConfig, AdaptiveResidual
from detector.detectors.detector import CompiledDetector, Detector, Divergence, PythonDetector
from detector.detectors.momentum import MomentumConfig, MomentumObserver
from detector.detectors.paper import PaperAdaptiveResidual, PaperConfig
from detector.detectors.python import PythonConfig, load_python_detector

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
    "DETECTOR_KINDS",
]

DETECTOR_KINDS = {
    "momentum": (MomentumObserver, MomentumConfig),
    "paper": (PaperAdaptiveResidual, PaperConfig),
    "adaptive": (AdaptiveResidual, AdaptiveConfig),
    "python": (PythonDetector, PythonConfig),
}
"""The detectors by the name users see, with their config classes."""
