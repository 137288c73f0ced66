"""The interface every collision detector implements, and the machinery the compiled ones share.

A detector takes the sensed joint positions q [rad], velocities qd [rad/s] and the applied torque tau
[N m], one sample at a time (:meth:`Detector.update`) or a block of consecutive samples at once
(:meth:`Detector.run`), and estimates the external joint torque, ``r -> tau_ext`` [N m].

- A detector written in plain Python subclasses :class:`Detector` and implements ``update`` alone (or is
  any object with ``update(q, qd, tau)``, wrapped in :class:`PythonDetector`); the default ``run`` loops
  over ``update`` in Python, so it runs wherever the built-in detectors run, at its own speed.
- The built-in detectors derive from :class:`detector.detectors.compiled.CompiledDetector`: each module
  holds its config (a frozen dataclass), its state (a ``NamedTuple`` of numpy arrays) and its compiled
  per-sample step, which the step loop runs inside the physics step and ``run`` and ``update`` run over
  a block, so there is one implementation of each update.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

import numpy as np

from detector._validate import fail, per_joint, per_joint_vector, positive, show
from detector.exceptions import DivergenceError
from detector.model.dynamics import AnalyticModel

__all__ = [
    "Detector",
    "Divergence",
    "gain_vector",
    "joint_vector",
    "check_step",
    "logged_rows",
    "fill_stopped",
]


# ---------------------------------------------------------------- validation helpers
def _entries(owner: str, name: str, value: object) -> tuple[float, ...]:
    """A number or a sequence of numbers, as a tuple; a number gives a 1-tuple (:func:`per_joint`)."""
    checked = per_joint(owner, name, value)
    return (checked,) if isinstance(checked, float) else checked


def gain_vector(owner: str, name: str, value: float | tuple[float, ...]) -> float | tuple[float, ...]:
    """A positive gain as the user wrote it: one number (every joint, K = k I) or one per joint (K = diag(k),
    eq. 3.6). The number of joints is the model's, checked by :func:`joint_vector` when a detector is built."""
    return per_joint(owner, name, value, minimum=0.0)


def joint_vector(owner: str, name: str, value: float | tuple[float, ...], n: int) -> np.ndarray:
    """The n-vector of a per-joint setting given as one number or n numbers, each > 0."""
    return per_joint_vector(owner, name, value, n, minimum=0.0)


def first_gain(value: float | tuple[float, ...]) -> float:
    """The gain of joint 1, for messages: ``k`` itself when one number was given."""
    return float(value) if isinstance(value, int | float) else float(value[0])


def check_step(owner: str, name: str, gains: np.ndarray, dt_s: float) -> None:
    """A first-order filter ``x += k dt (u - x)`` is stable only while ``k dt < 2``: refuse the others."""
    worst = float(np.max(gains))
    if worst * dt_s >= 2.0:
        raise fail(
            owner, name, f"= {worst:g} 1/s is unstable at the detector's dt = {dt_s:g} s (needs {name} * dt < 2)"
        )


def logged_rows(start: int, m: int, log_every: int) -> int:
    """How many of the global sample indices ``start .. start + m - 1`` are multiples of ``log_every``."""
    return (start + m + log_every - 1) // log_every - (start + log_every - 1) // log_every


# ---------------------------------------------------------------- what a run reports
@dataclass(frozen=True)
class Divergence:
    """An adaptive detector's parameters left its divergence limit (or became non-finite).

    Attributes:
        sample: index of the sample within the block of the :meth:`Detector.run` call it happened in.
        time_s: the detector's time of that sample [s] (its global index times dt).
        parameter: index of the first offending entry of X_hat (-1 if the detector does not say).
        name: that base parameter's name ("" if unknown).
        value: its value [parameter units] (NaN if unknown).
        message: what to tell the user: when, which parameter, its value and what to change.
    """

    sample: int
    time_s: float
    parameter: int
    name: str
    value: float
    message: str


