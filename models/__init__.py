"""Package data: the MJCF models, shipped in the wheel as ``detector.resources.models``."""

__all__: list[str] = []
