"""``collision-testbed sweep``: many episodes over a grid, on local processes or Dask, and their report."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from detector.cli.console import SweepProgress, compile_notice
from detector.cli.scenario_args import ROBOT_HELP, out_flag
from detector.exceptions import TestbedError
from detector.io._atomic import replaced
from detector.io.scenario import is_scenario_file

__all__ = ["sweep_output_name", "add", "command"]


def sweep_output_name(config: object) -> str:
    """The default directory of a sweep: ``sweep-<scenario>-<robot>``, a scenario file by its stem."""
    name = config.scenario  # type: ignore[attr-defined]
    stem = Path(name).stem if is_scenario_file(name) else name
    return f"sweep-{stem}-{config.resolve_scenario().robot}"  # type: ignore[attr-defined]


def command(args: argparse.Namespace) -> int:
    from detector.sweep import run as sw
    from detector.sweep.report import summarize_sweep, sweep_table, write_sweep_figures

    overrides = {
        "scenario": args.scenario,
        "robot": args.robot,
        "magnitudes": args.magnitudes,
        "onsets": args.onsets,
        "durations": args.durations,
        "directions": args.directions,
        "points": args.points,
        "duration_s": args.duration,
        "detectors": args.detectors,
        "k": args.k,
        "gamma": args.gamma,
        "thresholds": args.thresholds,
        "model_error": args.model_error,
        "sample": args.sample,
        "seed": args.seed,
    }
    config = sw.load_sweep_config(args.config, overrides)
    out = Path(out_flag(args.out)) if args.out is not None else Path("runs") / sweep_output_name(config)
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    n_points = len(sw.sweep_points(config))
    sw.check_first_point(config)
    sw.check_sweep_output(out, config, args.resume)
    print(f"sweep of {n_points} points on {config.scenario} into {out}/", file=sys.stderr)
    compile_notice()
    written: dict = {}

    def report(facts: dict) -> None:  # while the sweep still holds its directory
        table = sw.write_tables(out, config)  # results.parquet and joints.parquet
        summary = summarize_sweep(table, facts)
        summary["config"] = config.to_dict()
        with replaced(out / "summary.json") as tmp:
            tmp.write_text(json.dumps(summary, indent=2, default=str) + "\n")
        written.update(table=table, summary=summary)
        try:
            write_sweep_figures(table, summary, out / "figures")
        except (OSError, TestbedError) as exc:  # told after the table: the results above are written
            written["figures_error"] = exc

    facts = sw.run_sweep(
        config,
        out,
        workers=workers,
        scheduler=args.scheduler,
        resume=args.resume,
        record=args.record,
        progress=SweepProgress(),
        finish=report,
    )
    table, summary = written["table"], written["summary"]
    print(sweep_table(summary))
    if "figures_error" in written:
        exc = written["figures_error"]
        reason = getattr(exc, "strerror", None) or exc
        raise TestbedError(
            f"cannot write the sweep figures into {str(out / 'figures')!r}: {reason}; the results are written "
            f"(points/, results.parquet, joints.parquet, summary.json in {out}/)"
        ) from exc
    print(f"wrote {out}/ (points/, results.parquet, joints.parquet, summary.json, figures/)")
    if facts["failed"]:
        errors = [e for e in table.column("error").to_pylist() if e]
        print(f"collision-testbed: {facts['failed']} point(s) failed; the first: {errors[0]}", file=sys.stderr)
        if facts["failed"] == facts["run"]:
            return 1
    return 0


def add(sub: argparse._SubParsersAction) -> None:
    """The ``sweep`` subcommand and its flags."""
    sweep = sub.add_parser(
        "sweep",
        help="many episodes over push magnitude, onset, duration, direction (local cores or Dask)",
        description="Run a grid of episodes, one push each, all chosen detectors side by side. Ranges are "
        "START:STOP:COUNT (inclusive) or comma lists. Without options: the paper's two pushes (their directions "
        "and durations) scaled from 5 to 50 N and moved from 2 to 36 s. Writes points/ (one Parquet file per "
        "finished point), results.parquet, summary.json and figures/ into --out.",
    )
    sweep.add_argument("--config", metavar="SWEEP.toml", help="a sweep file: a [sweep] table with these keys")
    sweep.add_argument(
        "--out",
        metavar="DIR",
        help="output directory: new, empty or this sweep's (default: runs/sweep-<scenario>-<robot>/)",
    )
    sweep.add_argument(
        "--scenario",
        metavar="NAME|FILE.toml",
        help="base scenario: a built-in name or a scenario file (default: paper-collision)",
    )
    sweep.add_argument("--robot", metavar="NAME", help=ROBOT_HELP + " (default: the scenario's)")
    sweep.add_argument("--magnitudes", metavar="RANGE", help="push magnitudes [N] (default 5:50:10)")
    sweep.add_argument("--onsets", metavar="RANGE", help="push onsets [s] (default 2:36:10)")
    sweep.add_argument("--durations", metavar="RANGE", help="push durations [s] (default 0.35,1)")
    sweep.add_argument(
        "--directions",
        metavar="SET|X,Y,Z;...",
        help="push directions: paper (its two pushes, default), axes (+-x, +-y, +-z) or vectors",
    )
    sweep.add_argument(
        "--points", metavar="NAMES", help="contact points the push acts at: comma list (default ee; link1, link2 ...)"
    )
    sweep.add_argument("--duration", type=float, metavar="S", help="episode length [s] (default 40)")
    sweep.add_argument("--detectors", metavar="NAMES", help="comma list of the scenario's detectors (default all)")
    sweep.add_argument("--k", metavar="RANGE", help="residual gains [1/s] to cross with (default: the scenario's)")
    sweep.add_argument("--gamma", metavar="RANGE", help="adaptation rates [1/s] to cross with (adaptive detectors)")
    sweep.add_argument("--thresholds", metavar="RANGE", help="thresholds [N m] to cross with (every joint)")
    sweep.add_argument("--model-error", metavar="RANGE", help="detectors' model errors (fractions) to cross with")
    sweep.add_argument("--sample", type=int, metavar="N", help="a seeded random sample of N grid points (default all)")
    sweep.add_argument(
        "--seed", type=int, metavar="N", help="sweep seed: the sample and each point's noise (default 0)"
    )
    sweep.add_argument("--workers", type=int, metavar="N", help="local processes (default: all cores)")
    sweep.add_argument("--scheduler", metavar="ADDRESS", help="a Dask distributed scheduler (tcp://host:8786) instead")
    sweep.add_argument(
        "--resume",
        action="store_true",
        help="continue the sweep of this grid in --out, running only its missing points",
    )
    sweep.add_argument("--record", action="store_true", help="also write each episode's run directory (large)")
    sweep.set_defaults(func=command)
