"""A :class:`Scenario` from a parsed TOML table or a file: each section read by its own module."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from detector.io.scenario.changes import read_changes
from detector.io.scenario.detectors import DetectorDefaults, read_detectors
from detector.io.scenario.episode import read_episode
from detector.io.scenario.model_error import read_model_error
from detector.io.scenario.motion import read_controller, read_path
from detector.io.scenario.pushes import read_pushes, task_pushes
from detector.io.scenario.reader import Reader
from detector.io.scenario.robot import DEFAULT_ROBOT, read_arm, read_robot
from detector.io.scenario.spec import DEFAULT_SCENARIO, Scenario
from detector.io.scenario.thresholds import read_thresholds
from detector.io.scenario.toml_file import read_toml
from detector.robot.registry import canonical_name, robot_label
from detector.sim.pushes import PAPER_PUSHES

__all__ = ["parse_scenario", "load_scenario"]


def parse_scenario(
    data: Mapping[str, Any],
    source: str = "<config>",
    name: str | None = None,
    base_dir: str | Path | None = None,
    robot: str | None = None,
) -> Scenario:
    """A :class:`Scenario` from parsed TOML ``data``; ``source`` names the file in errors, and relative
    paths in it (a thresholds file, a robot file, a Python detector's module) resolve against ``base_dir``
    (the file's directory; default: the working directory). ``robot`` (a name of
    :func:`detector.robot.registry.load_robot`) replaces the file's ``robot`` key: the same scenario on
    another arm."""
    top = Reader(data, "", source, None if base_dir is None else Path(base_dir))
    choice, base_arm = read_robot(top, robot)
    robot_name = canonical_name(choice.name)
    name = top.string("name", name or DEFAULT_SCENARIO)
    description = top.string("description", "")
    default_error = read_model_error(top)
    arm = read_arm(top, base_arm)
    by_name, default_thresholds = read_thresholds(top, arm)
    gains, controller_arm = read_controller(top, arm)
    paper_arm = robot_name == DEFAULT_ROBOT and arm.n == 3
    path = read_path(top, robot_name, paper_arm)
    pushes = read_pushes(top, arm, PAPER_PUSHES if robot_name == DEFAULT_ROBOT else task_pushes(arm, path))
    changes = read_changes(top, arm, robot_name)
    parts = {"arm": arm, "controller_arm": controller_arm, "gains": gains, "path": path, "pushes": pushes}
    episode = read_episode(top, {**parts, "changes": changes})
    # The scenarios of robots other than the paper's record a divergence: the paper's law at the paper's
    # gains was tuned for the paper's arm, and its divergence should not hide the others.
    defaults = DetectorDefaults(default_error, default_thresholds, by_name, "stop" if paper_arm else "record")
    specs = read_detectors(top, arm, defaults)
    top.finish()
    return Scenario(
        name=name,
        description=description,
        episode=episode,
        detectors=specs,
        source=source,
        robot=robot_label(choice.name),
    )


def load_scenario(path: str | Path, robot: str | None = None) -> Scenario:
    """Read and validate a scenario file (on the robot ``robot`` instead of the file's, if given)."""
    path = Path(path)
    return parse_scenario(
        read_toml(path, "scenario"), source=str(path), name=path.stem, base_dir=path.parent, robot=robot
    )
