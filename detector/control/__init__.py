"""The desired motion and the computed-torque controller that tracks it (paper sections 4.2, 4.4).

- :mod:`detector.control.motion`: the interface the episode calls (``rows(times)``) and its factory;
- :mod:`detector.control.trajectory`: end-effector paths and their joint-space image by IK;
- :mod:`detector.control.ik`: the compiled inverse kinematics of one path sample (closed form or DLS);
- :mod:`detector.control.excitation`: a joint-space Fourier excitation for any arm;
- :mod:`detector.control.controller`: the computed-torque law, eq. 4.1.
"""

__all__: list[str] = []
