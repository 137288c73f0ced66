"""The paper's adaptive residual, as written (eqs. 3.5, 3.8 and 3.9)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from detector._validate import positive
from detector.detectors.detector import Detector, check_step, gain_vector
from detector.exceptions import DivergenceError
from detector.model.dynamics import AnalyticModel

__all__ = ["PaperConfig", "PaperAdaptiveResidual", "paper_divergence"]


@dataclass(frozen=True)
class PaperConfig:
    """Settings of the paper's residual; the defaults are its section 5 values.

    Attributes:
        k: residual gain K = diag(k) [1/s] (eq. 3.6; section 5: 0.2).
        lambda1: weight lambda_1 (a scalar times I) of the ``Y^T r`` term of eq. 3.9 (section 5: 1.5).
        lambda2: weight lambda_2 of the ``Y^T r_dot`` term of eq. 3.9 (section 5: 1.1).
        divergence_limit: |X_hat| entries beyond this count as diverged [parameter units].
    """

    k: float | tuple[float, float, float] = 0.2
    lambda1: float = 1.5
    lambda2: float = 1.1
    divergence_limit: float = 1e4

    def __post_init__(self) -> None:
        object.__setattr__(self, "k", tuple(gain_vector("PaperConfig", "k", self.k)))
        for name in ("lambda1", "lambda2", "divergence_limit"):
            object.__setattr__(self, name, positive("PaperConfig", name, getattr(self, name)))


def paper_divergence(config: PaperConfig, dt_s: float, t_s: float, index: int, name: str, value: float) -> str:
    """What to tell the user when eq. 3.9 runs away: when, which parameter, its value and the gains.

    One message for both step loops (the reference detector and :mod:`detector.episode.loop`).
    """
    return (
        f"the paper's adaptive residual diverged at t = {t_s:.3f} s: X_hat[{index}] ({name}) = {value:.3g}, "
        f"beyond the divergence limit {config.divergence_limit:g} (k = {config.k[0]:g}, lambda1 = "
        f"{config.lambda1:g}, lambda2 = {config.lambda2:g}, dt = {dt_s:g} s); its lambda2^-1 Y^T r_dot step "
        "grows with k: lower k or raise lambda2"
    )


class PaperAdaptiveResidual(Detector):
    """Eq. 3.8 with X_hat adapted by eq. 3.9 at every sample, collision or not (the paper does not gate).

    .. math::

        \\dot{\\hat r} = K(\\tau - Y(q, \\dot q, \\ddot q)\\hat X - \\hat r)                 \\quad(3.5, 3.8) \\\\
        \\dot{\\hat X} = \\lambda_1^{-1} Y^T \\hat r + \\lambda_2^{-1} Y^T \\dot{\\hat r}    \\quad(3.9)

    integrated with forward Euler. The acceleration comes from differences of the sensed velocity,
    ``qdd_k = (qd_{k+1} - qd_k) / dt``, paired with the sample (q_k, qd_k, tau_k) it belongs to, so each
    update lags the newest sample by one step; with an exact model and MuJoCo's explicit Euler this makes
    ``tau - Y X`` exactly ``-tau_ext``.

    Sign: since ``Y X = tau + tau_ext`` (eq. 2.1), ``r_hat -> -tau_ext`` (the paper's eq. 3.8 writes
    ``tau_ext = tau - Y X``, the opposite sign). Internally the paper's ``r_hat`` is kept, so eq. 3.9 is as
    written; :meth:`update` reports ``-r_hat`` like every other detector.

    Raises:
        DivergenceError: X_hat becomes non-finite or exceeds ``divergence_limit`` (at 1 kHz this happens
            for larger k: the ``lambda_2^-1 Y^T r_dot`` step grows like ``k lambda_max(Y^T Y) / lambda_2``).
    """

    name = "paper"

    def __init__(self, model: AnalyticModel, dt_s: float, config: PaperConfig | None = None) -> None:
        super().__init__(model, dt_s)
        self.config = config if config is not None else PaperConfig()
        self._k = np.array(self.config.k)
        check_step("PaperConfig", "k", self._k, dt_s)
        self._x = model.parameters()
        self._r_hat = np.zeros(model.n)
        self._previous: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._adapted = False

    @property
    def parameters(self) -> np.ndarray:
        return self._x.copy()

    @property
    def adapting(self) -> bool:
        return self._adapted

    def update(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        if self._previous is not None:
            q0, qd0, tau0 = self._previous
            qdd = (qd - qd0) / self.dt_s
            y = self.model.regressor(q0, qd0, qdd)
            r_dot = self._k * (tau0 - y @ self._x - self._r_hat)
            self._x = self._x + self.dt_s * (
                y.T @ self._r_hat / self.config.lambda1 + y.T @ r_dot / self.config.lambda2
            )
            self._r_hat = self._r_hat + self.dt_s * r_dot
            self._adapted = True
            self._check()
        self._previous = (q.copy(), qd.copy(), tau.copy())
        self._advance()
        return -self._r_hat

    def _check(self) -> None:
        bad = ~np.isfinite(self._x) | (np.abs(self._x) > self.config.divergence_limit)
        if np.any(bad) or not np.all(np.isfinite(self._r_hat)):
            i = int(np.flatnonzero(bad)[0]) if np.any(bad) else 0
            raise DivergenceError(
                paper_divergence(self.config, self.dt_s, self.time_s, i, self.model.base.names[i], self._x[i])
            )
