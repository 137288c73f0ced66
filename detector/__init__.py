"""Model-based collision detection with an adaptive momentum residual, on a MuJoCo 3R arm.

The library's layers, in the direction data flows: the arm description (:mod:`detector.arm`) and its
MJCF (:mod:`detector.mjcf`); the simulator side (:mod:`detector.simulator`); the analytic model the
controller and the detectors use (:mod:`detector.dynamics`, :mod:`detector.base_parameters`,
:mod:`detector.spatial`); and the independent references it is tested against (:mod:`detector.reference`).
"""

from detector._mujoco_log import no_log_file
from detector.arm import N_JOINTS, ArmParams, LinkInertia, link_inertias
from detector.base_parameters import STANDARD_NAMES, BaseParameters, find_base_parameters
from detector.dynamics import N_STANDARD, AnalyticModel
from detector.exceptions import (
    ConfigError,
    DivergenceError,
    InvalidParameterError,
    ModelFileError,
    SensorError,
    TestbedError,
    TrajectoryError,
)
from detector.mjcf import MODEL_PATH, to_mjcf
from detector.simulator import ee_force_to_xfrc, load_model

no_log_file()  # MuJoCo's MUJOCO_LOG.TXT would land in the user's working directory

__all__ = [
    "MODEL_PATH",
    "N_JOINTS",
    "N_STANDARD",
    "STANDARD_NAMES",
    "AnalyticModel",
    "ArmParams",
    "BaseParameters",
    "ConfigError",
    "DivergenceError",
    "InvalidParameterError",
    "LinkInertia",
    "ModelFileError",
    "SensorError",
    "TestbedError",
    "TrajectoryError",
    "ee_force_to_xfrc",
    "find_base_parameters",
    "link_inertias",
    "load_model",
    "to_mjcf",
]
