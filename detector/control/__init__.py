"""The desired motion and the computed-torque controller that tracks it."""

__all__: list[str] = []
