"""Each robot and detector: detection delay against the first-order theory, isolation, identification.

Run from the repository root:  ``.venv/bin/python experiments/robots.py [--robots NAMES]``

For every robot (default: the paper's arm, the 7-joint chain and, with example-robot-data installed, the
UR5, the Panda and the xArm7) it runs three episodes of its
default task: the exact model, every detector's model +30 % (``model-error``), and a 2 kg payload at 15 s
that no detector is told of (``payload``). Each has two pushes, the paper's onsets, durations and
magnitudes, the first at the end-effector and the second at the middle link's contact point (each
along the direction its link's joint feels most: :func:`detector.io.scenario.task_pushes`), so that
every arm is tried the same way, the paper's included.

Per push and detector it prints whether the push was detected, its delay, the delay the first-order
theory gives and their ratio, whether isolation named the pushed link, the identification error
``|F_hat - F|`` and the false alarms of the episode. The theory: a residual with gain K = diag(k) follows
``r_j(t) = tau_ext,j (1 - e^{-k_j t})`` after a step of ``tau_ext`` (eqs. 3.6-3.7), so it crosses T_j at

    t_j = -ln(1 - T_j / |tau_ext,j|) / k_j     (|tau_ext,j| > T_j),

and the theory delay is the smallest t_j, on the first joint to cross (tau_ext at the push's onset, from
the ground truth). A second table gives each detector's cost per update on each robot (the benchmark's
replay, medians of 9; machine-dependent, so it is not compared by the doc test).
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

from detector.cli.bench_stages import stage_costs
from detector.episode.run import EpisodeResult, run_episode
from detector.evaluation.scoreboard import theory_delay_s
from detector.io.scenario import builtin_scenarios, task_pushes
from detector.robot.registry import DESCRIBED_ROBOTS, robots_directory

CONDITIONS = (("exact", "paper-collision"), ("model +30 %", "model-error"), ("payload 2 kg", "payload"))
"""Each condition's label and the built-in scenario it runs (with the robot's default pushes)."""

DETECTORS = ("momentum", "paper", "adaptive")


def theory_delay_ms(tau_ext: np.ndarray, thresholds: np.ndarray, k: np.ndarray) -> float | None:
    """The first-order theory's delay [ms] (:func:`detector.evaluation.scoreboard.theory_delay_s`)."""
    delay = theory_delay_s(tau_ext, thresholds, k)
    return None if delay is None else 1e3 * delay


def _rows(robot: str, label: str, result: EpisodeResult) -> list[str]:
    rows = []
    onset_rows = {p.onset_s: int(np.searchsorted(result.t, p.onset_s)) for p in result.config.pushes}
    for name in DETECTORS:
        trace = result.detectors[name]
        m = trace.metrics
        k = np.broadcast_to(np.asarray(trace.spec.config.k, dtype=float), (len(m.thresholds),))
        for push in m.pushes:
            tau = result.tau_ext[onset_rows[push.onset_s]]
            theory = theory_delay_ms(tau, np.asarray(m.thresholds), k)
            delay = "-" if push.delay_ms is None else f"{push.delay_ms:.0f}"
            ratio = "-" if push.delay_ms is None or not theory else f"{push.delay_ms / theory:.2f}"
            if push.alarm_at_onset:  # already in alarm: the delay says nothing about this push
                delay, ratio = "0*", "-"
            # Diverged before it would have detected the push: its "detection" is the runaway, not the push.
            detected_at = push.onset_s + (push.delay_ms or 0.0) / 1e3
            diverged = trace.diverged_at_s is not None and trace.diverged_at_s <= detected_at + 0.1
            if diverged:
                delay, ratio = "diverged", "-"
            isolated = "-" if push.isolated_link is None else f"link {push.isolated_link}"
            if push.isolation_correct:
                isolated += " (right)"
            error = (
                "-" if push.force_estimate_error_isolated_N is None else f"{push.force_estimate_error_isolated_N:.2f}"
            )
            if diverged:
                isolated = error = "-"
            rows.append(
                f"| {robot} | {label} | {name} | {push.point} (link {push.link}) | {delay} | "
                f"{'-' if theory is None else f'{theory:.1f}'} | {ratio} | {isolated} | {error} | "
                f"{m.false_alarms.count} |"
            )
    return rows


def default_robots() -> list[str]:
    """The paper's arm, the 7-joint chain, and the real arms when example-robot-data is installed."""
    return ["arm3r", "chain7", *(list(DESCRIBED_ROBOTS) if robots_directory() is not None else [])]


def report(robots: list[str]) -> tuple[str, str]:
    """The results table and the cost table, as Markdown."""
    lines = [
        "| robot | condition | detector | push at | delay [ms] | theory [ms] | delay / theory | isolated | "
        "identification error [N] | false alarms |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    costs = ["| robot | joints | " + " | ".join(f"{d} [us]" for d in DETECTORS) + " |", "|---|---|---|---|---|"]
    for robot in robots:
        scenarios = builtin_scenarios(robot)
        for label, name in CONDITIONS:
            scenario = scenarios[name]
            arm = scenario.episode.arm
            episode = replace(scenario.episode, pushes=task_pushes(arm, scenario.episode.path))
            detectors = tuple(d for d in scenario.detectors if d.name in DETECTORS)
            detectors = tuple(replace(d, on_divergence="record") for d in detectors)
            result = run_episode(episode, detectors)
            lines += _rows(robot, label, result)
            if name == "paper-collision":
                cost = stage_costs(result, detectors, repeats=9)
                n = result.q.shape[1]
                cells = ("-" if cost[d] is None else f"{cost[d]:.2f}" for d in DETECTORS)
                costs.append(f"| {robot} | {n} | " + " | ".join(cells) + " |")
    return "\n".join(lines), "\n".join(costs)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", help="comma list of robots (default: every built-in one)")
    args = parser.parse_args(argv)
    robots = args.robots.split(",") if args.robots else default_robots()
    results, costs = report(robots)
    print(results)
    print()
    print(costs)


if __name__ == "__main__":
    main()
