"""``collision-testbed calibrate``: a contact-free run and the paper's threshold formula (section 5)."""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from detector._validate import non_negative, positive
from detector.cli.console import Progress, compile_notice, program
from detector.cli.scenario_args import Flag, add_scenario_args, apply_overrides, select_scenario
from detector.evaluation.thresholds import NOISE_SIGMAS, THRESHOLD_FLOOR, calibrate_thresholds, residual_noise
from detector.exceptions import TestbedError
from detector.io._atomic import replaced
from detector.io._outdir import check_output_file
from detector.model.dynamics import as_serial_arm

__all__ = ["CALIBRATION_HEADER", "add", "command"]


def _run_command(argv: Sequence[str], thresholds: Path) -> str:
    """The ``run`` command that uses a calibration: the calibrate command's own scenario and overrides
    (its ``--out``, ``--margin``, ``--floor`` and ``--noise-sigmas`` left out), and ``--thresholds FILE``."""
    words, skip = [program(), "run"], False
    for word in argv[1:]:
        if skip:
            skip = False
            continue
        flag = word.split("=", 1)[0]
        if flag in ("--out", "--margin", "--floor", "--noise-sigmas"):
            skip = "=" not in word
            continue
        words.append(word)
    return shlex.join([*words, "--thresholds", str(thresholds)])


CALIBRATION_HEADER = "# collision-testbed calibrate:"
"""The first line of a thresholds file that ``calibrate`` writes: the only kind of file it replaces."""


def command(args: argparse.Namespace) -> int:
    from detector.episode.run import run_episode

    plain = select_scenario(args)
    # Without pushes before the overrides, so that --duration has no pushes to leave out and note.
    scenario = apply_overrides(replace(plain, episode=replace(plain.episode, pushes=())), args)
    episode = scenario.episode
    with Flag("--floor"):
        floor = positive("calibrate", "floor", args.floor)
    with Flag("--margin"):
        margin = non_negative("calibrate", "margin", args.margin)
    with Flag("--noise-sigmas"):
        sigmas = non_negative("calibrate", "noise_sigmas", args.noise_sigmas)
    # Not inside runs/<scenario>/: the run that uses the file replaces that directory.
    out = check_output_file(
        args.out if args.out is not None else Path("runs") / f"{scenario.output_name}-thresholds.toml",
        CALIBRATION_HEADER,
    )
    compile_notice()
    result = run_episode(episode, scenario.detectors, progress=Progress(f"calibrate {scenario.name}"))
    lines = [
        f"{CALIBRATION_HEADER} scenario {scenario.name!r} without pushes, {episode.duration_s:g} s;",
        f"# T = max(2 m_r + {margin:g} * 2 m_r, {floor:g}, {sigmas:g} sigma) (paper section 5, a floor and a",
        "# noise floor), m_r the largest |r| of each joint, sigma its noise (sqrt(mean(diff(r)^2) / 2)).",
        "# Calibrated on this robot; a run on another (other joints) refuses the file.",
        "[robot]",
        f"name = {json.dumps(scenario.robot)}",
        f"joints = [{', '.join(json.dumps(j.name) for j in as_serial_arm(episode.arm).joints)}]",
        "",
        "[thresholds]",
    ]
    floored = []
    for name, trace in result.detectors.items():
        m_r = np.max(np.abs(trace.residual), axis=0)
        sigma = residual_noise(trace.residual)
        thr = calibrate_thresholds(m_r, margin, floor, sigma, sigmas)
        # A quoted key: detector names come from scenario files and may hold any character.
        lines.append(f"{json.dumps(name)} = [{', '.join(f'{v:.6g}' for v in thr)}]")
        m_r_text, thr_text = (", ".join(f"{v:.4g}" for v in values) for values in (m_r, thr))
        print(f"{name:<10} m_r = [{m_r_text}] N m  ->  T = [{thr_text}]")
        noisy = [
            str(j + 1)
            for j, (v, sd) in enumerate(zip(m_r, sigma, strict=True))
            if sigmas * sd > max(2.0 * v * (1.0 + margin), floor)
        ]
        if noisy:
            print(
                f"collision-testbed: note: {name}: the noise floor ({sigmas:g} sigma) sets joint {', '.join(noisy)}",
                file=sys.stderr,
            )
        joints = [str(j + 1) for j, v in enumerate(m_r) if max(2.0 * v * (1.0 + margin), sigmas * sigma[j]) < floor]
        if joints:
            floored.append(f"{name} (joint {', '.join(joints)})")
    if floored:
        print(
            f"collision-testbed: warning: the floor of {floor:g} N m replaces the paper's formula for "
            f"{'; '.join(floored)}: their contact-free residual is below {floor / (2 * (1 + margin)):.3g} N m "
            "(`--floor` sets it)",
            file=sys.stderr,
        )
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        with replaced(out) as tmp:
            tmp.write_text("\n".join(lines) + "\n")
    except OSError as exc:
        raise TestbedError(f"cannot write the thresholds file {str(out)!r}: {exc.strerror}") from exc
    print(f"wrote {out}; use it with:\n  {_run_command(args.argv, out)}")
    return 0


def add(sub: argparse._SubParsersAction) -> None:
    """The ``calibrate`` subcommand and its flags."""
    cal = sub.add_parser(
        "calibrate",
        help="contact-free run and the paper's threshold formula",
        description="Run the scenario without pushes and write T = 2 m_r + margin * 2 m_r "
        "per detector and joint (paper section 5) to a TOML file for `run --thresholds FILE`.",
    )
    add_scenario_args(cal, pushes=False)
    cal.add_argument("--out", metavar="FILE", help="thresholds file (default: runs/<scenario>-<robot>-thresholds.toml)")
    cal.add_argument("--margin", type=float, default=0.1, help="safety margin as a fraction of 2 m_r (default 0.1)")
    cal.add_argument(
        "--noise-sigmas",
        type=float,
        default=NOISE_SIGMAS,
        help=f"each threshold at least this many standard deviations of its residual's noise "
        f"(default {NOISE_SIGMAS:g}; 0: none)",
    )
    cal.add_argument(
        "--floor",
        type=float,
        default=THRESHOLD_FLOOR,
        metavar="T",
        help=f"smallest threshold [N m]: a near-zero residual (an exact model) would otherwise give a threshold "
        f"that round-off crosses (default {THRESHOLD_FLOOR:g})",
    )
    cal.set_defaults(func=command)
