"""The :class:`Scenario` record: a named episode with its detectors, and its plain-data form."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, fields
from typing import Any

from detector.episode.run import DetectorSpec, EpisodeConfig
from detector.io.scenario.detectors import default_detectors
from detector.io.scenario.motion import PATHS

__all__ = ["Scenario", "DEFAULT_SCENARIO"]

DEFAULT_SCENARIO = "paper-collision"


@dataclass(frozen=True)
class Scenario:
    """A named episode with its detectors.

    Attributes:
        name: the name users see (``collision-testbed run NAME``).
        description: one line.
        episode: the simulated episode.
        detectors: the detectors that watch it.
        source: the file it came from, or ``<built-in>``.
        robot: the simulated robot's short name, which default output names carry
            (:func:`detector.robot.registry.robot_label`).
    """

    name: str = DEFAULT_SCENARIO
    description: str = "the paper's motion and pushes; paper detector at the paper's gains, the others at ours"
    episode: EpisodeConfig = field(default_factory=EpisodeConfig)
    detectors: tuple[DetectorSpec, ...] = field(default_factory=default_detectors)
    source: str = "<built-in>"
    robot: str = "arm3r"

    @property
    def output_name(self) -> str:
        """The default name of this scenario's outputs: ``<scenario>-<robot>``."""
        return f"{self.name}-{self.robot}"

    def to_dict(self) -> dict[str, Any]:
        """Every parameter actually used, as plain JSON-able data (for summary.json)."""
        return {
            "name": self.name,
            "description": self.description,
            "source": self.source,
            "episode": _plain(self.episode),
            "detectors": {d.name: {"kind": d.kind, **_plain(d)} for d in self.detectors},
        }


def _plain(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        out = {f.name: _plain(getattr(obj, f.name)) for f in fields(obj)}
        kind = next((name for name, cls in PATHS.items() if isinstance(obj, cls)), None)
        if kind is not None:
            out = {"type": kind, **out}
        return out
    if isinstance(obj, tuple | list):
        return [_plain(v) for v in obj]
    return obj
