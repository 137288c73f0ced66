"""The MuJoCo side: the simulator, what its sensors read, the pushes and the unannounced changes."""

__all__: list[str] = []
