"""Package data: the built-in scenarios, shipped in the wheel as ``detector.resources.scenarios``."""

__all__: list[str] = []
