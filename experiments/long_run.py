"""A long contact-free run: false alarms per hour with a wrong model and sensor noise.

Run from the repository root:  ``.venv/bin/python experiments/long_run.py [--hours 1]``

The paper's path repeated for ``--hours`` of simulated time without contact, every detector's model
+30 % off (``--model-error``) and the default sensor noise (``detector.sim.sensors.DEFAULT_NOISE``). For each
detector it reports when it was armed (``never``: it never settled, and none of its alarms is then
counted as false), the false alarms after arming, when the last one began, and how many began after the first
minute (the adaptive residual identifies the model over its first laps: the first part of the path does
not excite every direction); then the same conditions with the paper's pushes, to show that the
detectors that stay quiet still catch them. Logs keep every 100th physics step (residuals and alarms
every sample), so an hour needs about half a gigabyte.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace

from detector.detectors import PaperConfig
from detector.episode.run import DetectorSpec, EpisodeConfig, run_episode
from detector.io.scenario import with_model_error
from detector.robot.arm import ArmParams
from detector.sim.sensors import DEFAULT_NOISE


def detectors(model_error: float) -> list[DetectorSpec]:
    arm = with_model_error(ArmParams(), model_error)
    return [
        DetectorSpec("momentum", arm=arm),
        DetectorSpec("paper", arm=arm, on_divergence="record"),
        DetectorSpec(
            "paper",
            PaperConfig(k=20.0, lambda1=150.0, lambda2=110.0),
            arm=arm,
            name="paper-tuned",
            on_divergence="record",
        ),
        DetectorSpec("adaptive", arm=arm, on_divergence="record"),
    ]


def long_run(hours: float, model_error: float = 0.3) -> dict[str, dict[str, float]]:
    """False alarms of each detector over ``hours`` of contact-free motion; returns them by detector."""
    cfg = EpisodeConfig(duration_s=hours * 3600.0, pushes=(), sensors=DEFAULT_NOISE, log_every=100)
    result = run_episode(cfg, detectors(model_error))
    out = {}
    for name, trace in result.detectors.items():
        m = trace.metrics
        times = m.false_alarms.times_s
        out[name] = {
            "false_alarms": m.false_alarms.count,
            "per_hour": m.false_alarms.count / hours,
            "time_in_alarm_s": m.false_alarms.total_time_s,
            "last_false_alarm_s": max(times) if times else None,
            "after_first_minute": sum(t > 60.0 for t in times),
            "diverged_at_s": trace.diverged_at_s,
            # Alarms before arming are not false alarms (detector/evaluation/arming.py).
            "armed_at_s": m.armed_at_s,
            "unarmed_time_s": m.unarmed_alarms.total_time_s,
        }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hours", type=float, default=1.0, help="simulated time [h] (default 1)")
    parser.add_argument("--model-error", type=float, default=0.3, help="detectors' model error (default 0.3)")
    args = parser.parse_args()
    start = time.perf_counter()
    rows = long_run(args.hours, args.model_error)
    wall = time.perf_counter() - start
    print(f"({wall:.0f} s wall time)", file=sys.stderr)
    print(f"{args.hours:g} h contact-free, model {args.model_error:+.0%}, default sensor noise:\n")
    print(
        "| detector | armed at [s] | false alarms after arming | per hour | time in alarm [s] | "
        "last one began at [s] | after the first minute | in alarm before arming [s] |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for name, r in rows.items():
        if r["diverged_at_s"] is not None:
            print(f"| {name} | - | diverged at {r['diverged_at_s']:.1f} s | | | | | |")
            continue
        armed = "never" if r["armed_at_s"] is None else f"{r['armed_at_s']:.2f}"
        last = "-" if r["last_false_alarm_s"] is None else f"{r['last_false_alarm_s']:.1f}"
        print(
            f"| {name} | {armed} | {r['false_alarms']} | {r['per_hour']:.1f} | {r['time_in_alarm_s']:.1f} | {last} | "
            f"{r['after_first_minute']} | {r['unarmed_time_s']:.1f} |"
        )
    pushes = run_episode(replace(EpisodeConfig(), sensors=DEFAULT_NOISE), detectors(args.model_error))
    print("\nThe paper's pushes in the same conditions (40 s):\n")
    print("| detector | push 1 | push 2 |")
    print("|---|---|---|")
    for name, trace in pushes.detectors.items():
        cells = [
            "missed" if not p.detected else ("in alarm already" if p.alarm_at_onset else f"{p.delay_ms:.0f} ms")
            for p in trace.metrics.pushes
        ]
        if trace.diverged_at_s is not None:
            cells = [f"diverged at {trace.diverged_at_s:.1f} s"] * 2
        print(f"| {name} | {cells[0]} | {cells[1]} |")


if __name__ == "__main__":
    main()
