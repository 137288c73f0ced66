"""``collision-testbed check``: the analytic model against MuJoCo and Pinocchio."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from detector.cli.console import shown
from detector.cli.scenario_args import ROBOT_HELP, Flag, count
from detector.model.dynamics import as_serial_arm

__all__ = ["add", "command"]


def command(args: argparse.Namespace) -> int:
    from detector.evaluation.file_check import file_agreement
    from detector.evaluation.reference import agreement, random_states
    from detector.robot.registry import load_robot

    name = getattr(args, "robot", "arm3r")
    with Flag("--robot"):
        arm = as_serial_arm(load_robot(name))
    result = agreement(arm, n_states=args.states, seed=args.seed)
    what = "Analytic model" if name == "arm3r" else f"Analytic model of {arm.name} ({result.n_joints} joints)"
    print(f"{what}, rigid body with armature and viscous friction, {args.states} random states (seed {args.seed}),")
    print("|q| <= pi, |qd| <= 3 rad/s, |qdd| <= 10 rad/s^2; largest absolute difference:")
    rows = list(result.torque_rows())
    if arm.simulates_file:
        print("  against MuJoCo on the file as the testbed simulates it and Pinocchio on the generated MJCF:")
    else:
        print("  against MuJoCo and Pinocchio on the generated MJCF:")
    for label, value, unit in rows:
        print(f"    {label:<50} {value:9.2e} {unit}")
    worst = result.worst
    if arm.model_file is not None:
        mf = arm.model_file
        own = file_agreement(arm, random_states(args.states, args.seed, joints=arm.n))
        held = f", {len(mf.locked)} locked joint(s) held" if mf.locked else ""
        print(f"  against MuJoCo and Pinocchio reading the file itself ({shown(mf.path)}{held}):")
        for label, value, unit in own.rows():
            if np.isnan(value):
                print(f"    {label:<50} not a reference: {own.pinocchio_unable}")
            else:
                print(f"    {label:<50} {value:9.2e} {unit}")
        worst = max(worst, own.worst)
        if any(own.friction_gap):
            gap = np.asarray(own.friction_gap)
            j = int(np.argmax(gap))
            print(
                "  friction, by construction not checked: the model's f_c tanh(qd / w) against MuJoCo's frictionloss "
                f"force at the same states and torques differs by up to {gap[j]:.3g} N m (joint {j + 1}, "
                f"f_c = {arm.coulomb_friction[j]:g} N m); the bound is 2 f_c: a constraint holds a joint up to f_c, "
                "the model's law says f_c tanh(qd / w)"
            )
    print(f"  (largest |tau| in the sample: {result.max_torque:.1f} N m)")
    if worst > 1e-9:
        print(f"FAIL: disagreement {worst:.2e} above 1e-9", file=sys.stderr)
        return 1
    print("OK: all agree to 1e-9")
    return 0


def add(sub: argparse._SubParsersAction) -> None:
    """The ``check`` subcommand and its flags."""
    check = sub.add_parser(
        "check",
        help="compare the analytic model's torques with MuJoCo and Pinocchio",
        description="Compare the analytic model (inverse dynamics, regressor, mass matrix, bias forces) with "
        "MuJoCo's mj_inverse and Pinocchio's rnea at random states: on the MJCF the testbed simulates and, for "
        "a robot read from a file, on that file itself (MJCF or URDF); exits 1 if any difference is above 1e-9. "
        "The friction loss of an MJCF file is compared apart and reported.",
    )
    check.add_argument("--states", type=count, default=100, help="number of random states (default 100)")
    check.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    check.add_argument("--robot", default="arm3r", metavar="NAME", help=ROBOT_HELP)
    check.set_defaults(func=command)
