"""Model-based collision detection with an adaptive momentum residual, on a MuJoCo serial arm.

The subpackages, in the direction data flows:

- :mod:`detector.robot`: the arm descriptions, the robot files they are read from (:func:`load_robot`: a
  name or the path of an MJCF or URDF file) and the MJCF generated from them;
- :mod:`detector.sim`: MuJoCo, the sensors, the pushes and the changes nobody announces;
- :mod:`detector.model`: the analytic model (kinematics, M, C, G, regressors, base parameters), compiled;
- :mod:`detector.control`: the desired motion and the computed-torque controller;
- :mod:`detector.detectors`: the collision detectors, one module each;
- :mod:`detector.episode`: one episode, the step loop that composes the stages;
- :mod:`detector.evaluation`: events, metrics, thresholds and the MuJoCo and Pinocchio checks;
- :mod:`detector.io`, :mod:`detector.sweep`, :mod:`detector.cli`: scenarios and results, sweeps, the command.
"""

from detector.exceptions import (
    ConfigError,
    DetectorError,
    DivergenceError,
    InvalidParameterError,
    ModelFileError,
    SensorError,
    TestbedError,
    TrajectoryError,
)
from detector.model.base_parameters import STANDARD_NAMES, BaseParameters, find_base_parameters
from detector.model.dynamics import AnalyticModel, standard_size
from detector.robot.arm import N_JOINTS, ArmParams, link_inertias, random_chain
from detector.robot.description import ContactPoint, Joint, LinkInertia, SerialArm
from detector.robot.mjcf import MODEL_PATH, to_mjcf
from detector.robot.registry import load_robot
from detector.sim._mujoco_log import no_log_file
from detector.sim.simulator import load_model

no_log_file()  # MuJoCo's MUJOCO_LOG.TXT would land in the user's working directory

__all__ = [
    "MODEL_PATH",
    "N_JOINTS",
    "STANDARD_NAMES",
    "AnalyticModel",
    "ArmParams",
    "BaseParameters",
    "ContactPoint",
    "Joint",
    "ConfigError",
    "DetectorError",
    "DivergenceError",
    "InvalidParameterError",
    "LinkInertia",
    "ModelFileError",
    "SensorError",
    "SerialArm",
    "TestbedError",
    "TrajectoryError",
    "find_base_parameters",
    "link_inertias",
    "load_model",
    "load_robot",
    "random_chain",
    "standard_size",
    "to_mjcf",
]
