"""The detectors inside the step loop compute what the same detectors compute outside it.

Each built-in scenario named below runs with a recording Python detector beside its compiled ones; the
recorder keeps the samples (q, qd, tau) the loop gave every detector. A fresh copy of each compiled
detector then takes those samples in one block (:meth:`Detector.run`, the way the detectors ran after each
chunk before they moved into the step), and its residuals, adaptation flags and logged parameters must
equal the in-loop ones: the same equations on the same numbers, so to round-off (1e-12 N m).
"""

from __future__ import annotations

import sys
import uuid
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from detector.detectors.compiled import CompiledDetector
from detector.detectors.python import PythonConfig
from detector.episode.run import run_episode
from detector.episode.spec import DetectorSpec, build_detector
from detector.io.scenario.builtin import builtin_scenarios
from detector.sim.simulator import Simulator

pytestmark = pytest.mark.slow

RECORDER = """
import numpy as np

SAMPLES = []


class Recorder:
    def __init__(self, model, dt_s):
        self.n = model.n

    def update(self, q, qd, tau):
        SAMPLES.append(np.concatenate([q, qd, tau]))
        return np.zeros(self.n)
"""


def _recorded(tmp_path: Path, robot: str, scenario: str):
    """The scenario's result and the samples its detectors saw, (M, 3n)."""
    module = f"recorder_{uuid.uuid4().hex}"
    (tmp_path / f"{module}.py").write_text(RECORDER, encoding="utf-8")
    base = builtin_scenarios(robot)[scenario]
    config = PythonConfig(target=f"{module}:Recorder", search_path=(str(tmp_path),))
    recorder = DetectorSpec(kind="python", name="recorder", config=config, arm=base.episode.arm)
    episode = replace(base.episode, log_every=1)
    result = run_episode(episode, [*base.detectors, recorder])
    samples = np.array(sys.modules.pop(module).SAMPLES)
    return episode, base.detectors, result, samples


def _replayed(spec: DetectorSpec, episode, samples: np.ndarray, log_every: int):
    """The detector of ``spec`` on the recorded samples in one block: residual, adapting, parameters."""
    dt = Simulator(episode.arm).dt_s * episode.detector_decimation
    det = build_detector(spec, dt, episode.changes.announcements())
    assert isinstance(det, CompiledDetector)
    n = samples.shape[1] // 3
    q, qd, tau = (np.ascontiguousarray(samples[:, i * n : (i + 1) * n]) for i in range(3))
    m = samples.shape[0]
    residual, adapting = np.zeros((m, det.width)), np.zeros(m, dtype=bool)
    rows = (m + log_every - 1) // log_every
    parameters = np.zeros((rows, det.n_parameters)) if det.n_parameters else None
    det.run(q, qd, tau, residual, adapting, parameters, log_every)
    return residual, adapting, parameters


@pytest.mark.parametrize("robot", ["arm3r", "panda"])
@pytest.mark.parametrize("scenario", ["paper-collision", "all-at-once", "payload-announced"])
def test_in_loop_residuals_equal_the_block_replay(tmp_path: Path, robot: str, scenario: str) -> None:
    episode, specs, result, samples = _recorded(tmp_path, robot, scenario)
    assert samples.shape[0] == result.detectors["recorder"].t.shape[0]
    for spec in specs:
        trace = result.detectors[spec.name]
        residual, adapting, parameters = _replayed(spec, episode, samples, episode.log_every)
        assert np.isfinite(trace.residual).all(), spec.name
        np.testing.assert_allclose(trace.residual, residual, rtol=0, atol=1e-12, err_msg=spec.name)
        assert np.array_equal(trace.adapting, adapting), spec.name
        if parameters is not None:
            np.testing.assert_allclose(trace.parameters, parameters, rtol=0, atol=1e-12, err_msg=spec.name)
    adaptive = result.detectors["adaptive"]
    assert adaptive.adapting.any() and not adaptive.adapting.all()  # the flags carry information


def test_more_detectors_of_a_kind_than_the_loop_binds_and_other_geometries(tmp_path: Path) -> None:
    """Six momentum observers (more than the loop binds per chunk: the rest are taken from their list at
    every sample), two of them on a model whose link lengths are wrong (a geometry of their own, shared),
    each equal to its block replay."""
    from detector.detectors.momentum import MomentumConfig
    from detector.episode import loop
    from detector.robot.arm import ArmParams

    wrong = ArmParams(dh_a=(0.0, 0.52, 0.39), dh_d=(0.49, 0.0, 0.0))
    specs = [
        DetectorSpec(
            kind="momentum",
            name=f"m{i}",
            config=MomentumConfig(k=10.0 * (i + 1)),
            arm=wrong if i in (2, 5) else ArmParams(),
        )
        for i in range(loop.BOUND + 2)
    ]
    module = f"recorder_{uuid.uuid4().hex}"
    (tmp_path / f"{module}.py").write_text(RECORDER, encoding="utf-8")
    config = PythonConfig(target=f"{module}:Recorder", search_path=(str(tmp_path),))
    base = builtin_scenarios()["paper-collision"]
    episode = replace(base.episode, duration_s=6.0, pushes=base.episode.pushes[:1], log_every=1)
    result = run_episode(episode, [*specs, DetectorSpec(kind="python", name="recorder", config=config)])
    samples = np.array(sys.modules.pop(module).SAMPLES)
    for spec in specs:
        residual, _, _ = _replayed(spec, episode, samples, 1)
        np.testing.assert_allclose(
            result.detectors[spec.name].residual, residual, rtol=0, atol=1e-12, err_msg=spec.name
        )
    # The wrong geometry matters: the same gain on the right one gives another residual.
    assert np.abs(result.detectors["m2"].residual).max() > 0.1
