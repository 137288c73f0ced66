"""The complete detector of docs/detectors.md ("Adding a detector") registers and runs, as written.

The block is saved as the module it names and run in a fresh interpreter with a cache directory of its
own (so a user's first run, compiling it, is what is tested): registered from outside the package, it
runs inside the step loop beside the built-in detectors on the paper's episode, and its scalar residual
follows its theory, ``sigma_dot = K_E (qd^T tau_ext - sigma)``, the power of the true external torque
filtered at K_E.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parent.parent
BLOCK = re.compile(r"```python (\w+\.py)\n(.*?)```", re.S)

CHECK = """
import json, sys
import numpy as np
import energy_example
from detector.episode.run import run_episode
from detector.episode.spec import DetectorSpec
from detector.io.scenario.builtin import builtin_scenarios

scenario = builtin_scenarios("arm3r")["paper-collision"]
energy = DetectorSpec(kind="energy-example", thresholds=(1.0,))
result = run_episode(scenario.episode, [*scenario.detectors, energy])
trace = result.detectors["energy-example"]
k, dt = 50.0, float(trace.t[1] - trace.t[0])
power = np.sum(result.qd * result.tau_ext, axis=1)
theory = np.zeros_like(power)
for i in range(1, power.size):  # the detector's discrete first-order response, on the true power
    theory[i] = theory[i - 1] + k * dt * (power[i - 1] - theory[i - 1])
json.dump({
    "shape": list(trace.residual.shape),
    "unit": trace.unit,
    "peak": float(np.max(np.abs(theory))),
    "error": float(np.max(np.abs(trace.residual[:, 0] - theory))),
    "detected": [bool(p.detected) for p in trace.metrics.pushes],
    "first_alarm_s": trace.first_alarm_s,
    "onset_s": [p.onset_s for p in trace.metrics.pushes],
}, sys.stdout)
"""


def test_the_documented_energy_residual_runs_in_the_loop_and_follows_its_theory(tmp_path: Path) -> None:
    found = BLOCK.findall((REPO / "docs" / "detectors.md").read_text(encoding="utf-8"))
    assert [name for name, _ in found] == ["energy_example.py"]
    name, source = found[0]
    (tmp_path / name).write_text(source, encoding="utf-8")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba"), "PYTHONPATH": str(tmp_path)}
    done = subprocess.run(
        [sys.executable, "-c", CHECK], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900
    )
    assert done.returncode == 0, done.stderr[-3000:]
    out = json.loads(done.stdout)
    assert out["shape"][1] == 1 and out["unit"] == "W"
    assert out["peak"] > 5.0  # the pushes do work: a theory worth comparing with
    assert out["error"] < 0.02 * out["peak"], out
    assert all(out["detected"]), out
    # The alarm reached the loop at its step, during the first push.
    assert out["onset_s"][0] <= out["first_alarm_s"] < out["onset_s"][0] + 0.2, out
