"""The paper's law (eqs. 3.8-3.9) over its gains and its detector step: where it is stable, what it catches.

Run from the repository root:  ``.venv/bin/python experiments/paper_gains.py [--k LIST] [--lambda1 LIST]
[--lambda2 LIST]`` (comma lists; the defaults are the grid below). A progress line is shown on stderr
when it is a terminal.

Table 1: the paper's motion and pushes, the ``paper`` detector alone at k x lambda1 x lambda2, with an
exact model and with a +30 % model error; only the settings that catch both pushes are listed (the
others either diverge or miss a push). Table 2: the paper's gains at detector steps of 1, 10 and 100 ms
(the published code used 100 ms). The ``recommended`` scenario takes k = 20, lambda1 = 150, lambda2 = 110
from Table 1: the fastest detection of both pushes without a false alarm, exact model.
"""

from __future__ import annotations

import argparse
import itertools
from collections.abc import Callable
from dataclasses import replace

from detector.cli.commands import Progress
from detector.detectors import PaperConfig
from detector.episode.run import DetectorSpec, EpisodeConfig, run_episode
from detector.exceptions import DivergenceError
from detector.io.scenario import builtin_scenarios, with_model_error
from detector.robot.arm import ArmParams

KS = (0.2, 2.0, 5.0, 10.0, 20.0)
LAMBDA1 = (1.5, 15.0, 150.0)
LAMBDA2 = (1.1, 11.0, 110.0, 1100.0)
ERRORS = (0.0, 0.3)
STEPS = (1, 10, 100)


def _quiet(done: int) -> None:
    """Progress callback that does nothing."""


def gain_table(
    ks: tuple[float, ...] = KS,
    lambda1: tuple[float, ...] = LAMBDA1,
    lambda2: tuple[float, ...] = LAMBDA2,
    tick: Callable[[int], None] = _quiet,
) -> str:
    lines = [
        "| model error | k | λ1 | λ2 | delays [ms] | contact-free max abs r [N m] | false alarms |",
        "|---|---|---|---|---|---|---|",
    ]
    counts = {"diverged": 0, "missed a push": 0}
    for error in ERRORS:
        arm = with_model_error(ArmParams(), error)
        for k, l1, l2 in itertools.product(ks, lambda1, lambda2):
            tick(1)
            spec = DetectorSpec("paper", PaperConfig(k=k, lambda1=l1, lambda2=l2), arm=arm)
            try:
                m = run_episode(EpisodeConfig(), [spec]).detectors["paper"].metrics
            except DivergenceError:
                counts["diverged"] += 1
                continue
            if not all(p.detected for p in m.pushes):
                counts["missed a push"] += 1
                continue
            delays = ", ".join(f"{p.delay_ms:.0f}" + ("*" if p.alarm_at_onset else "") for p in m.pushes)
            envelope = max(m.contact_free_max_abs_residual)
            lines.append(
                f"| {error:+.0%} | {k:g} | {l1:g} | {l2:g} | {delays} | {envelope:.2f} | {m.false_alarms.count} |"
            )
    total = len(ERRORS) * len(ks) * len(lambda1) * len(lambda2)
    lines.append(
        f"\n{total} settings: {counts['diverged']} diverged, {counts['missed a push']} missed a push "
        "(* already in alarm at the onset)."
    )
    return "\n".join(lines)


def step_table(tick: Callable[[int], None] = _quiet) -> str:
    code = builtin_scenarios()["paper-code"].episode
    lines = ["| scenario | detector step | paper's gains (k 0.2, λ1 1.5, λ2 1.1) | λ2 = 11 |", "|---|---|---|---|"]
    for label, base in (("paper-collision", EpisodeConfig()), ("paper-code", code)):
        for decimation in STEPS:
            cells = []
            for l2 in (1.1, 11.0):
                tick(1)
                spec = DetectorSpec("paper", PaperConfig(lambda2=l2), arm=base.arm)
                try:
                    m = run_episode(replace(base, detector_decimation=decimation), [spec]).detectors["paper"].metrics
                    caught = ", ".join("caught" if p.detected else "missed" for p in m.pushes)
                    cells.append(f"runs; pushes {caught}")
                except DivergenceError as exc:
                    cells.append(f"diverges at {str(exc).split('t = ')[1].split(' s')[0]} s")
            lines.append(f"| {label} | {decimation} ms | {cells[0]} | {cells[1]} |")
    return "\n".join(lines)


def _floats(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected a comma list of numbers, got {text!r}") from exc


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--k", type=_floats, default=KS, metavar="LIST", help="residual gains k [1/s] of table 1")
    parser.add_argument("--lambda1", type=_floats, default=LAMBDA1, metavar="LIST", help="lambda1 values of table 1")
    parser.add_argument("--lambda2", type=_floats, default=LAMBDA2, metavar="LIST", help="lambda2 values of table 1")
    args = parser.parse_args(argv)
    total = len(ERRORS) * len(args.k) * len(args.lambda1) * len(args.lambda2) + 2 * 2 * len(STEPS)
    progress = Progress("paper_gains")
    done = 0

    def tick(n: int) -> None:
        nonlocal done
        if done:  # the fraction done when the next setting starts
            progress(done / total)
        done += n

    gains = gain_table(args.k, args.lambda1, args.lambda2, tick)
    steps = step_table(tick)
    progress(1.0)
    print(gains)
    print()
    print(steps)


if __name__ == "__main__":
    main()
