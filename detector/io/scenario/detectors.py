"""``[detectors.NAME]``: the detectors that watch the episode, one table each (all three by default)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

from detector.detectors import DETECTOR_KINDS, PythonConfig
from detector.episode.run import DetectorSpec
from detector.evaluation.thresholds import StateThresholds
from detector.io.scenario.model_error import read_model_error, with_model_error
from detector.io.scenario.reader import Reader, dataclass_from, guard
from detector.io.scenario.thresholds import thresholds_value
from detector.robot.arm import ArmParams
from detector.robot.description import SerialArm

__all__ = ["default_detectors", "DetectorDefaults", "read_detectors"]


def default_detectors(arm: ArmParams | None = None, on_divergence: str = "stop") -> tuple[DetectorSpec, ...]:
    """``momentum``, ``paper`` and ``adaptive`` at their defaults: the paper's gains for ``paper``, this
    project's recommended ones for the others, thresholds +-2 N m (section 5). ``on_divergence``: what a
    diverging one does (the scenarios of robots other than the paper's ``record`` it: the paper's law at
    the paper's gains was tuned for the paper's arm, and its divergence should not hide the others)."""
    nominal = arm if arm is not None else ArmParams()
    return tuple(
        DetectorSpec(kind, arm=nominal, on_divergence=on_divergence) for kind in ("momentum", "paper", "adaptive")
    )


@dataclass(frozen=True)
class DetectorDefaults:
    """What a detector's table leaves out, from the scenario's top level.

    Attributes:
        model_error: the default ``model_error`` (a fraction or a table).
        thresholds: the default thresholds [N m] (n).
        by_name: thresholds by detector name, from a thresholds file.
        on_divergence: what the default detectors do on a divergence (``stop`` or ``record``).
    """

    model_error: float | dict = 0.0
    thresholds: tuple[float, ...] = ()
    by_name: dict[str, Any] = field(default_factory=dict)
    on_divergence: str = "stop"


def read_detectors(top: Reader, arm: ArmParams | SerialArm, defaults: DetectorDefaults) -> tuple[DetectorSpec, ...]:
    """``[detectors]``: one table per detector; without it, the three built-in ones at their defaults."""
    reader = top.table_("detectors")
    if reader is None:
        nominal = guard(top, "model_error", lambda: with_model_error(arm, defaults.model_error))
        specs = tuple(
            replace(s, thresholds=defaults.by_name.get(s.name, defaults.thresholds))
            for s in default_detectors(nominal, defaults.on_divergence)
        )
        unknown = sorted(set(defaults.by_name) - {s.name for s in specs})
        if unknown:
            raise top.error("thresholds", f"the thresholds file names detector {unknown[0]!r}, not in this scenario")
        return specs
    if not reader.table:
        raise top.error("detectors", "is an empty table: name at least one detector, or leave it out for all three")
    specs = []
    for name in list(reader.table):
        table = reader.table_(name)
        assert table is not None
        specs.append(read_detector(table, name, arm, defaults))
    reader.finish()
    return tuple(specs)


def read_detector(r: Reader, name: str, arm: ArmParams | SerialArm, defaults: DetectorDefaults) -> DetectorSpec:
    """One ``[detectors.NAME]`` table: ``kind`` (the name by default), its config class's fields (a Python
    detector's: ``target`` and its options), ``model_error``, ``thresholds``, ``on_divergence`` and
    ``[detectors.NAME.state_thresholds]``."""
    kind = r.string("kind", name)
    if kind not in DETECTOR_KINDS:
        raise r.error("kind", f"unknown detector {kind!r}; choose from {', '.join(DETECTOR_KINDS)}")
    if kind == "python":
        config = python_config(r)
    else:
        config = dataclass_from(r, DETECTOR_KINDS[kind][1], skip=("kind",), joints=arm.n)
    error = read_model_error(r, defaults.model_error)
    own = thresholds_value(r, "thresholds", arm)
    if isinstance(own, dict):
        if name not in own:
            raise r.error("thresholds", f"the thresholds file has no line for detector {name!r}")
        own = own[name]
    thresholds = own if own is not None else defaults.by_name.get(name, defaults.thresholds)
    on_divergence = r.string("on_divergence", "stop")
    rule_reader = r.table_("state_thresholds")
    rule = None
    if rule_reader is not None:
        rule = dataclass_from(rule_reader, StateThresholds)
        rule_reader.finish()
    nominal = guard(r, "model_error", lambda: with_model_error(arm, error))
    spec = guard(
        r,
        "thresholds",
        lambda: DetectorSpec(
            kind,
            config,
            arm=nominal,
            thresholds=thresholds,
            name=name,
            on_divergence=on_divergence,
            state_thresholds=rule,
        ),
    )
    r.finish()
    return spec


_DETECTOR_KEYS = ("kind", "model_error", "thresholds", "on_divergence", "state_thresholds")
"""The keys of every ``[detectors.NAME]`` table; a Python detector's other keys are its factory's options."""


def python_config(reader: Reader) -> PythonConfig:
    """``kind = "python"``: ``target``, and every key but :data:`_DETECTOR_KEYS` as a keyword argument of
    its factory; its module is looked up beside the scenario file first."""
    target = reader.string("target")
    if target is None:
        raise reader.error("target", 'is required: the detector\'s import path, "module:Name"')
    options = []
    for key in reader.table:
        if key in _DETECTOR_KEYS or key == "target":
            continue
        value = reader.raw(key)
        if isinstance(value, dict):
            raise reader.error(key, "is a table; a Python detector's options are numbers, strings, booleans or lists")
        options.append((key, value))
    search_path = (str(reader.base_dir.absolute()),) if reader.base_dir is not None else ()
    return guard(reader, "target", lambda: PythonConfig(target, search_path, tuple(options)))
