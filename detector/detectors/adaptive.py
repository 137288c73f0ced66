"""This project's acceleration-free adaptive residual: a filtered-regressor momentum observer."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from detector._validate import non_negative, positive, vector
from detector.detectors.detector import Detector, check_step, gain_vector
from detector.exceptions import DivergenceError, InvalidParameterError
from detector.model.dynamics import AnalyticModel

__all__ = ["AdaptiveConfig", "AdaptiveResidual", "adaptive_divergence"]

_DENORMAL_FLUSH = 1e-150  # far above the denormal range (2e-308), far below anything physical


@dataclass(frozen=True)
class AdaptiveConfig:
    """Settings of the acceleration-free adaptive residual (this project's recommended values).

    Attributes:
        k: observer gain K = diag(k) [1/s], as in the momentum observer.
        gamma: adaptation rate gamma [1/s]; the step is stable while ``dt * gamma < 2``. 0 freezes X_hat,
            and the detector is then exactly the momentum observer.
        lambda0: regularization lambda_0 [(N m)^2] of the residual-space normalization.
        gate_ratio: eta; adaptation stops while any ``|r_j| > eta * T_j``. 0.8 rather than 0.5: with the
            noise-aware dead zone below it, a narrower band leaves too little room to adapt when several
            changes add up (experiments/unknown_dynamics.py, the ablation table).
        holdoff_s: and stays off this long after the last such sample [s].
        rearm_after_s: a suspicion held this long [s] is taken for a change of the arm (a payload), not a
            contact, and adaptation resumes: a contact held that long is learned as load.
        warmup_s: for this long after start-up [s] the gate stays open, as when a robot is commissioned in
            free space: a wrong nominal model converges at once instead of after ``rearm_after_s`` of
            alarm, and a contact present at start-up is learned.
        leakage: rate [1/s] at which X_hat relaxes towards the nominal parameters while adapting, so that
            directions the motion does not excite do not drift over long runs.
        dead_zone: no adaptation while every ``|r_j|`` is inside its dead zone,
            ``max(dead_zone * T_j, noise_sigmas * sigma_j)``, with sigma_j the residual's noise measured on
            line (below). The regressor and the residual carry the same velocity noise, so their product has
            a mean and a noisy adaptation learns a bias. Over the unknown-dynamics scenarios the dead zone
            takes the false alarms from 23 to 14 at eta 0.8 (``experiments/unknown_dynamics.py``, the
            ablation table in docs/unknown-dynamics.md). A fixed zone wide enough for that noise stops the refinement a
            payload or friction drift needs, so the zone follows the measured noise and this floor is 0.
        noise_sigmas: width of the dead zone in residual noise standard deviations.
        noise_window_s: time constant [s] of the running estimate ``sigma_j^2 = mean((r_k - r_k-1)^2) / 2``;
            the observer passes the momentum's sensor noise into r unfiltered, so r's noise is nearly white
            and its first differences measure it while the motion's own change per step is negligible.
        divergence_limit: |X_hat| entries beyond this count as diverged [parameter units].
    """

    k: float | tuple[float, float, float] = 50.0
    gamma: float = 30.0
    lambda0: float = 1.0
    gate_ratio: float = 0.8
    holdoff_s: float = 0.5
    rearm_after_s: float = 3.0
    warmup_s: float = 1.0
    leakage: float = 1e-3
    dead_zone: float = 0.0
    noise_sigmas: float = 3.0
    noise_window_s: float = 1.0
    divergence_limit: float = 1e4

    def __post_init__(self) -> None:
        owner = "AdaptiveConfig"
        object.__setattr__(self, "k", tuple(gain_vector(owner, "k", self.k)))
        for name in ("lambda0", "gate_ratio", "rearm_after_s", "noise_window_s", "divergence_limit"):
            object.__setattr__(self, name, positive(owner, name, getattr(self, name)))
        for name in ("gamma", "holdoff_s", "warmup_s", "leakage", "dead_zone", "noise_sigmas"):
            object.__setattr__(self, name, non_negative(owner, name, getattr(self, name)))


def adaptive_divergence(config: AdaptiveConfig, dt_s: float, t_s: float, index: int, name: str, value: float) -> str:
    """What to tell the user when the adaptation runs away: when, which parameter, its value and the gains.

    One message for both step loops (the reference detector and :mod:`detector.episode.loop`).
    """
    return (
        f"the adaptive residual diverged at t = {t_s:.3f} s: X_hat[{index}] ({name}) = {value:.3g}, beyond the "
        f"divergence limit {config.divergence_limit:g} (gamma = {config.gamma:g} 1/s, lambda0 = "
        f"{config.lambda0:g}, k = {config.k[0]:g}, dt = {dt_s:g} s): lower gamma or raise lambda0"
    )


class AdaptiveResidual(Detector):
    """Momentum residual through a filtered regressor, with normalized gradient adaptation of X_hat.

    With ``p = Y_p X`` and ``beta = Y_beta X`` (no acceleration), the filtered regressor Phi (n x c) and
    torque z follow ``Phi_dot = K (d/dt Y_p + Y_beta - Phi)`` and ``z_dot = K (tau - z)``, discretized as

    .. math::

        \\Phi_{k+1} = \\Phi_k + K[(Y_{p,k+1} - Y_{p,k}) + \\Delta t (Y_{\\beta,k} - \\Phi_k)], \\quad
        z_{k+1} = z_k + K \\Delta t (\\tau_k - z_k), \\quad r = \\Phi \\hat X - z,

    which is, to round-off, the momentum observer's residual when X_hat is constant, and in free motion
    ``r = Phi (X_hat - X)``. A gradient step on |r|^2/2, normalized in residual space so that it is stable
    whatever K is,

    .. math:: \\hat X \\leftarrow \\hat X - \\Delta t\\,\\gamma\\,\\Phi^T(\\Phi\\Phi^T + \\lambda_0 I)^{-1} r,

    is taken only while no collision is suspected (the gate in :class:`AdaptiveConfig`) and some residual
    is outside its noise-aware dead zone (so that sensor noise does not drive it).

    Args:
        model: nominal model; its ``parameters()`` are the initial X_hat and the target of the leakage.
        dt_s: sample time [s].
        config: settings.
        thresholds: detection thresholds T_j [N m] the gate is relative to.
    """

    name = "adaptive"

    def __init__(
        self,
        model: AnalyticModel,
        dt_s: float,
        config: AdaptiveConfig | None = None,
        thresholds: tuple[float, float, float] = (2.0, 2.0, 2.0),
    ) -> None:
        super().__init__(model, dt_s)
        self.config = config if config is not None else AdaptiveConfig()
        check_step("AdaptiveConfig", "gamma", np.array([self.config.gamma]), dt_s)
        self.thresholds = np.array(vector("AdaptiveResidual", "thresholds", thresholds, broadcast=True))
        if np.any(self.thresholds <= 0.0):
            raise InvalidParameterError(f"AdaptiveResidual.thresholds must be > 0, got {self.thresholds.tolist()}")
        self._k = np.array(self.config.k)
        check_step("AdaptiveConfig", "k", self._k, dt_s)
        self._x0 = model.parameters()
        self._x = self._x0.copy()
        c = model.base.size
        self._phi = np.zeros((model.n, c))
        self._z = np.zeros(model.n)
        self._r_last = np.zeros(model.n)
        self._noise_var = np.zeros(model.n)
        self._previous: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._last_suspect_s = -np.inf
        self._suspect_since_s: float | None = None
        self._adapting = False

    @property
    def parameters(self) -> np.ndarray:
        return self._x.copy()

    @property
    def adapting(self) -> bool:
        return self._adapting

    def update(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        t_sample = self.time_s
        y_p = self.model.momentum_regressor(q, qd)
        y_beta = self.model.beta_regressor(q, qd)
        if self._previous is None:
            self._previous = (y_p, y_beta, tau.copy())
            self._advance()
            return np.zeros(self.model.n)
        y_p0, y_beta0, tau0 = self._previous
        k = self._k[:, None]
        self._phi += k * ((y_p - y_p0) + self.dt_s * (y_beta0 - self._phi))
        # Entries that only decay would sink into denormals, which slow the arithmetic severalfold.
        self._phi[np.abs(self._phi) < _DENORMAL_FLUSH] = 0.0
        self._z += self._k * self.dt_s * (tau0 - self._z)
        r = self._phi @ self._x - self._z
        self._previous = (y_p, y_beta, tau.copy())
        self._advance()
        cfg = self.config
        self._noise_var += self.dt_s / cfg.noise_window_s * (0.5 * (r - self._r_last) ** 2 - self._noise_var)
        self._r_last = r
        zone = np.maximum(cfg.dead_zone * self.thresholds, cfg.noise_sigmas * np.sqrt(self._noise_var))
        self._adapting = self._gate(r) and bool(np.any(np.abs(r) > zone))
        if self._adapting:
            gram = self._phi @ self._phi.T + self.config.lambda0 * np.eye(self.model.n)
            step = self._phi.T @ np.linalg.solve(gram, r)
            self._x -= self.dt_s * (self.config.gamma * step + self.config.leakage * (self._x - self._x0))
            self._check(t_sample)
        return r

    def _gate(self, r: np.ndarray) -> bool:
        """Open unless a collision is suspected: hold-off after suspicion, re-arm after a long one."""
        t = self.time_s
        if t <= self.config.warmup_s:
            return True
        if np.any(np.abs(r) > self.config.gate_ratio * self.thresholds):
            if self._suspect_since_s is None:
                self._suspect_since_s = t
            self._last_suspect_s = t
        if t - self._last_suspect_s >= self.config.holdoff_s:
            self._suspect_since_s = None
            return True
        return self._suspect_since_s is not None and t - self._suspect_since_s >= self.config.rearm_after_s

    def _check(self, t_sample: float) -> None:
        bad = ~np.isfinite(self._x) | (np.abs(self._x) > self.config.divergence_limit)
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            raise DivergenceError(
                adaptive_divergence(self.config, self.dt_s, t_sample, i, self.model.base.names[i], self._x[i])
            )
