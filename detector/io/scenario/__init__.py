"""Scenarios: an episode and its detectors, from TOML files (read with the standard ``tomllib``).

One module per job: :mod:`.toml_file` reads a file, :mod:`.reader` gives typed access to a table and
refuses unknown keys, one module per section reads it (:mod:`.robot` ``robot`` and ``[arm]``,
:mod:`.model_error`, :mod:`.thresholds`, :mod:`.motion` ``[controller]`` and ``[path]``, :mod:`.pushes`,
:mod:`.changes`, :mod:`.episode` the episode's own keys, ``[tracking]`` and ``[sensors]``,
:mod:`.detectors`), :mod:`.parse` puts them together, :mod:`.builtin` holds the built-in scenarios and
:mod:`.spec` the :class:`Scenario` record.

Every key is optional; what a file leaves out is the paper's (an empty file is ``paper-collision``). The
built-in scenarios are the ``*.toml`` files of ``experiments/scenarios/``. The schema::

    name = "my-run"                 # defaults to the file name
    robot = "arm3r"                 # the paper's arm, chainN (a seeded DH chain of N joints), ur5, panda,
                                    # xarm7 (example-robot-data), or a .urdf / .xml file (relative to this
                                    # file); or a table:
    # [robot]
    # name = "panda"                # as above
    # locked = { panda_finger_joint1 = 0.02, panda_finger_joint2 = 0.02 }  # URDF joints held [rad or m]
    # tool_frame = "panda_hand_tcp" # the URDF link (MJCF site) at the ee point
    # q_home = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]               # the initial pose [rad]
    # timestep_s = 0.001            # an MJCF file's physics step [s] (default: the file's)
    # integrator = "implicitfast"   # an MJCF file's integrator (default: the file's)
    description = "one line"
    duration_s = 40.0               # simulated time [s]
    seed = 0                        # sensor noise seed
    settle_s = 1.0                  # after each push, still its window in the metrics [s]
    event_merge_s = 0.1             # alarms less than this apart are one event [s]
    arm_window_s = 0.5              # a detector's alarms count once its residual stayed this long [s]
    arm_fraction = 0.5              # inside this fraction of its thresholds (0 s: count from the start),
    arm_smoothing_s = 0.02          # averaged over this long [s] (0: the raw samples)
    detector_decimation = 1         # detectors run every N physics steps
    model_error = 0.0               # default error of every detector's model (0.3: masses, centres of
                                    # mass and inertias of each link x 1.3); or a table: per-link
                                    # {mass = [..], com = [..], inertia = [..]} or {random = 0.3, seed = 1}
    log_every = 1                   # keep every N-th physics step in the logs (long runs)
    thresholds = 2.0                # default thresholds of every detector [N m], one number or one per
                                    # joint, or "FILE.toml" as `calibrate` writes (relative to this file)

    [arm]                           # the simulated arm: any ArmParams field (see detector/robot/arm.py)
                                    # over the robot's; dh_a of another length: an arm of that many joints
    viscous_friction = [2.0, 2.0, 2.0]

    [controller]
    kp = 80.0                       # [1/s^2]
    kd = 15.0                       # [1/s]
    viscous_from = "sensed"         # the velocity the friction compensation is taken at: "sensed"
    coulomb_from = "desired"        # (eq. 4.1) or "desired" (a feedforward)
    model_error = 0.0               # error of the controller's model, as above

    [tracking]                      # what the arm must keep for the run to be a result (TrackingBounds)
    max_error_rad = 0.5             # largest contact-free |q - q_d| of any joint [rad]
    max_saturation_s = 0.5          # longest a joint's command may sit on its effort limit [s]
    allow = false                   # true: run on past a failure and report it

    [path]
    type = "ellipse"                # or "hold" (point_m = [x, y, z]), both for the paper's arm, or
    period_s = 20.0                 # "excitation" (a Fourier series per joint: base_frequency_hz,
    ramp_s = 1.0                    # harmonics, amplitude_rad, limit_fraction, seed), the default of
                                    # other robots; ramp_s = 0: the paper's code, no smooth start

    [[pushes]]                      # any number; none given: the paper's two; pushes = [] for none
    onset_s = 4.0
    duration_s = 1.0
    force_N = [-25.0, 5.0, 0.0]
    point = "ee"                    # where it acts: ee (the end-effector) or link1 ... linkN

    [changes]                       # what happens to the simulated arm, unknown to every model:
    payload_mass_kg = 2.0           # a payload attached at the end-effector [kg] ...
    payload_at_s = 15.0             # ... at this time [s]
    payload_announced = false       # true: the detectors are told of it then (not its mass): the adaptive
    announce_window_s = 3.0         # residual adapts freely this long [s], and alarms in it are expected
    viscous_friction_rate = 0.05    # f_v rising by this much per second [N m s/rad per s]
    coulomb_friction = 0.3          # Coulomb friction [N m] (MuJoCo frictionloss), one number or one
                                    # per joint, or "robot": the levels of the robot's friction table

    [sensors]                       # SensorConfig fields: position_noise_std [rad], velocity_noise_std
    velocity_noise_std = 0.0        # [rad/s], torque_noise_std [N m], encoder_counts_per_rev, latency_steps

    [detectors.adaptive]            # one table per detector, named as in every output; none: all three
    kind = "adaptive"               # momentum, paper or adaptive (defaults to the table's name)
    k = 50.0                        # and the fields of its config class (MomentumConfig, PaperConfig,
    thresholds = [2.0, 2.0, 2.0]    # AdaptiveConfig), model_error, thresholds and
    on_divergence = "stop"          # "stop" the episode, or "record" it and stop only this detector

    [detectors.mine]                # a detector in plain Python (docs/any-arm.md); naming it runs its code
    kind = "python"
    target = "my_module:MyDetector" # looked up beside this file, in the working directory, then installed
    gain = 30.0                     # any other key: a keyword argument, MyDetector(model, dt_s, gain=30.0)

    [detectors.adaptive.state_thresholds]   # optional: thresholds that follow the state (StateThresholds)
    noise_sigmas = 6.0              # at least this many sigma of the predicted noise K sigma_v ||M_j(q)||
    velocity_gain = 0.0             # + c |qd_j| [N m s/rad]; velocity_noise_std [rad/s]: the sensors' if absent

An unknown key, a wrong type or a value out of range raises :class:`ConfigError` naming the key and the
file.
"""

from __future__ import annotations

from detector.io.scenario.builtin import SCENARIO_DIR, builtin_scenarios
from detector.io.scenario.detectors import default_detectors
from detector.io.scenario.model_error import with_model_error
from detector.io.scenario.parse import load_scenario, parse_scenario
from detector.io.scenario.pushes import task_pushes
from detector.io.scenario.robot import DEFAULT_ROBOT
from detector.io.scenario.spec import DEFAULT_SCENARIO, Scenario
from detector.io.scenario.thresholds import read_thresholds_file, robot_thresholds
from detector.io.scenario.toml_file import is_scenario_file, read_toml

__all__ = [
    "Scenario",
    "SCENARIO_DIR",
    "DEFAULT_SCENARIO",
    "DEFAULT_ROBOT",
    "task_pushes",
    "robot_thresholds",
    "builtin_scenarios",
    "load_scenario",
    "parse_scenario",
    "with_model_error",
    "default_detectors",
    "read_toml",
    "read_thresholds_file",
    "is_scenario_file",
]
