"""The paper's adaptive residual, as written (eqs. 3.5, 3.8 and 3.9)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from detector._validate import flag, positive
from detector.detectors.compiled import CompiledDetector
from detector.detectors.detector import check_step, first_gain, gain_vector, joint_vector
from detector.model import kernels
from detector.model.dynamics import AnalyticModel

__all__ = ["PaperConfig", "PaperAdaptiveResidual", "PaperSettings", "PaperState", "paper_divergence", "paper_step"]


@dataclass(frozen=True)
class PaperConfig:
    """Settings of the paper's residual; the defaults are its section 5 values.

    Attributes:
        k: residual gain K = diag(k) [1/s] (eq. 3.6; section 5: 0.2).
        lambda1: weight lambda_1 (a scalar times I) of the ``Y^T r`` term of eq. 3.9 (section 5: 1.5).
        lambda2: weight lambda_2 of the ``Y^T r_dot`` term of eq. 3.9 (section 5: 1.1).
        divergence_limit: |X_hat| entries beyond this count as diverged [parameter units].
        coulomb: add the Coulomb levels f_c to the adapted parameters (not in the paper, whose eq. 2.2
            is viscous: off by default).
    """

    k: float | tuple[float, ...] = 0.2
    lambda1: float = 1.5
    lambda2: float = 1.1
    divergence_limit: float = 1e4
    coulomb: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "k", gain_vector("PaperConfig", "k", self.k))
        object.__setattr__(self, "coulomb", flag("PaperConfig", "coulomb", self.coulomb))
        for name in ("lambda1", "lambda2", "divergence_limit"):
            object.__setattr__(self, name, positive("PaperConfig", name, getattr(self, name)))


def paper_divergence(config: PaperConfig, dt_s: float, t_s: float, index: int, name: str, value: float) -> str:
    """What to tell the user when eq. 3.9 runs away: when, which parameter, its value and the gains.

    The :class:`Divergence` record's message, and the :class:`DivergenceError`'s of :meth:`update`.
    """
    return (
        f"the paper's adaptive residual diverged at t = {t_s:.3f} s: X_hat[{index}] ({name}) = {value:.3g}, "
        f"beyond the divergence limit {config.divergence_limit:g} (k = {first_gain(config.k):g}, lambda1 = "
        f"{config.lambda1:g}, lambda2 = {config.lambda2:g}, dt = {dt_s:g} s); its lambda2^-1 Y^T r_dot step "
        "grows with k: lower k or raise lambda2"
    )


class PaperSettings(NamedTuple):
    """The constants of eq. 3.8-3.9: dt [s], k (n,) [1/s], lambda1, lambda2 and the divergence limit."""

    dt: float
    k: np.ndarray
    lambda1: float
    lambda2: float
    limit: float


class PaperState(NamedTuple):
    """The residual's state: X_hat (c,), the paper's r_hat (n,) [N m], the previous sample q0, qd0, tau0
    (n,) and its kinematics pass chain0 (n x (2n+2) x 6), and the scratch of an update (qdd and r_dot (n,),
    the standard regressor Y (n x 13 n))."""

    x: np.ndarray
    r_hat: np.ndarray
    q0: np.ndarray
    qd0: np.ndarray
    tau0: np.ndarray
    chain0: np.ndarray
    qdd: np.ndarray
    r_dot: np.ndarray
    y: np.ndarray


@kernels.inline
def paper_step(model, settings, state, g, q, qd, tau, r):
    """One sample of eqs. 3.8-3.9, forward Euler.

    At every sample after the first, with ``qdd = (qd_k - qd_{k-1}) / dt`` and ``Y = Y(q_{k-1}, qd_{k-1},
    qdd)`` over the base parameters (columns ``model.columns`` of the standard regressor, eq. 2.3, on the
    previous sample's kinematics pass ``state.chain0``):

    .. math::

        \\dot{\\hat r} = K(\\tau_{k-1} - Y \\hat X - \\hat r), \\quad
        \\hat X \\leftarrow \\hat X + \\Delta t\\,(\\lambda_1^{-1} Y^T \\hat r + \\lambda_2^{-1} Y^T \\dot{\\hat r}),
        \\quad \\hat r \\leftarrow \\hat r + \\Delta t\\,\\dot{\\hat r}

    and ``r = -r_hat`` is written. Diverged (``bad >= 0``) when an entry of X_hat is beyond the limit or
    not finite (or r_hat is not finite: parameter 0).
    """
    dt, k, l1, l2, limit = settings.dt, settings.k, settings.lambda1, settings.lambda2, settings.limit
    x, r_hat, q0, qd0, tau0 = state.x, state.r_hat, state.q0, state.qd0, state.tau0
    qdd, r_dot, y, cols, chain0 = state.qdd, state.r_dot, state.y, model.columns, state.chain0
    support, count, rows = model.support, model.count, model.rows
    n, c = q.shape[0], cols.shape[0]
    adapted = g > 0
    bad = -1
    if adapted:
        for j in range(n):
            qdd[j] = (qd[j] - qd0[j]) / dt
        kernels.id_regressor(chain0, qd0, qdd, y)
        # Y's products over its support only (the entries off it are exact zeros)
        for j in range(n):
            acc = 0.0
            for t in range(count[j]):
                b = support[j, t]
                acc += y[j, cols[b]] * x[b]
            r_dot[j] = k[j] * (tau0[j] - acc - r_hat[j])
        for b in range(c):
            col = cols[b]
            g1 = 0.0
            g2 = 0.0
            for j in range(rows[b, 0], rows[b, 1] + 1):
                g1 += y[j, col] * r_hat[j]
                g2 += y[j, col] * r_dot[j]
            x[b] = x[b] + dt * (g1 / l1 + g2 / l2)
            if bad < 0 and not abs(x[b]) <= limit:
                bad = b
        finite = True
        for j in range(n):
            r_hat[j] = r_hat[j] + dt * r_dot[j]
            if not np.isfinite(r_hat[j]):
                finite = False
        if bad < 0 and not finite:
            bad = 0
    for j in range(n):
        q0[j], qd0[j], tau0[j] = q[j], qd[j], tau[j]
        r[j] = -r_hat[j]
    chain = model.chain
    for a in range(chain.shape[0]):
        for b in range(chain.shape[1]):
            for c in range(chain.shape[2]):
                chain0[a, b, c] = chain[a, b, c]
    if bad >= 0:
        return adapted, bad, x[bad]
    return adapted, -1, 0.0


class PaperAdaptiveResidual(CompiledDetector):
    """Eq. 3.8 with X_hat adapted by eq. 3.9 at every sample, collision or not (the paper does not gate).

    .. math::

        \\dot{\\hat r} = K(\\tau - Y(q, \\dot q, \\ddot q)\\hat X - \\hat r)                 \\quad(3.5, 3.8) \\\\
        \\dot{\\hat X} = \\lambda_1^{-1} Y^T \\hat r + \\lambda_2^{-1} Y^T \\dot{\\hat r}    \\quad(3.9)

    integrated with forward Euler (:func:`paper_step`). The acceleration comes from differences of the
    sensed velocity, ``qdd_k = (qd_{k+1} - qd_k) / dt``, paired with the sample (q_k, qd_k, tau_k) it
    belongs to, so each update lags the newest sample by one step; with an exact model and MuJoCo's explicit
    Euler this makes ``tau - Y X`` exactly ``-tau_ext``.

    Sign: since ``Y X = tau + tau_ext`` (eq. 2.1), ``r_hat -> -tau_ext`` (the paper's eq. 3.8 writes
    ``tau_ext = tau - Y X``, the opposite sign). Internally the paper's ``r_hat`` is kept, so eq. 3.9 is as
    written; the detector reports ``-r_hat`` like every other detector.

    Args:
        model: the nominal model (any n); its ``parameters()`` are the initial X_hat.
        dt_s: sample time [s].
        config: settings.

    Raises:
        DivergenceError: (from :meth:`update`; :meth:`run` returns a :class:`Divergence`) X_hat becomes
            non-finite or exceeds ``divergence_limit`` (at 1 kHz this happens for larger k: the
            ``lambda_2^-1 Y^T r_dot`` step grows like ``k lambda_max(Y^T Y) / lambda_2``).
    """

    name = "paper"
    Settings = PaperSettings
    State = PaperState
    step = staticmethod(paper_step)

    def __init__(self, model: AnalyticModel, dt_s: float, config: PaperConfig | None = None) -> None:
        super().__init__(model, dt_s)
        self.config = config if config is not None else PaperConfig()
        k = joint_vector("PaperConfig", "k", self.config.k, model.n)
        check_step("PaperConfig", "k", k, self.dt_s)
        cfg, n = self.config, model.n
        self.n_parameters = model.base.size
        self._settings = PaperSettings(
            float(self.dt_s), k, float(cfg.lambda1), float(cfg.lambda2), float(cfg.divergence_limit)
        )
        z = np.zeros
        chain0 = z((n, kernels.chain_rows(n), 6))
        self._state = PaperState(
            model.parameters(), z(n), z(n), z(n), z(n), chain0, z(n), z(n), z((n, model.n_standard))
        )

    def _message(self, t_s: float, index: int, value: float) -> str:
        return paper_divergence(self.config, self.dt_s, t_s, index, self.model.base.names[index], value)
