"""The episode's own keys (``duration_s``, ``seed`` ..., the arming keys), ``[tracking]`` and ``[sensors]``,
and the :class:`EpisodeConfig` they make with the other sections."""

from __future__ import annotations

from typing import Any

from detector.control.tracking import TrackingBounds
from detector.episode.run import EpisodeConfig, check_schedule
from detector.evaluation.arming import ArmingConfig
from detector.io.scenario.reader import Reader, dataclass_from, guard
from detector.robot.mjcf import TIMESTEP_S
from detector.sim.sensors import SensorConfig

__all__ = ["read_episode", "read_arming", "read_table"]


def read_table(top: Reader, key: str, cls: type) -> Any:
    """A section that is one dataclass (``[tracking]``, ``[sensors]``): its fields, the defaults without it."""
    reader = top.table_(key)
    if not reader:
        return cls()
    value = dataclass_from(reader, cls)
    reader.finish()
    return value


def read_arming(top: Reader) -> ArmingConfig:
    """``arm_window_s``, ``arm_fraction``, ``arm_smoothing_s``: when a detector's alarms start to count."""
    window, fraction, smoothing = top.number("arm_window_s"), top.number("arm_fraction"), top.number("arm_smoothing_s")
    key = "arm_window_s" if window is not None else "arm_fraction" if fraction is not None else "arm_smoothing_s"
    return guard(
        top,
        key,
        lambda: ArmingConfig(
            window_s=ArmingConfig.window_s if window is None else window,
            fraction=ArmingConfig.fraction if fraction is None else fraction,
            smoothing_s=ArmingConfig.smoothing_s if smoothing is None else smoothing,
        ),
        rename={"window_s": "arm_window_s", "fraction": "arm_fraction", "smoothing_s": "arm_smoothing_s"},
    )


def read_episode(top: Reader, parts: dict[str, Any]) -> EpisodeConfig:
    """The episode: its own keys, arming, ``[sensors]`` and ``[tracking]``, with ``parts`` (the arm, the
    controller's arm and gains, the path, pushes and changes read from their sections). What it schedules
    must fit in it: checked as at run time, at the generated model's step."""
    kwargs: dict[str, Any] = dict(parts)
    kwargs["sensors"] = read_table(top, "sensors", SensorConfig)
    for key in ("duration_s", "settle_s", "event_merge_s"):
        value = top.number(key)
        if value is not None:
            kwargs[key] = value
    for key in ("seed", "detector_decimation", "log_every"):
        value = top.integer(key)
        if value is not None:
            kwargs[key] = value
    kwargs["arming"] = read_arming(top)
    kwargs["tracking"] = read_table(top, "tracking", TrackingBounds)
    episode = guard(top, "duration_s", lambda: EpisodeConfig(**kwargs))
    guard(top, "duration_s", lambda: check_schedule(episode, TIMESTEP_S))
    return episode
