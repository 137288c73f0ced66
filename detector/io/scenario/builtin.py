"""The built-in scenarios: the ``*.toml`` files shipped in the wheel, and ``paper-collision`` embedded."""

from __future__ import annotations

from detector.exceptions import ConfigError, TestbedError
from detector.io.scenario.parse import load_scenario, parse_scenario
from detector.io.scenario.robot import DEFAULT_ROBOT
from detector.io.scenario.spec import DEFAULT_SCENARIO, Scenario
from detector.resources import scenario_dir

__all__ = ["SCENARIO_DIR", "builtin_scenarios"]

SCENARIO_DIR = scenario_dir()
"""Where the built-in scenario files are (``experiments/scenarios/``, shipped in the wheel)."""


def builtin_scenarios(robot: str | None = None) -> dict[str, Scenario]:
    """The built-in scenarios by name: the files of :data:`SCENARIO_DIR`, and ``paper-collision`` embedded;
    on the robot ``robot`` (default: the paper's arm)."""
    paper = robot in (None, DEFAULT_ROBOT)
    out = {DEFAULT_SCENARIO: Scenario() if paper else parse_scenario({}, "<built-in>", DEFAULT_SCENARIO, robot=robot)}
    if not SCENARIO_DIR.is_dir():  # a broken installation, not an empty list
        raise ConfigError(f"the built-in scenarios are missing (no directory {str(SCENARIO_DIR)!r}): reinstall")
    for path in sorted(SCENARIO_DIR.glob("*.toml")):
        try:
            scenario = load_scenario(path, robot=robot)
        except TestbedError as exc:
            if not paper:  # written for the paper's arm only (its path): not offered on another robot
                continue
            raise ConfigError(f"built-in scenario {path.name} is broken: {exc}") from exc  # pragma: no cover
        out[scenario.name] = scenario
    return out
