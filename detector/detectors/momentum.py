"""The generalized-momentum observer with fixed parameters (the standard residual, paper eqs. 3.2-3.7)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from detector.detectors.detector import Detector, check_step, gain_vector
from detector.model.dynamics import AnalyticModel

__all__ = ["MomentumConfig", "MomentumObserver"]


@dataclass(frozen=True)
class MomentumConfig:
    """Settings of the momentum observer.

    Attributes:
        k: observer gain K = diag(k) [1/s] (eq. 3.6), one number or one per joint; the residual follows
            ``r_dot = K (tau_ext - r)``, time constant 1/k. This project recommends 50.
    """

    k: float | tuple[float, float, float] = 50.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "k", tuple(gain_vector("MomentumConfig", "k", self.k)))


class MomentumObserver(Detector):
    """Discrete generalized-momentum residual, no acceleration needed.

    .. math:: r_k = K\\Big[\\hat p_k - \\hat p_0 - \\sum_{j<k} (\\tau_j - \\hat\\beta_j + r_j)\\,\\Delta t\\Big]

    with ``p_hat = M_hat(q) qd`` (eq. 3.2) and ``beta_hat = G_hat + tau_f_hat - C_hat^T qd`` (eq. 3.3), so
    that with an exact model ``r_dot = K (tau_ext - r)`` (eqs. 3.5, 3.7).
    """

    name = "momentum"

    def __init__(self, model: AnalyticModel, dt_s: float, config: MomentumConfig | None = None) -> None:
        super().__init__(model, dt_s)
        self.config = config if config is not None else MomentumConfig()
        self._k = np.array(self.config.k)
        check_step("MomentumConfig", "k", self._k, dt_s)
        self._p0: np.ndarray | None = None
        self._integral = np.zeros(model.n)

    def update(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        p = self.model.momentum(q, qd)
        if self._p0 is None:
            self._p0 = p
        r = self._k * (p - self._p0 - self._integral)
        self._integral += self.dt_s * (tau - self.model.beta(q, qd) + r)
        self._advance()
        return r
