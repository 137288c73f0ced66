"""The generalized-momentum observer with fixed parameters (the standard residual, paper eqs. 3.2-3.7)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from detector.detectors.compiled import CompiledDetector
from detector.detectors.detector import check_step, gain_vector, joint_vector
from detector.model import kernels
from detector.model.dynamics import AnalyticModel

__all__ = ["MomentumConfig", "MomentumObserver", "MomentumSettings", "MomentumState", "momentum_step"]


@dataclass(frozen=True)
class MomentumConfig:
    """Settings of the momentum observer.

    Attributes:
        k: observer gain K = diag(k) [1/s] (eq. 3.6), one number (every joint) or one per joint; the
            residual follows ``r_dot = K (tau_ext - r)``, time constant 1/k. This project recommends 50.
    """

    k: float | tuple[float, ...] = 50.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "k", gain_vector("MomentumConfig", "k", self.k))


class MomentumSettings(NamedTuple):
    """The observer's constants: sample time dt [s] and gains k (n,) [1/s]."""

    dt: float
    k: np.ndarray


class MomentumState(NamedTuple):
    """The observer's state, all (n,): the momentum at the first sample p0 [kg m^2/s], the running sum
    ``integral = sum (tau - beta_hat + r) dt`` [kg m^2/s], and the scratch p and beta of the sample."""

    p0: np.ndarray
    integral: np.ndarray
    p: np.ndarray
    beta: np.ndarray


@kernels.inline
def momentum_step(model, settings, state, g, q, qd, tau, r):
    """One sample of the observer (eq. 3.7 discretized); never diverges.

    ``r_k = K [p_hat_k - p_hat_0 - sum_{j<k} (tau_j - beta_hat_j + r_j) dt]``, with ``p_hat`` (eq. 3.2) and
    ``beta_hat`` (eq. 3.3) from :func:`detector.model.kernels.momentum_beta` on the kinematics pass in
    ``model.chain``.
    """
    dt, k = settings.dt, settings.k
    p0, integral, p, beta = state.p0, state.integral, state.p, state.beta
    kernels.momentum_beta(model.chain, model.standard, qd, p, beta)
    for j in range(q.shape[0]):
        if g == 0:
            p0[j] = p[j]
        rj = k[j] * (p[j] - p0[j] - integral[j])
        r[j] = rj
        integral[j] += dt * (tau[j] - beta[j] + rj)
    return False, -1, 0.0


class MomentumObserver(CompiledDetector):
    """Discrete generalized-momentum residual, no acceleration needed.

    .. math:: r_k = K\\Big[\\hat p_k - \\hat p_0 - \\sum_{j<k} (\\tau_j - \\hat\\beta_j + r_j)\\,\\Delta t\\Big]

    with ``p_hat = M_hat(q) qd`` (eq. 3.2) and ``beta_hat = G_hat + tau_f_hat - C_hat^T qd`` (eq. 3.3), so
    that with an exact model ``r_dot = K (tau_ext - r)`` (eqs. 3.5, 3.7). The compiled step is
    :func:`momentum_step`.

    Args:
        model: the observer's nominal model (any n).
        dt_s: sample time [s].
        config: settings (one gain per joint of the model, or one for all).
    """

    name = "momentum"
    Settings = MomentumSettings
    State = MomentumState
    step = staticmethod(momentum_step)

    def __init__(self, model: AnalyticModel, dt_s: float, config: MomentumConfig | None = None) -> None:
        super().__init__(model, dt_s)
        self.config = config if config is not None else MomentumConfig()
        k = joint_vector("MomentumConfig", "k", self.config.k, model.n)
        check_step("MomentumConfig", "k", k, self.dt_s)
        n = model.n
        self._settings = MomentumSettings(float(self.dt_s), k)
        self._state = MomentumState(np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n))
