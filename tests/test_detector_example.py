"""The complete detector of docs/detectors.md ("Adding a detector") registers and runs, as written.

The block is saved as the module it names and run in a fresh interpreter with a cache directory of its
own, seeded with what the package has compiled so far (so a user's first run, compiling the loop with
their detector in it, is what is tested): registered from outside the package, it runs inside the step
loop beside the built-in detectors on the paper's episode, and its scalar residual follows its theory,
``sigma_dot = K_E (qd^T tau_ext - sigma)``, the power of the true external torque filtered at K_E.

Runs with and without it then load their compiled loops from the same cache (neither evicts the other,
whichever order the modules are imported in); that an edit of the detector recompiles the loop is held
by test_loop's test of the cache key (here it would cost another compile of the loop).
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


# A short paper-collision episode, with the example detector if asked to (imported after the package's
# step loop, the other order from CHECK's); prints the step loop's numba cache misses and its peak residual.
SHORT = """
import json, sys
from detector.episode import loop
from detector.episode.run import run_episode
from detector.episode.spec import DetectorSpec
from detector.io.scenario.builtin import builtin_scenarios

scenario = builtin_scenarios("arm3r")["paper-collision"]
extra = []
if sys.argv[1:] == ["energy"]:
    import energy_example  # noqa: F401
    extra = [DetectorSpec(kind="energy-example", thresholds=(1.0,))]
result = run_episode(scenario.episode.shortened(5.0), [*scenario.detectors, *extra])
peak = float(abs(result.detectors["energy-example"].residual).max()) if extra else 0.0
json.dump({"misses": sum(loop.run_chunk.stats.cache_misses.values()), "peak": peak}, sys.stdout)
"""


def _python(code: str, cwd: Path, cache: Path, *args: str) -> dict:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "PYTHONPATH": str(cwd)}
    done = subprocess.run(
        [sys.executable, "-c", code, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=900
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout)


def _example(tmp_path: Path) -> None:
    found = BLOCK.findall((REPO / "docs" / "detectors.md").read_text(encoding="utf-8"))
    assert [name for name, _ in found] == ["energy_example.py"]
    name, source = found[0]
    (tmp_path / name).write_text(source, encoding="utf-8")


def test_the_documented_energy_residual_runs_in_the_loop_and_follows_its_theory(
    tmp_path: Path, seeded_numba_cache: Path
) -> None:
    _example(tmp_path)
    _python(SHORT, tmp_path, seeded_numba_cache)  # the package's own loop (compiled if not seeded)
    out = _python(CHECK, tmp_path, seeded_numba_cache)
    assert out["shape"][1] == 1 and out["unit"] == "W"
    assert out["peak"] > 5.0  # the pushes do work: a theory worth comparing with
    assert out["error"] < 0.02 * out["peak"], out
    assert all(out["detected"]), out
    # The alarm reached the loop at its step, during the first push.
    assert out["onset_s"][0] <= out["first_alarm_s"] < out["onset_s"][0] + 0.2, out

    # Neither loop evicted the other, and the import order does not matter.
    assert _python(SHORT, tmp_path, seeded_numba_cache)["misses"] == 0, "the run without it recompiled"
    again = _python(SHORT, tmp_path, seeded_numba_cache, "energy")
    assert again["misses"] == 0, "the run with it recompiled"
    assert again["peak"] > 5.0
