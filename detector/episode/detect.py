"""An episode's detectors as the step loop runs them: compiled ones inside the step, Python ones after.

Every compiled detector becomes a :class:`~detector.detectors.compiled.Slot` in the typed list of its
kind (:class:`detector.episode.loop.Detectors`); the tuple of those lists has one entry per registered
compiled kind, empty where the episode has none, so one compiled step loop serves every set of detectors.
A detector whose model has the controller's geometry reads the controller's kinematics pass; detectors
on another geometry share one pass per geometry (:class:`~detector.episode.loop.Geometry`). A detector
written in Python runs over each chunk's samples after the chunk (:meth:`Outputs.run_python`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache

import numba
import numpy as np
from numba import typed

from detector.detectors import KINDS, BuildContext, CompiledDetector, Detector
from detector.detectors.compiled import ModelArrays, Output, Slot, model_arrays
from detector.detectors.detector import fill_stopped
from detector.episode.loop import Detectors, Geometry, LoopState, Stream
from detector.exceptions import DivergenceError, InvalidParameterError
from detector.model import kernels
from detector.model.dynamics import AnalyticModel
from detector.robot.arm import ArmParams

__all__ = [
    "Outputs",
    "PYTHON_BLOCK",
    "build_outputs",
    "output",
    "slot_type",
    "empty_list",
    "empty_geometries",
    "loop_detectors",
    "check_slot",
    "append",
    "collect_divergences",
    "run_python",
    "first_alarm",
]

PYTHON_BLOCK = 500
"""Samples a Python detector takes per call between progress reports."""


@cache
def _prototype_model() -> AnalyticModel:
    return AnalyticModel(ArmParams())


@cache
def _prototype(kind_name: str) -> Slot:
    """A slot of ``kind_name``, of a detector of that kind at its default settings: what fixes the type its
    typed list holds (the types of a kind's Settings and State do not depend on n)."""
    kind = KINDS[kind_name]
    model = _prototype_model()
    det = kind.detector.build(model, 0.001, kind.config(), BuildContext("prototype", np.full(3, 2.0)))
    return det.slot(output(det.width, 1, 1, np.full(det.width, 2.0)), 1, False)


@cache
def slot_type(kind_name: str) -> numba.types.Type:
    """The numba type of a slot of ``kind_name``."""
    return numba.typeof(_prototype(kind_name))


def empty_list(kind_name: str) -> typed.List:
    """An empty typed list of slots of ``kind_name``."""
    return _emptied(_prototype(kind_name))


@cache
def _prototype_geometry() -> Geometry:
    a = model_arrays(_prototype_model())
    return Geometry(a.kinematics, a.rot, a.org, a.chain)


def empty_geometries() -> typed.List:
    """An empty typed list of :class:`Geometry`."""
    return _emptied(_prototype_geometry())


def loop_detectors(geometries: typed.List, lists: dict[str, typed.List]) -> Detectors:
    """The loop's :class:`Detectors` of these geometries and typed lists of slots (one per compiled kind,
    in the registry's order), each list ending with the pad the loop never steps (a prototype)."""
    append(geometries, _prototype_geometry())
    for name, items in lists.items():
        append(items, _prototype(name))
    return Detectors(geometries, tuple(lists.values()))


# The typed lists are made and grown in compiled code, which numba caches: from Python, every process
# would compile a typed list's methods for the slots' types again (4 s).
@kernels.counted
def _emptied(prototype):
    items = typed.List()
    items.append(prototype)
    items.pop()
    return items


@kernels.counted
def append(items, item):
    """``items.append(item)`` (compiled, cached)."""
    items.append(item)


def output(width: int, samples: int, parameters: int | tuple[int, int], thresholds: np.ndarray) -> Output:
    rows, cols = parameters if isinstance(parameters, tuple) else (0, 1)
    return Output(
        residual=np.zeros((samples, width)),
        adapting=np.zeros(samples, dtype=np.bool_),
        parameters=np.zeros((rows, cols)),
        thresholds=np.ascontiguousarray(thresholds, dtype=float),
        alarm=np.array([0, -1, 0], dtype=np.int64),
        stopped=np.array([-1, -1], dtype=np.int64),
        value=np.zeros(1),
    )


def _same_geometry(a: kernels.Kinematics, b: kernels.Kinematics) -> bool:
    return all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


@dataclass
class Outputs:
    """What every detector of an episode writes, and the loop's view of the compiled ones.

    Attributes:
        residuals, adapting, parameters: per detector, in the episode's order (M x width, M, P x c or None).
        loop: the compiled detectors as :func:`detector.episode.loop.run_chunk` takes them.
        slots: per detector, its :class:`Output` if it is compiled, else None (it runs in Python).
        diverged: per detector, ``(time [s], message)`` once it diverged.
    """

    residuals: list[np.ndarray]
    adapting: list[np.ndarray]
    parameters: list[np.ndarray | None]
    loop: Detectors
    slots: list[Output | None]
    diverged: list[tuple[float, str] | None] = field(default_factory=list)


def build_outputs(plan: object, st: LoopState) -> Outputs:
    """The outputs of ``plan``'s detectors and the loop's slots for its compiled ones; those on the
    controller's geometry read the controller's kinematics pass in ``st``."""
    geometries = empty_geometries()
    shared: list[ModelArrays] = []
    lists = {name: empty_list(name) for name, kind in KINDS.items() if kind.compiled}
    out = Outputs([], [], [], Detectors(geometries, ()), [], [])
    controller = plan.controller_model.kinematics  # type: ignore[attr-defined]
    for spec, det, thresholds in zip(plan.specs, plan.detectors, plan.thresholds, strict=True):  # type: ignore[attr-defined]
        c = det.model.base.size if det.parameters is not None else 0
        o = output(det.width, plan.n_det, (plan.n_param_log, c) if c else 0, thresholds)  # type: ignore[attr-defined]
        out.residuals.append(o.residual)
        out.adapting.append(o.adapting)
        out.parameters.append(o.parameters if c else None)
        out.diverged.append(None)
        if not isinstance(det, CompiledDetector) or spec.kind not in lists:
            out.slots.append(None)
            continue
        arrays = _arrays_on(det.arrays, controller, st, shared, geometries)
        slot = det.slot(o, plan.log_every, spec.on_divergence == "stop", arrays)  # type: ignore[attr-defined]
        check_slot(spec.name, spec.kind, slot)
        append(lists[spec.kind], slot)
        out.slots.append(o)
    out.loop = loop_detectors(geometries, lists)
    return out


def check_slot(name: str, kind_name: str, slot: Slot) -> None:
    """Refuse, in one line naming detector ``name``, a slot whose types are not those of its kind's
    typed list (a user's ``build`` that made, say, an int array where its defaults make a float one)."""
    found, expected = numba.typeof(slot), slot_type(kind_name)
    if found != expected:
        raise InvalidParameterError(
            f"detector {name!r}: its settings or state are not of the types of its kind's defaults "
            f"({_first_difference(found, expected)}): build them with the same dtypes "
            "(float64 arrays, float, int, bool)"
        )


def _first_difference(found: numba.types.Type, expected: numba.types.Type) -> str:
    """The first field of a slot whose type differs from the kind's: ``settings.k is int32[:]``."""
    for part in ("settings", "state", "arrays"):
        have, want = getattr(found, "types", ()), getattr(expected, "types", ())
        index = Slot._fields.index(part)
        if index < len(have) and have[index] != want[index]:
            fields = getattr(have[index], "fields", ())
            for name, a, b in zip(fields, have[index].types, want[index].types, strict=False):
                if a != b:
                    return f"{part}.{name} is {a}, not {b}"
            return f"{part} is {have[index]}"
    return f"{found}"


def _arrays_on(
    arrays: ModelArrays, controller: kernels.Kinematics, st: LoopState, shared: list[ModelArrays], geometries: list
) -> ModelArrays:
    """A detector's model arrays with the kinematics pass of its geometry: the controller's (in ``st``), one
    already shared by another detector, or a new geometry of the loop."""
    if _same_geometry(arrays.kinematics, controller):
        return arrays._replace(rot=st.rot, org=st.org, chain=st.chain)
    for other in shared:
        if _same_geometry(arrays.kinematics, other.kinematics):
            return arrays._replace(rot=other.rot, org=other.org, chain=other.chain)
    shared.append(arrays)
    append(geometries, Geometry(arrays.kinematics, arrays.rot, arrays.org, arrays.chain))
    return arrays


def collect_divergences(plan: object, out: Outputs, samples: int) -> None:
    """After the loop: each compiled detector's divergence, told to the detector and kept in ``out``; every
    compiled detector has taken ``samples`` samples (up to its divergence)."""
    for j, (det, o) in enumerate(zip(plan.detectors, out.slots, strict=True)):  # type: ignore[attr-defined]
        if o is None:
            continue
        if o.stopped[0] < 0:
            det.samples = samples
            continue
        if out.diverged[j] is None:
            g = int(o.stopped[0])
            d = det.stopped_at(g, 0, int(o.stopped[1]), float(o.value[0]))
            out.diverged[j] = (d.time_s, d.message)
            # From its divergence on, the loop skips it: NaN residuals and X_hat rows, not adapting.
            parameters = out.parameters[j]
            fill_stopped(o.residual, o.adapting, parameters, g, -(-g // plan.log_every))  # type: ignore[attr-defined]


def run_python(
    plan: object, out: Outputs, stream: Stream, i0: int, m: int, progress: Callable[[int], None] | None = None
) -> None:
    """The detectors written in Python over the chunk's m samples (global indices ``i0 ..``), in blocks of
    :data:`PYTHON_BLOCK` with ``progress(samples done)`` after each."""
    python = [j for j, o in enumerate(out.slots) if o is None]
    for b0 in range(0, m, PYTHON_BLOCK):
        b1 = min(m, b0 + PYTHON_BLOCK)
        for j in python:
            _run_python_block(plan, out, j, stream, i0 + b0, slice(b0, b1))
        if progress is not None and python:
            progress(b1)


def _run_python_block(plan: object, out: Outputs, j: int, stream: Stream, start: int, rows: slice) -> None:
    det: Detector = plan.detectors[j]  # type: ignore[attr-defined]
    spec = plan.specs[j]  # type: ignore[attr-defined]
    m = rows.stop - rows.start
    x = out.parameters[j]
    first = -(-start // plan.log_every)  # type: ignore[attr-defined]
    params = x[first : first + det.logged_rows(m, plan.log_every)] if x is not None else None  # type: ignore[attr-defined]
    dest = slice(start, start + m)
    q, qd, tau = stream.q[rows], stream.qd[rows], stream.tau[rows]
    result = det.run(q, qd, tau, out.residuals[j][dest], out.adapting[j][dest], params, plan.log_every)  # type: ignore[attr-defined]
    if result is not None and out.diverged[j] is None:
        if spec.on_divergence == "stop":
            raise DivergenceError(result.message)
        out.diverged[j] = (result.time_s, result.message)


def first_alarm(o: Output | None, dt_s: float) -> float | None:
    """When a compiled detector's loop alarm first rang [s] (None: never, or not compiled)."""
    if o is None or o.alarm[1] < 0:
        return None
    return float(o.alarm[1]) * dt_s
