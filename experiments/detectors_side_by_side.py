"""The three detectors side by side on the paper's motion and pushes, through the Python API.

Run from the repository root:  ``.venv/bin/python experiments/detectors_side_by_side.py [--model-error 0.3]``

One episode (40 s, 1 kHz, the paper's controller and pushes); the detectors are passive, so all three
watch the same simulated motion. With ``--model-error E`` every detector's nominal link masses, centres of
mass and inertias are scaled by (1 + E) while the simulated arm stays the paper's.
"""

from __future__ import annotations

import argparse

import numpy as np

from detector import ArmParams
from detector.episode import DetectorSpec, EpisodeConfig, run_episode
from detector.metrics import push_windows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model-error", type=float, default=0.0, help="fractional error of the detectors' model")
    parser.add_argument("--duration", type=float, default=40.0, help="simulated time [s] (default 40)")
    args = parser.parse_args()
    e = args.model_error
    nominal = ArmParams(mass_scale=(1 + e,) * 3, com_scale=(1 + e,) * 3, inertia_scale=(1 + e,) * 3)
    specs = [DetectorSpec(kind, arm=nominal) for kind in ("momentum", "paper", "adaptive")]
    res = run_episode(EpisodeConfig(duration_s=args.duration), specs)
    free = ~push_windows(res.t, res.config.pushes, res.config.settle_s)
    track = np.abs(res.q - res.q_des)[free].max()
    print(f"model error {e:+.0%}, {args.duration:g} s, wall time {res.wall_time_s:.1f} s")
    print(f"tracking: max |q - q_d| outside the push windows (push + {res.config.settle_s:g} s) = {track:.2e} rad")
    print()
    columns = ["detector", "contact-free max abs r [N m]", "false alarms", "push", "detected", "delay [ms]"]
    print("| " + " | ".join([*columns, "joints", "peaks [N m]"]) + " |")
    print("|---|---|---|---|---|---|---|---|")
    for name, trace in res.detectors.items():
        m = trace.metrics
        env = ", ".join(f"{v:.3g}" for v in m.contact_free_max_abs_residual)
        for i, p in enumerate(m.pushes):
            delay = f"{p.delay_ms:.0f}" if p.delay_ms is not None else "-"
            if p.alarm_at_onset:
                delay += " (in alarm already)"
            peaks = ", ".join(f"{v:+.2f}" for v in p.peak_residual)
            head = f"| {name} | {env} | {m.false_alarms.count} |" if i == 0 else "| | | |"
            joints = ",".join(map(str, p.joints)) or "-"
            print(f"{head} {i + 1} | {'yes' if p.detected else 'no'} | {delay} | {joints} | {peaks} |")


if __name__ == "__main__":
    main()
