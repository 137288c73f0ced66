"""The analytic model the controller and the detectors believe in: kinematics, dynamics, regressors.

Nothing here imports MuJoCo."""

__all__: list[str] = []
