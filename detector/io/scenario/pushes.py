"""``[[pushes]]``: the external forces of a scenario, and the default ones of an arm's task."""

from __future__ import annotations

from detector.io.scenario.reader import Reader, guard
from detector.io.scenario.thresholds import robot_thresholds
from detector.robot.arm import ArmParams, as_serial_arm
from detector.robot.description import SerialArm
from detector.sim.pushes import Push, default_pushes

__all__ = ["task_pushes", "read_pushes"]


def task_pushes(arm: ArmParams | SerialArm, motion: object | None = None) -> tuple[Push, ...]:
    """The default pushes of ``arm`` on the task ``motion`` (the episode's path or excitation; None: at the
    home pose): :func:`detector.sim.pushes.default_pushes` at the desired poses of the paper's onsets, with
    the robot's default thresholds (:func:`~detector.io.scenario.thresholds.robot_thresholds`)."""
    import numpy as np

    from detector.control.motion import desired_motion
    from detector.model.dynamics import AnalyticModel
    from detector.sim.pushes import PAPER_PUSHES

    poses = None
    if motion is not None:
        model = AnalyticModel(arm)
        onsets = np.array([p.onset_s for p in PAPER_PUSHES])
        poses = desired_motion(model, motion, np.array(model.arm.q_home)).rows(onsets)[:, : model.n]
    return default_pushes(arm, robot_thresholds(arm), poses)


def read_pushes(top: Reader, arm: ArmParams | SerialArm, default: tuple[Push, ...]) -> tuple[Push, ...]:
    """``[[pushes]]``: any number of tables (``onset_s``, ``duration_s``, ``force_N`` required, ``point``
    ``ee`` by default); ``default`` without the key, none for ``pushes = []``."""
    if not top.has("pushes"):
        return default
    items = top.raw("pushes")
    if not isinstance(items, list):
        raise top.error("pushes", f"must be an array of tables, got {items!r}")
    names = [c.name for c in as_serial_arm(arm).points]  # a DH arm's or a described one's
    parsed = []
    for i, item in enumerate(items):
        if not isinstance(item, dict):
            raise top.error(f"pushes[{i}]", f"must be a table, got {item!r}")
        r = Reader(item, f"pushes[{i}]", top.source)
        onset, duration, force = r.number("onset_s"), r.number("duration_s"), r.numbers("force_N")
        for key, value in (("onset_s", onset), ("duration_s", duration), ("force_N", force)):
            if value is None:
                raise r.error(key, "is required")
        point = r.string("point", "ee")
        if point not in names:
            raise r.error("point", f"the arm has no contact point {point!r}; it has {', '.join(names)}")
        make = lambda o=onset, d=duration, f=force, c=point: Push(o, d, f, c)  # noqa: E731
        parsed.append(guard(r, "duration_s", make, {"force_world": "force_N"}))
        r.finish()
    return tuple(parsed)
