"""``collision-testbed run``: one episode with all chosen detectors, and its outputs."""

from __future__ import annotations

import argparse
from pathlib import Path

from detector.cli.console import Progress, compile_notice
from detector.cli.scenario_args import add_scenario_args, apply_overrides, out_flag, select_scenario

__all__ = ["add", "command"]


def command(args: argparse.Namespace) -> int:
    from detector.io.runner import run_scenario
    from detector.io.summary import push_table

    scenario = apply_overrides(select_scenario(args), args)
    out_dir = Path(out_flag(args.out)) if args.out is not None else Path("runs") / scenario.output_name
    compile_notice()
    progress = Progress(f"{scenario.name}")
    output = run_scenario(
        scenario,
        out_dir,
        record=not args.no_recording,
        figures=not args.no_figures,
        spawn=args.spawn,
        progress=progress,
    )
    s = output.summary
    robot = s["robot"]
    print(f"{scenario.name}: {scenario.episode.duration_s:g} s simulated in {s['wall_time_s']:.2f} s")
    print(
        f"robot {robot['name']} ({robot['joints']} joints, {robot['simulated']}, step {robot['timestep_s']:g} s, "
        f"{robot['integrator']})"
    )
    for note in robot["notes"]:
        print(f"  {note}")
    print(push_table(s))
    print(
        f"wrote {out_dir}/ (summary.json, timeseries.npz"
        f"{', recording.rrd' if not (args.no_recording or args.spawn) else ''}"
        f"{', figures/' if not args.no_figures else ''})"
    )
    return 0


def add(sub: argparse._SubParsersAction) -> None:
    """The ``run`` subcommand and its flags."""
    run = sub.add_parser(
        "run",
        help="run one episode and write summary, recording and figures",
        description="Run one episode with all chosen detectors side by side. Writes summary.json, "
        "recording.rrd (open it with the `rerun` viewer installed beside this command), timeseries.npz and "
        "figures/ into --out (default runs/SCENARIO-ROBOT/).",
    )
    add_scenario_args(run)
    run.add_argument(
        "--out",
        metavar="DIR",
        help="output directory: new, empty or an earlier run's, which is replaced whole "
        "(default: runs/<scenario>-<robot>/)",
    )
    run.add_argument("--no-recording", action="store_true", help="skip the Rerun recording")
    run.add_argument("--no-figures", action="store_true", help="skip the matplotlib figures")
    run.add_argument("--spawn", action="store_true", help="stream to a Rerun viewer instead of recording.rrd")
    run.set_defaults(func=command)
