"""Scoring detectors against ground truth: events, metrics, thresholds, and the physics checks."""

__all__: list[str] = []