# ---------------------------------------------------------------- the interface
class Detector(abc.ABC):
    """A residual-based collision detector fed sensor data one sample, or one block of samples, at a time.

    A joint-torque detector's residual estimates the external joint torque, ``r -> tau_ext`` (+J^T F)
    [N m], one entry per joint; a scalar detector's (``scalar = True``, :attr:`width` 1) is one number in
    its :attr:`unit` (an energy-based residual estimates the power the contact force does [W]). It sees
    only what a real robot gives: the sensed q, qd and the torque applied by the motors, never the
    simulator's state.

    Args:
        model: the detector's own nominal model (may differ from the simulated arm); None for a detector
            that has none (its evaluation then cannot isolate or identify a contact from it).
        dt_s: the detector's sample time [s].
    """

    name: str = "detector"
    scalar: bool = False
    """Whether the residual is one number rather than one per joint."""
    unit: str = "N m"
    """The residual's unit."""

    def __init__(self, model: AnalyticModel | None, dt_s: float) -> None:
        self.model = model
        self.dt_s = positive(type(self).__name__, "dt_s", dt_s)
        self.samples = 0
        self._divergence: Divergence | None = None

    @property
    def width(self) -> int:
        """Entries of the residual: n (one per joint) unless the detector says 1 (a scalar residual)."""
        return 1 if self.scalar else (self.model.n if self.model is not None else 0)

    @property
    def time_s(self) -> float:
        """The time of the next sample [s]: ``samples * dt_s``."""
        return self.samples * self.dt_s

    @abc.abstractmethod
    def update(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Take the sample (q [rad], qd [rad/s], tau [N m]) and return the residual r: n numbers [N m], or
        one for a scalar residual (:attr:`width`, :attr:`unit`).

        Raises:
            DivergenceError: an adaptive detector's parameters ran away (then and at every later call).
        """

    def _advance(self) -> None:
        self.samples += 1

    @property
    def parameters(self) -> np.ndarray | None:
        """The current estimate X_hat of the base parameters, for adaptive detectors; None otherwise."""
        return None

    @property
    def adapting(self) -> bool:
        """Whether the last update adapted the parameters."""
        return False

    @property
    def divergence(self) -> Divergence | None:
        """The divergence that stopped this detector, or None while it runs."""
        return self._divergence

    def logged_rows(self, m: int, log_every: int = 1) -> int:
        """The rows of X_hat the next :meth:`run` of ``m`` samples writes: its size of ``parameters`` is
        ``(detector.logged_rows(m, log_every), detector.parameters.size)``."""
        return logged_rows(self.samples, m, log_every)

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
        """Take m consecutive samples and write what the detector makes of them.

        Args:
            q, qd, tau: the sensed positions [rad], velocities [rad/s] and applied torques [N m], m x n each.
            residual: m x width (n, or 1 for a scalar residual), receives r of every sample (NaN from a
                divergence on).
            adapting: m (bool or uint8), receives whether each sample adapted the parameters.
            parameters: for adaptive detectors, receives X_hat after each sample whose global index (counted
                from the detector's first sample ever) is a multiple of ``log_every``, in order, one per row:
                :meth:`logged_rows` rows of ``parameters.size`` columns (NaN from a divergence on). None: not
                logged.
            log_every: the period of the X_hat log [samples].

        Returns:
            None, or the :class:`Divergence` that stopped the detector; every later call returns the same
            record without running (and fills its outputs with NaN and False).

        This default loops over :meth:`update` in Python; the built-in detectors run a compiled loop.
        """
        m, _ = _check_block(self, q, qd, tau, residual, adapting, parameters, log_every)
        if self._divergence is not None:
            fill_stopped(residual, adapting, parameters, 0)
            return self._divergence
        row = 0
        for i in range(m):
            before = self.samples
            index = before
            try:
                residual[i] = self.update(q[i], qd[i], tau[i])
            except DivergenceError as exc:
                if self.samples == before:
                    self._advance()
                self._divergence = Divergence(i, index * self.dt_s, -1, "", float("nan"), str(exc))
                fill_stopped(residual, adapting, parameters, i, row)
                return self._divergence
            if self.samples == before:  # an update that does not count its samples itself
                self._advance()
            adapting[i] = self.adapting
            if parameters is not None and index % log_every == 0:
                x = self.parameters
                if x is not None:
                    parameters[row] = x
                row += 1
        return None


def _check_block(
    det: Detector,
    q: np.ndarray,
    qd: np.ndarray,
    tau: np.ndarray,
    residual: np.ndarray,
    adapting: np.ndarray,
    parameters: np.ndarray | None,
    log_every: int,
) -> tuple[int, int]:
    """The block's (m, n), or one line naming the array that does not fit."""
    owner = f"{type(det).__name__}.run"
    if isinstance(log_every, bool) or not isinstance(log_every, int | np.integer) or log_every < 1:
        raise fail(owner, "log_every", f"must be a whole number >= 1, got {show(log_every)}")
    if not isinstance(q, np.ndarray) or q.ndim != 2:
        raise fail(owner, "q", f"must be an m x n array, got {show(np.shape(q))}")
    m, n = q.shape
    if det.model is not None and n != det.model.n:
        raise fail(owner, "q", f"must have one column per joint of the model ({det.model.n}), got {n}")
    w = det.width or n
    for name, a in (("q", q), ("qd", qd), ("tau", tau), ("residual", residual)):
        shape = (m, w) if name == "residual" else (m, n)
        if not isinstance(a, np.ndarray) or a.shape != shape or a.dtype != np.float64:
            raise fail(owner, name, f"must be a float64 array of shape {shape}, got {_describe(a)}")
        if not a.flags.c_contiguous:
            raise fail(owner, name, "must be C-contiguous (np.ascontiguousarray)")
    if not residual.flags.writeable:
        raise fail(owner, "residual", "must be writeable")
    if not isinstance(adapting, np.ndarray) or adapting.shape != (m,) or adapting.dtype not in (np.bool_, np.uint8):
        raise fail(owner, "adapting", f"must be a bool or uint8 array of shape {(m,)}, got {_describe(adapting)}")
    if parameters is not None:
        x = det.parameters
        rows = det.logged_rows(m, log_every)
        c = x.size if x is not None else parameters.shape[-1] if parameters.ndim == 2 else 0
        if (
            not isinstance(parameters, np.ndarray)
            or parameters.dtype != np.float64
            or parameters.ndim != 2
            or parameters.shape[0] < rows
            or parameters.shape[1] != c
            or not parameters.flags.c_contiguous
        ):
            shape = (rows, c)
            raise fail(
                owner,
                "parameters",
                f"must be a C-contiguous float64 array of shape {shape}, got {_describe(parameters)}",
            )
    return m, n


def _describe(a: object) -> str:
    if isinstance(a, np.ndarray):
        return f"{a.dtype} {a.shape}"
    return type(a).__name__


def fill_stopped(
    residual: np.ndarray, adapting: np.ndarray, parameters: np.ndarray | None, sample: int, row: int = 0
) -> None:
    """What a stopped detector writes from ``sample`` (and X_hat row ``row``) on: NaN and False."""
    residual[sample:] = np.nan
    adapting[sample:] = False
    if parameters is not None:
        parameters[row:] = np.nan
