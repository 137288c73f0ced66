"""Every residual, adaptation flag, X_hat and command of three scenarios: saved, or compared with a saved set.

Run from the repository root:

    .venv/bin/python experiments/outputs.py --save FILE.npz [--robots arm3r,panda]
    .venv/bin/python experiments/outputs.py --compare FILE.npz

It runs ``paper-collision``, ``all-at-once`` and ``payload-announced`` on each robot (default: the paper's
arm and the Panda) and keeps, per episode, every detector's residual, adaptation flags and logged X_hat,
and the commanded torque, the desired motion and the sensed position. ``--save`` writes them to a new
file (it refuses one that exists); ``--compare`` runs the same episodes and prints how many arrays are
the same to the bit and the largest difference of the others. Saved on one checkout and compared on
another, it says whether a change of the code changed any number of these episodes.
"""

from __future__ import annotations

import argparse
import os
import sys
import zipfile

import numpy as np

from detector.episode.run import run_episode
from detector.exceptions import TestbedError
from detector.io.scenario import builtin_scenarios

SCENARIOS = ("paper-collision", "all-at-once", "payload-announced")
FIELDS = ("tau", "q_des", "qd_des", "qdd_des", "q_sensed")


def outputs(robots: list[str]) -> dict[str, np.ndarray]:
    """The arrays of every episode, keyed ``robot/scenario/what[/detector]``."""
    out: dict[str, np.ndarray] = {}
    for robot in robots:
        scenarios = builtin_scenarios(robot)
        for name in SCENARIOS:
            scenario = scenarios[name]
            result = run_episode(scenario.episode, scenario.detectors)
            for det, trace in result.detectors.items():
                out[f"{robot}/{name}/residual/{det}"] = trace.residual
                out[f"{robot}/{name}/adapting/{det}"] = trace.adapting
                if trace.parameters is not None:
                    out[f"{robot}/{name}/parameters/{det}"] = trace.parameters
            for field in FIELDS:
                out[f"{robot}/{name}/{field}"] = getattr(result, field)
    return out


def compare(saved: dict[str, np.ndarray], now: dict[str, np.ndarray]) -> str:
    """One line: how many of the saved arrays are the same to the bit now, and the largest difference."""
    missing = sorted(set(saved) - set(now))
    same, worst, where = 0, 0.0, ""
    for key in sorted(set(saved) & set(now)):
        a, b = saved[key], now[key]
        if a.shape == b.shape and np.array_equal(a, b, equal_nan=True):
            same += 1
            continue
        diff = float(np.nanmax(np.abs(a.astype(float) - b.astype(float)))) if a.shape == b.shape else np.inf
        if not diff <= worst:
            worst, where = diff, key
    line = f"{same} of {len(saved)} arrays the same to the bit"
    if where:
        line += f"; largest difference {worst:.3g} ({where})"
    if missing:
        line += f"; {len(missing)} not made now (first: {missing[0]})"
    return line


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument("--save", metavar="FILE", help="write the arrays to FILE (.npz), which must not exist")
    what.add_argument("--compare", metavar="FILE", help="compare with the arrays saved in FILE")
    parser.add_argument("--robots", default="arm3r,panda", help="comma list of robots (default arm3r,panda)")
    args = parser.parse_args(argv)
    robots = [r for r in args.robots.split(",") if r]
    if args.save is not None:
        # numpy adds .npz to a name without it: the file checked is the one it would write
        args.save = args.save if args.save.endswith(".npz") else f"{args.save}.npz"
        if os.path.exists(args.save):
            sys.exit(f"outputs: {args.save} exists; give a new path (nothing is overwritten)")
        if not os.path.isdir(os.path.dirname(os.path.abspath(args.save))):
            sys.exit(f"outputs: no directory to write {args.save} in")
    saved: dict[str, np.ndarray] = {}
    if args.compare is not None:
        if not os.path.isfile(args.compare):
            sys.exit(f"outputs: no saved arrays at {args.compare}")
        try:
            with np.load(args.compare) as file:
                saved = {key: file[key] for key in file.files}
        except (OSError, ValueError, zipfile.BadZipFile) as exc:
            sys.exit(f"outputs: {args.compare} is not a file of saved arrays ({exc})")
    try:
        now = outputs(robots)
    except TestbedError as exc:
        sys.exit(f"outputs: {exc}")
    if args.save is not None:
        try:
            np.savez(args.save, **now)
        except OSError as exc:
            sys.exit(f"outputs: cannot write {args.save}: {exc.strerror}")
        print(f"{len(now)} arrays of {len(robots) * len(SCENARIOS)} episodes saved to {args.save}")
        return
    print(compare(saved, now))


if __name__ == "__main__":
    main()
