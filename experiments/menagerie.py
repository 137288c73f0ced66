"""MuJoCo Menagerie's arm files tried by path: what is honoured, what is refused, and how each one runs.

Run from the repository root:  ``.venv/bin/python experiments/menagerie.py --menagerie DIR [--files F ...]``

``DIR`` is a copy of MuJoCo Menagerie (github.com/google-deepmind/mujoco_menagerie, with its meshes); nothing
is downloaded. For each arm file (default: :data:`FILES`, those present under ``DIR``) it prints one row:

- what the testbed does to the file (locked joints, effort limits found, armature and friction loss kept,
  the file's physics step and integrator) or the one line that refuses it;
- ``check``: the largest difference of the model from MuJoCo and Pinocchio reading the file itself, and
  the friction-loss gap reported apart (:mod:`detector.evaluation.file_check`);
- ``--no-push``: the largest contact-free tracking error and the false alarms of the momentum observer
  and the adaptive residual (tracking failures are kept, ``tracking.allow``, so that the row says what
  happened);
- the default pushes: per push, the delay of each of the two detectors and the link each isolates (``!``
  where it is not the pushed link), the largest commanded torque over the effort limit, and, where a
  last-link push spins a light wrist, its largest joint excursion during the push;
- the cost: the default episode (three detectors) over as many plain ``mj_step`` of the same simulated
  model (collision geometry included) from Python, the median of 3 pairs timed back to back (``bench``'s
  ratio, :func:`detector.cli.bench.paired_ratio`).

CI has no copy of Menagerie, so docs/robots.md quotes this table (with the command) and no test compares it.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from detector.cli.bench import mujoco_only, paired_ratio
from detector.control.tracking import TrackingBounds
from detector.episode.run import run_episode
from detector.evaluation.file_check import file_agreement
from detector.evaluation.reference import agreement, random_states
from detector.exceptions import TestbedError
from detector.io.scenario import parse_scenario
from detector.model.dynamics import as_serial_arm
from detector.robot.registry import RobotChoice, load_robot

FILES = (
    "universal_robots_ur5e/ur5e.xml",
    "universal_robots_ur10e/ur10e.xml",
    "franka_emika_panda/panda.xml",
    "franka_emika_panda/panda_nohand.xml",
    "franka_fr3/fr3.xml",
    "ufactory_xarm7/xarm7.xml",
    "ufactory_xarm7/xarm7_nohand.xml",
    "ufactory_lite6/lite6.xml",
    "unitree_z1/z1.xml",
    "kinova_gen3/gen3.xml",
    "kuka_iiwa_14/iiwa14.xml",
    "trossen_wx250s/wx250s.xml",
    "trossen_vx300s/vx300s.xml",
    "robotstudio_so101/so101.xml",
    "rethink_robotics_sawyer/sawyer.xml",
    "flexiv_rizon4/flexiv_rizon4.xml",
)
"""The arm files tried, relative to the Menagerie directory."""

DETECTORS = ("momentum", "adaptive")


def _honoured(arm) -> str:
    locked = len(arm.model_file.locked)
    effort = [e for e in arm.effort_limits if np.isfinite(e)]
    parts = [f"{arm.n} joints"]
    if locked:
        parts.append(f"{locked} locked")
    parts.append(f"effort {min(effort):g}-{max(effort):g} N m" if effort else "no effort limit")
    parts.append(f"armature {max(arm.armature):.3g}" if any(arm.armature) else "no armature")
    if any(arm.coulomb_friction):
        parts.append(f"frictionloss {max(arm.coulomb_friction):.3g} N m")
    return ", ".join(parts)


def _check(arm) -> tuple[str, str]:
    states = random_states(20, seed=0, joints=arm.n)
    own = file_agreement(arm, states)
    worst = max(own.worst, agreement(arm, n_states=20, seed=0).worst)
    gap = max(own.friction_gap) if own.friction_gap else 0.0
    return _bound(worst), (f"{gap:.2f}" if gap > 0 else "-")


def _bound(worst: float) -> str:
    """Round-off as a bound (``< 1e-12``), never as its digits; a disagreement above 1e-9 as its value."""
    if worst >= 1e-9:
        return f"{worst:.1e} (fails)"
    return f"< 1e-{math.floor(-math.log10(worst))}" if worst > 0 else "0"


def _run(scenario, pushes: bool):
    episode = replace(scenario.episode, tracking=TrackingBounds(allow=True))
    if not pushes:
        episode = replace(episode, pushes=())
    return run_episode(episode, [d for d in scenario.detectors if d.name in DETECTORS])


def _push_cells(result, arm) -> tuple[str, str, str]:
    cells = []
    for i, push in enumerate(result.config.pushes):
        parts = []
        for name in DETECTORS:
            p = result.detectors[name].metrics.pushes[i]
            delay = f"{p.delay_ms:.0f}" if p.delay_ms is not None else "miss"
            iso = "" if p.isolated_link is None else f"/{p.isolated_link}{'' if p.isolation_correct else '!'}"
            parts.append(delay + iso)
        cells.append(f"link {push.point.removeprefix('link') if push.point != 'ee' else arm.n}: " + " ".join(parts))
    limits = np.asarray(arm.effort_limits)
    finite = np.isfinite(limits)
    ratio = float(np.max(np.abs(result.tau)[:, finite] / limits[finite])) if finite.any() else float("nan")
    first = result.config.pushes[0]
    during = (result.t >= first.onset_s) & (result.t < first.end_s + 0.5)
    spin = float(np.max(np.abs(result.q - result.q_des)[during])) if during.any() else 0.0
    return "; ".join(cells), (f"{ratio:.2f}" if np.isfinite(ratio) else "no limit"), f"{spin:.2f}"


def row(path: Path, name: str) -> str:
    """One row of the table for the file at ``path`` (shown as ``name``)."""
    try:
        arm = as_serial_arm(load_robot(RobotChoice(str(path))))
        scenario = parse_scenario({"robot": str(path)}, "<menagerie>", "paper-collision")
    except TestbedError as exc:
        # The message names the file by its absolute path; the table names it by its place in Menagerie.
        return f"| `{name}` | refused: {str(exc).replace(os.path.abspath(path), name)} | | | | | | | | |"
    check, gap = _check(arm)
    free = _run(scenario, pushes=False)
    err = max(free.arm_state.max_tracking_error_rad)
    fa = "/".join(str(free.detectors[d].metrics.false_alarms.count) for d in DETECTORS)
    pushed = _run(scenario, pushes=True)
    pushes, ratio, spin = _push_cells(pushed, arm)
    state = free.arm_state
    tracking = f"{err:.3g}" + ("" if state.failure is None else " (lost)")
    physics = f"{state.timestep_s:g} s {state.integrator}"
    episode = replace(scenario.episode, tracking=TrackingBounds(allow=True))
    cost = paired_ratio(lambda: mujoco_only(arm), lambda: run_episode(episode, scenario.detectors), 3)
    cells = [f"`{name}`", f"{_honoured(arm)}; {physics}", check, gap, tracking, fa, pushes, ratio, spin]
    cells.append(f"{cost['ratio']:.2f}")
    return "| " + " | ".join(cells) + " |"


HEADER = (
    "| file | honoured | check [N m] | friction gap [N m] | no push: error [rad] | false alarms m/a | "
    "pushes: delay [ms]/isolated link, momentum and adaptive | max abs(tau)/limit | first push: largest "
    "joint error [rad] | episode / MuJoCo alone |\n"
    "|---|---|---|---|---|---|---|---|---|---|"
)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--menagerie", required=True, type=Path, help="a copy of MuJoCo Menagerie, with meshes")
    parser.add_argument("--files", nargs="*", help="files relative to it (default: the arms of FILES)")
    args = parser.parse_args(argv)
    if not args.menagerie.is_dir():
        parser.error(f"--menagerie {args.menagerie}: not a directory")
    files = args.files or [f for f in FILES if (args.menagerie / Path(f).parent).is_dir()]
    print(HEADER)
    for name in files:
        start = time.perf_counter()
        print(row(args.menagerie / name, name), flush=True)
        print(f"<!-- {name}: {time.perf_counter() - start:.0f} s -->", flush=True)


if __name__ == "__main__":
    main()
