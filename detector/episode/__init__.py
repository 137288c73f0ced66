"""One episode: the compiled step loop (physics, sensors, controller, pushes) and the detectors on it."""

__all__: list[str] = []
