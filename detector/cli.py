"""The ``collision-testbed`` command line."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np

from detector.arm import ArmParams
from detector.dynamics import AnalyticModel
from detector.exceptions import TestbedError

__all__ = ["main"]


def _cmd_check(args: argparse.Namespace) -> int:
    from detector.reference import agreement

    result = agreement(ArmParams(), n_states=args.states, seed=args.seed)
    print(f"Analytic model vs MuJoCo and Pinocchio on the same MJCF, {args.states} random states (seed {args.seed}),")
    print("|q| <= pi, |qd| <= 3 rad/s, |qdd| <= 10 rad/s^2; largest absolute difference:")
    rows = [
        ("inverse dynamics vs mj_inverse", result.inverse_dynamics_mujoco, "N m"),
        ("inverse dynamics vs pinocchio.rnea + f_v qd", result.inverse_dynamics_pinocchio, "N m"),
        ("Y(q, qd, qdd) X vs mj_inverse", result.regressor_times_x_mujoco, "N m"),
        ("M(q) vs mj_fullM", result.mass_matrix_mujoco, "kg m^2"),
        ("M(q) vs pinocchio.crba", result.mass_matrix_pinocchio, "kg m^2"),
        ("C(q, qd) qd + G(q) vs qfrc_bias", result.bias_mujoco, "N m"),
    ]
    for label, value, unit in rows:
        print(f"  {label:<45} {value:9.2e} {unit}")
    print(f"  (largest |tau| in the sample: {result.max_torque:.1f} N m)")
    worst = max(value for _, value, _ in rows)
    if worst > 1e-9:
        print(f"FAIL: disagreement {worst:.2e} above 1e-9", file=sys.stderr)
        return 1
    print("OK: all agree to 1e-9")
    return 0


def _cmd_params(args: argparse.Namespace) -> int:
    model = AnalyticModel(ArmParams())
    base = model.base
    x = model.parameters()
    print(f"{base.size} base parameters of the paper's arm (X of eq. 2.3):\n")
    print("| k | name | definition | value |")
    print("|---|---|---|---|")
    for k, (definition, value) in enumerate(zip(base.definitions(), x, strict=True)):
        name, expr = definition.split(" = ", 1)
        print(f"| {k + 1} | `{name}` | `{expr}` | {value:.6g} |")
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="collision-testbed",
        description="MuJoCo testbed for model-based collision detection with an adaptive momentum residual.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    check = sub.add_parser("check", help="compare the analytic model's torques with MuJoCo and Pinocchio")
    check.add_argument("--states", type=int, default=100, help="number of random states (default 100)")
    check.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    check.set_defaults(func=_cmd_check)
    params = sub.add_parser("params", help="print the base parameters of the paper's arm as a Markdown table")
    params.set_defaults(func=_cmd_params)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``collision-testbed``; returns the exit code."""
    args = _parser().parse_args(argv)
    np.set_printoptions(precision=4, suppress=True)
    try:
        return int(args.func(args))
    except TestbedError as exc:
        print(f"collision-testbed: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
