"""Robot descriptions: the arm a scenario simulates, and the MJCF generated from it."""

__all__: list[str] = []
