r"""The machinery every compiled detector shares: its model's arrays, its per-sample ``step``, one runner.

A compiled detector is one module (:mod:`.momentum` is the shortest) holding

- its config, a frozen dataclass of what a user sets (units in the docstring);
- ``Settings``, a NamedTuple of its constants, and ``State``, a NamedTuple of the arrays it carries;
- its ``step``, compiled with :data:`detector.model.kernels.inline`, equations in its docstring::

      step(model, settings, state, g, q, qd, tau, r) -> (adapting, bad, value)

  for the sample of global index ``g`` (0 for the detector's first) with the sensed q [rad], qd [rad/s]
  and applied tau [N m] (1-D, n each). On entry ``model.chain`` holds the kinematics pass
  (:func:`detector.model.kernels.chain`) at (q, qd); the step writes its residual into ``r`` (its
  :attr:`CompiledDetector.width` entries: n joint torques or one number) and returns whether it adapted
  its parameters, and ``bad >= 0`` with the offending entry's ``value`` when they diverged (-1 and 0.0
  otherwise);
- a :class:`CompiledDetector` subclass that builds ``Settings`` and ``State`` from the config and a model,
  and names them and its step in ``Settings``, ``State`` and ``step``.

:func:`detector_step` dispatches on the type of ``settings`` to the step of its kind, at compile time, for
the block runner (:func:`run_block`, behind :meth:`Detector.run` and :meth:`Detector.update`); the step
loop (:mod:`detector.episode.loop`) writes out one loop per kind with that kind's step inlined in it. One
implementation of each detector, wherever it runs.

The kinematics pass is not the step's: the runner computes it once per sample, and the step loop once
per step and model geometry for the controller and every detector on that geometry
(:class:`detector.episode.loop.Shared`), which is why a step reads ``model.chain`` and never writes it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
from numba.extending import overload

from detector.detectors.detector import Detector, Divergence, _check_block, fill_stopped, logged_rows
from detector.exceptions import DivergenceError, InvalidParameterError
from detector.model import kernels
from detector.model.dynamics import AnalyticModel

__all__ = [
    "ModelArrays",
    "model_arrays",
    "Output",
    "Slot",
    "CompiledDetector",
    "detector_step",
    "estimate",
    "run_block",
    "register_step",
    "STEPS",
]


class ModelArrays(NamedTuple):
    """A detector's nominal model as the arrays its compiled step reads, and its kinematics pass.

    Attributes:
        kinematics: the chain's geometry (:class:`detector.model.kernels.Kinematics`).
        standard: the 13 n standard parameters pi (``AnalyticModel.standard_parameters()``).
        columns: the base parameters' columns of the standard regressors (int64), in the order of X.
        support, count, rows: where the regressors can be non-zero at those columns
            (:func:`detector.model.kernels.regressor_support`): row j at ``columns[support[j, :count[j]]]``,
            column b in rows ``rows[b, 0] .. rows[b, 1]``.
        rot, org, chain: the kinematics pass at the current sample (n x 3 x 3, n x 3, n x (2n+2) x 6),
            written by whoever runs the step (shared, in the step loop, by every user of the geometry).
    """

    kinematics: kernels.Kinematics
    standard: np.ndarray
    columns: np.ndarray
    support: np.ndarray
    count: np.ndarray
    rows: np.ndarray
    rot: np.ndarray
    org: np.ndarray
    chain: np.ndarray


def model_arrays(model: AnalyticModel) -> ModelArrays:
    """The :class:`ModelArrays` of a model (copies: the detector's model cannot change under it)."""
    n = model.n
    kin = model.kinematics
    columns = np.array(model.base.columns, dtype=np.int64)
    support, count, rows = kernels.regressor_support(n, columns)
    return ModelArrays(
        kinematics=kernels.Kinematics(*(np.ascontiguousarray(a, dtype=float).copy() for a in kin)),
        standard=np.ascontiguousarray(model.standard_parameters(), dtype=float),
        columns=columns,
        support=support,
        count=count,
        rows=rows,
        rot=np.zeros((n, 3, 3)),
        org=np.zeros((n, 3)),
        chain=np.zeros((n, kernels.chain_rows(n), 6)),
    )


class Output(NamedTuple):
    """Where the step loop writes what one detector makes of the episode, one row per sample.

    Attributes:
        residual: (M, width) r of every sample (NaN from a divergence on).
        adapting: (M,) bool, whether the sample adapted the parameters.
        parameters: (P, c) X_hat after every sample whose index is a multiple of ``log_every``
            ((0, 1): not logged).
        thresholds: (width,) the fixed thresholds T the loop's alarm compares ``|r|`` with.
        alarm: int64 [in alarm at the last sample (0/1), first sample in alarm (-1: none), samples in alarm].
        stopped: int64 [sample the parameters diverged at (-1: running), offending parameter].
        value: (1,) the offending parameter's value.
    """

    residual: np.ndarray
    adapting: np.ndarray
    parameters: np.ndarray
    thresholds: np.ndarray
    alarm: np.ndarray
    stopped: np.ndarray
    value: np.ndarray


class Slot(NamedTuple):
    """One compiled detector as the step loop runs it: model arrays, constants, state and output.

    ``stop_episode``: a divergence stops the episode (``on_divergence = "stop"``) rather than the detector.
    """

    model: ModelArrays
    settings: Any
    state: Any
    out: Output
    log_every: int
    stop_episode: bool


STEPS: dict[type, Callable[..., tuple[bool, int, float]]] = {}
"""Each compiled detector's step, by its ``Settings`` class (:func:`register_step`)."""


def register_step(settings_cls: type, step: Callable[..., tuple[bool, int, float]]) -> None:
    """Make ``step`` the one :func:`detector_step` calls for settings of ``settings_cls``."""
    STEPS[settings_cls] = step


def detector_step(model, settings, state, g, q, qd, tau, r):
    """The step of the detector whose settings these are (compiled code only; module docstring)."""
    raise NotImplementedError("detector_step runs in compiled code only")


@overload(detector_step, jit_options={"cache": True, "error_model": "numpy"})
def _detector_step(model, settings, state, g, q, qd, tau, r):
    step = STEPS.get(getattr(settings, "instance_class", None))
    if step is None:
        return None

    def impl(model, settings, state, g, q, qd, tau, r):
        return step(model, settings, state, g, q, qd, tau, r)

    return impl


def estimate(state):
    """A detector state's parameter estimate ``state.x``, or an empty array (compiled code only)."""
    raise NotImplementedError("estimate runs in compiled code only")


_NONE = np.zeros(0)


@overload(estimate, jit_options={"cache": True, "error_model": "numpy"})
def _estimate(state):
    if "x" in getattr(state, "fields", ()):
        return lambda state: state.x
    return lambda state: _NONE


@kernels.inline
def _log_row(start, i, log_every):
    """The X_hat row of block sample i (global index ``start + i``), or -1 if that sample is not logged."""
    g = start + i
    if g % log_every != 0:
        return -1
    return g // log_every - (start + log_every - 1) // log_every


@kernels.counted
def run_block(slot, start, q, qd, tau, residual, adapting, parameters):
    """The detector of ``slot`` over a block of samples (global indices ``start ..``): for each, the
    kinematics pass at (q, qd) into ``slot.model``, then its step. Returns ``(sample, parameter, value)``
    of the sample whose parameters diverged, else (-1, -1, 0.0)."""
    m = slot.model
    for i in range(q.shape[0]):
        kernels.chain(m.kinematics, q[i], qd[i], m.rot, m.org, m.chain)
        adapt, bad, value = detector_step(m, slot.settings, slot.state, start + i, q[i], qd[i], tau[i], residual[i])
        adapting[i] = adapt
        if bad >= 0:
            return i, bad, value
        row = _log_row(start, i, slot.log_every)
        if row >= 0 and parameters.shape[0] > 0:
            x = estimate(slot.state)
            for b in range(x.shape[0]):
                parameters[row, b] = x[b]
    return -1, -1, 0.0


class CompiledDetector(Detector):
    """A detector whose per-sample step is compiled (module docstring): one implementation, run by the
    step loop inside the physics step and by :meth:`run` and :meth:`update` outside it.

    A subclass sets the class attributes ``Settings`` and ``State`` (its NamedTuples) and ``step`` (its
    compiled step, registered here by ``__init_subclass__``), and, in its ``__init__``, ``self._settings``
    and ``self._state``; an adaptive one sets ``n_parameters`` (the size of X_hat, ``state.x``) and
    ``_message(t_s, index, value)``, the divergence message. ``width`` is n unless the class says 1.
    """

    Settings: type
    State: type
    step: Callable[..., tuple[bool, int, float]]
    n_parameters: int = 0

    def __init_subclass__(cls, **kwargs: object) -> None:
        super().__init_subclass__(**kwargs)
        if "step" in cls.__dict__:
            step = cls.__dict__["step"]
            register_step(cls.Settings, step.__func__ if isinstance(step, staticmethod) else step)

    @classmethod
    def build(cls, model: AnalyticModel, dt_s: float, config: object, context: Any) -> CompiledDetector:
        """One on ``model`` at ``dt_s`` [s] with ``config``; ``context``
        (:class:`detector.detectors.registry.BuildContext`) is for detectors that need more."""
        return cls(model, dt_s, config)  # type: ignore[call-arg]

    def __init__(self, model: AnalyticModel, dt_s: float) -> None:
        if not isinstance(model, AnalyticModel):
            raise InvalidParameterError(f"{type(self).__name__} needs an AnalyticModel, got {type(model).__name__}")
        super().__init__(model, dt_s)
        n = model.n
        self._arrays = model_arrays(model)
        self._q1, self._qd1, self._tau1 = (np.zeros((1, n)) for _ in range(3))
        self._r1 = np.zeros((1, self.width))
        self._a1 = np.zeros(1, dtype=np.bool_)
        self._adapting = False

    @property
    def adapting(self) -> bool:
        return self._adapting

    def _message(self, t_s: float, index: int, value: float) -> str:  # pragma: no cover - fixed detectors
        raise NotImplementedError

    def slot(self, out: Output, log_every: int, stop_episode: bool, arrays: ModelArrays | None = None) -> Slot:
        """This detector as the step loop runs it, writing into ``out``; ``arrays``: its model's arrays with
        the kinematics pass of the loop's shared geometry (default: its own)."""
        return Slot(arrays or self._arrays, self._settings, self._state, out, int(log_every), bool(stop_episode))

    @property
    def arrays(self) -> ModelArrays:
        """Its model as the compiled step reads it."""
        return self._arrays

    def stopped_at(self, sample: int, start: int, index: int, value: float) -> Divergence:
        """Record that its parameters diverged at sample ``sample`` of a block beginning at global index
        ``start`` (entry ``index`` of X_hat, of ``value``), and that it has taken the samples up to it."""
        self.samples = start + sample + 1
        self._adapting = False
        t_s = (start + sample) * self.dt_s
        name = self.model.base.names[index]
        self._divergence = Divergence(sample, t_s, index, name, value, self._message(t_s, index, value))
        return self._divergence

    def _block(self, q, qd, tau, residual, adapting, parameters, log_every) -> Divergence | None:
        start = self.samples
        log = np.zeros((0, max(self.n_parameters, 1))) if parameters is None else parameters
        slot = self.slot(_NO_OUTPUT, log_every, False)
        sample, index, value = run_block(slot, start, q, qd, tau, residual, adapting, log)
        m = q.shape[0]
        if sample < 0:
            self.samples = start + m
            if m:
                self._adapting = bool(adapting[m - 1])
            return None
        divergence = self.stopped_at(sample, start, index, value)
        fill_stopped(residual, adapting, parameters, sample, logged_rows(start, sample, log_every))
        return divergence

    def run(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        tau: np.ndarray,
        residual: np.ndarray,
        adapting: np.ndarray,
        parameters: np.ndarray | None = None,
        log_every: int = 1,
    ) -> Divergence | None:
        _check_block(self, q, qd, tau, residual, adapting, parameters, log_every)
        if self._divergence is not None:
            fill_stopped(residual, adapting, parameters, 0)
            return self._divergence
        return self._block(q, qd, tau, residual, adapting, parameters, log_every)

    run.__doc__ = Detector.run.__doc__

    def update(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        if self._divergence is not None:
            raise DivergenceError(self._divergence.message)
        self._q1[0], self._qd1[0], self._tau1[0] = q, qd, tau
        divergence = self._block(self._q1, self._qd1, self._tau1, self._r1, self._a1, None, 1)
        if divergence is not None:
            raise DivergenceError(divergence.message)
        return self._r1[0].copy()

    update.__doc__ = Detector.update.__doc__

    @property
    def parameters(self) -> np.ndarray | None:
        x = getattr(self._state, "x", None)
        return None if x is None else x.copy()


def _no_output() -> Output:
    """An :class:`Output` for the block runner, which writes into the arrays it is given instead."""
    z = np.zeros
    return Output(z((0, 1)), z(0, dtype=np.bool_), z((0, 1)), z(1), z(3, dtype=np.int64), z(2, dtype=np.int64), z(1))


_NO_OUTPUT = _no_output()
