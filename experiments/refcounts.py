"""The share of an episode spent in numba's reference counts (``NRT_incref``, ``NRT_decref``).

Run from the repository root:  ``.venv/bin/python experiments/refcounts.py [--robot NAME] [--duration S]``

It runs the robot's ``paper-collision`` episode once to load (or compile) the step loop, then attaches
Linux ``perf record`` to this process for a second episode of ``--duration`` seconds (default 200,
without recording or figures) and prints the share of perf's samples that fell in the two functions
numba's runtime calls at every reference taken to or released from an array. Their addresses come from
numba's own runtime library in this process, so the samples are attributed without symbols for the
compiled code. Needs ``perf`` on the ``PATH`` and the right to attach to a process of one's own.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import replace

from numba.core.runtime import nrt

from detector.cli.process import handle_termination
from detector.episode.run import run_episode
from detector.exceptions import TestbedError
from detector.io.scenario import builtin_scenarios

FUNCTIONS = ("NRT_incref", "NRT_decref")
FUNCTION_BYTES = 16
"""Each of the two is a load, an atomic add and a return, well within 16 bytes of its entry."""


def _addresses() -> list[int]:
    return [nrt.rtsys.library.get_pointer_to_function(name) for name in FUNCTIONS]


def _share(data: str, addresses: list[int]) -> float:
    """Percent of the samples in the two functions."""
    done = subprocess.run(["perf", "report", "-i", data, "--sort", "symbol", "--stdio"], capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"refcounts: perf recorded nothing ({(done.stderr.strip().splitlines() or ['no output'])[-1]})")
    report = done.stdout
    inside = 0.0
    for line in report.splitlines():
        fields = line.split()
        if not fields or not fields[0].endswith("%"):
            continue
        address = next((int(f, 16) for f in fields if f.startswith("0x")), None)
        if address is not None and any(a <= address < a + FUNCTION_BYTES for a in addresses):
            inside += float(fields[0].rstrip("%"))
    return inside


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="arm3r", help="a built-in robot (default arm3r)")
    parser.add_argument("--duration", type=float, default=200.0, help="simulated seconds profiled (default 200)")
    args = parser.parse_args(argv)
    handle_termination()  # SIGTERM cleans up like Ctrl-C: perf stopped, its data removed
    if shutil.which("perf") is None:
        sys.exit("refcounts: Linux `perf` is not on the PATH")
    scenario = builtin_scenarios(args.robot)["paper-collision"]
    run_episode(replace(scenario.episode, duration_s=1.0, pushes=()), scenario.detectors)
    if not args.duration > 0:
        sys.exit(f"refcounts: --duration must be a positive number of seconds, got {args.duration}")
    # The scenario's pushes that end within the episode, as the episode requires.
    pushes = tuple(p for p in scenario.episode.pushes if p.onset_s + p.duration_s <= args.duration)
    episode = replace(scenario.episode, duration_s=args.duration, pushes=pushes)
    addresses = _addresses()
    with tempfile.TemporaryDirectory() as tmp:
        data = os.path.join(tmp, "perf.data")
        perf = subprocess.Popen(["perf", "record", "-q", "-o", data, "-p", str(os.getpid())])
        try:
            time.sleep(1.0)  # perf attaches asynchronously
            run_episode(episode, scenario.detectors)
        finally:
            perf.send_signal(signal.SIGINT)
            perf.wait()
        inside = _share(data, addresses)
    print(
        f"{args.robot}, paper-collision, {args.duration:g} s: NRT_incref and NRT_decref {inside:.1f} % of "
        f"perf's samples in the episode"
    )


if __name__ == "__main__":
    try:
        main()
    except KeyboardInterrupt:
        sys.exit("refcounts: interrupted")
    except TestbedError as error:  # what the user wrote, told in one line
        sys.exit(f"refcounts: {error}")
