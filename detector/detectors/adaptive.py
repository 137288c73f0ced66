"""This project's acceleration-free adaptive residual: a filtered-regressor momentum observer."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from detector._validate import fail, flag, non_negative, positive, show
from detector.detectors.compiled import CompiledDetector
from detector.detectors.detector import check_step, first_gain, gain_vector, joint_vector
from detector.model import kernels
from detector.model.dynamics import AnalyticModel

__all__ = [
    "AdaptiveConfig",
    "AdaptiveResidual",
    "AdaptiveSettings",
    "AdaptiveState",
    "adaptive_divergence",
    "adaptive_step",
]

_DENORMAL_FLUSH = 1e-150  # far above the denormal range (2e-308), far below anything physical


@dataclass(frozen=True)
class AdaptiveConfig:
    """Settings of the acceleration-free adaptive residual (this project's recommended values).

    Attributes:
        k: observer gain K = diag(k) [1/s], as in the momentum observer.
        gamma: adaptation rate gamma [1/s]; the step is stable while ``dt * gamma < 2``. 0 freezes X_hat,
            and the detector is then exactly the momentum observer.
        lambda0: regularization lambda_0 [(N m)^2] of the residual-space normalization.
        gate_ratio: eta; adaptation stops while any ``|r_f,j| > eta * T_j`` (r_f: the residual smoothed over
            ``smoothing_s``). 0.8 rather than 0.5: with the noise-aware dead zone below it, a narrower band
            leaves too little room to adapt when several changes add up (experiments/unknown_dynamics.py,
            the ablation table).
        holdoff_s: and stays off this long after the last such sample [s].
        rearm_after_s: a suspicion held this long [s] is taken for a change of the arm (a payload), not a
            contact, and adaptation resumes: a contact held that long is learned as load.
        warmup_s: for this long after start-up [s] the gate stays open, as when a robot is commissioned in
            free space: a wrong nominal model converges at once instead of after ``rearm_after_s`` of
            alarm, and a contact present at start-up is learned.
        leakage: rate [1/s] at which X_hat relaxes towards the nominal parameters while adapting, so that
            directions the motion does not excite do not drift over long runs.
        dead_zone: no adaptation while every ``|r_f,j|`` is inside its dead zone,
            ``max(dead_zone * T_j, noise_sigmas * sigma_f,j)``, with sigma_f,j the noise of r_f: the
            residual's noise measured on line (below), times ``sqrt(a / (2 - a))``, ``a = dt / smoothing_s``
            (white noise through the smoothing). The regressor and the residual carry the same velocity
            noise, so their product has a mean and a noisy adaptation learns a bias. Over the
            unknown-dynamics scenarios the dead zone took the false alarms from 23 to 14 at eta 0.8 when it
            was chosen (viscous friction only, raw r, counted from the start); the ablation table of
            docs/unknown-dynamics.md (``experiments/unknown_dynamics.py``) gives today's counts. A fixed
            zone wide enough for that noise stops the refinement a payload or friction drift needs, so the
            zone follows the measured noise and this floor is 0.
        noise_sigmas: width of the dead zone in residual noise standard deviations.
        noise_window_s: time constant [s] of the running estimate ``sigma_j^2 = mean((r_k - r_k-1)^2) / 2``;
            the observer passes the momentum's sensor noise into r unfiltered, so r's noise is nearly white
            and its first differences measure it while the motion's own change per step is negligible.
        divergence_limit: |X_hat| entries beyond this count as diverged [parameter units].
        coulomb: the model has the Coulomb term ``f_c tanh(qd / w)`` of each joint, its levels among the
            parameters it adapts (:class:`~detector.model.dynamics.AnalyticModel`); False: viscous
            friction only, as the paper's eq. 2.2.
        smoothing_s: time constant [s] of the residual r_f the gate, the dead zone and the step act on,
            ``r_f += (dt / smoothing_s) (r - r_f)`` (0: r itself, as before). The detection itself, and the
            residual reported, stay raw r. Why: sensor noise puts r's own noise at 0.2-0.5 N m on the
            heavier joints (``K M(q) sigma_qd``: K = 50 /s, 2 mrad/s of velocity noise), so with raw r the
            noise peaks crossed ``eta T`` = 1.6 N m several times a second and each closed the gate for
            ``holdoff_s``, and the dead zone (3 sigma = 1.4 N m) left a band of 0.2 N m to adapt in: under
            every unknown at once the paper's arm adapted on 11 % of its samples, the payload's error was
            never learned and 16 false alarms followed. Smoothed over 5 ms (noise / 3.0) it adapts on
            45 %, with no false alarm after arming and both pushes detected (3 and 12 ms); a contact closes
            the gate about 5 ms later than with raw r. Closing it on an alarm of raw r as well brought the
            false alarms back (5 there): each noise peak over T closed the gate. The ablation table of
            docs/unknown-dynamics.md compares 0 and 5 ms. At most 0.1 s.
        rollback_s: when a collision becomes suspected, X_hat goes back to a snapshot taken 1 to 2 times
            this long [s] before (snapshots every ``rollback_s`` while none is suspected; 0: no rollback).
            The gate closes on r_f only after a contact's rising edge has crossed ``eta T`` (r_f lags r by
            ``smoothing_s``), and the steps taken on that edge learned part of the contact: the detector
            then saw the contact smaller (its residual is ``Phi (X_hat - X)`` plus it) and caught it later.
            Undone, they cost at most 2 ``rollback_s`` of adaptation when the suspicion is noise. Not in an
            announced load change's window, where the gate stays open anyway. At most 0.1 s: a longer one
            throws away what was learned since (20 s brought a 2.7 s alarm after the paper's payload push).
        rearm_as_load: when a suspicion held ``rearm_after_s`` re-arms the adaptation, learn it first as a
            load at the end-effector (along the direction a point mass there moves X, its mass the one
            unknown, as an announced load is) for another ``rearm_after_s``, then in every direction. A
            payload is then learned with its inertia, not only its gravity: the push after an unannounced
            2 kg payload is caught in 10 ms instead of 12 on the paper's arm
            (``tests/test_arming.py``), within 1.2 times the first-order theory on the four built-in
            robots; a change that is not a load at the tool is learned in the second window. Off by
            default: against the paper's fixed thresholds it brings more false alarms than it saves (a
            payload learned with its inertia raises M_hat, and with it the residual's noise: docs/scoreboard.md,
            ``adaptive-load``); with thresholds that know their noise it has none there
            (``adaptive-state-load``). False: every direction from the re-arm on.
    """

    k: float | tuple[float, ...] = 50.0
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
    coulomb: bool = True
    rearm_as_load: bool = False
    smoothing_s: float = 0.005
    rollback_s: float = 0.01

    def __post_init__(self) -> None:
        owner = "AdaptiveConfig"
        object.__setattr__(self, "coulomb", flag(owner, "coulomb", self.coulomb))
        object.__setattr__(self, "rearm_as_load", flag(owner, "rearm_as_load", self.rearm_as_load))
        object.__setattr__(self, "k", gain_vector(owner, "k", self.k))
        for name in ("lambda0", "gate_ratio", "rearm_after_s", "noise_window_s", "divergence_limit"):
            object.__setattr__(self, name, positive(owner, name, getattr(self, name)))
        names = ("gamma", "holdoff_s", "warmup_s", "leakage", "dead_zone", "noise_sigmas", "smoothing_s", "rollback_s")
        for name in names:
            object.__setattr__(self, name, non_negative(owner, name, getattr(self, name)))
        for name in ("smoothing_s", "rollback_s"):  # milliseconds: 5 ms is 0.005
            if getattr(self, name) > 0.1:
                raise fail(owner, name, f"must be at most 0.1 s (5 ms is 0.005), got {show(getattr(self, name))}")


def adaptive_divergence(config: AdaptiveConfig, dt_s: float, t_s: float, index: int, name: str, value: float) -> str:
    """What to tell the user when the adaptation runs away: when, which parameter, its value and the gains.

    The :class:`Divergence` record's message, and the :class:`DivergenceError`'s of :meth:`update`.
    """
    return (
        f"the adaptive residual diverged at t = {t_s:.3f} s: X_hat[{index}] ({name}) = {value:.3g}, beyond the "
        f"divergence limit {config.divergence_limit:g} (gamma = {config.gamma:g} 1/s, lambda0 = "
        f"{config.lambda0:g}, k = {first_gain(config.k):g}, dt = {dt_s:g} s): lower gamma or raise lambda0"
    )


class AdaptiveSettings(NamedTuple):
    """The constants of :class:`AdaptiveConfig` for the compiled step, with dt [s], the gains k (n,) [1/s]
    and the detection thresholds T (n,) [N m] the gate and the dead zone are relative to."""

    dt: float
    k: np.ndarray
    thresholds: np.ndarray
    gamma: float
    lambda0: float
    gate_ratio: float
    holdoff_s: float
    rearm_after_s: float
    warmup_s: float
    leakage: float
    dead_zone: float
    noise_sigmas: float
    noise_window_s: float
    limit: float
    lower: np.ndarray
    open_from: np.ndarray
    open_to: np.ndarray
    load_direction: np.ndarray
    rearm_as_load: bool
    smoothing: float  # a = dt / smoothing_s, at most 1
    rollback_every: int  # samples between the snapshots of X_hat; 0: no rollback


class AdaptiveState(NamedTuple):
    """The residual's state.

    Attributes:
        x: X_hat (c,); x0: the nominal X, target of the leakage (c,).
        phi: the filtered regressor Phi (n x c); z: the filtered torque (n,) [N m].
        r_last: the previous residual (n,) [N m]; noise_var: the running sigma_j^2 (n,) [(N m)^2];
        r_f: the smoothed residual (n,) [N m]; snaps: X_hat as it was one and two snapshot periods ago
        (2 x c), the older one restored when a collision becomes suspected.
        timers: [time of the last suspect sample, start of the current suspicion (NaN: none)] [s].
        y_p, y_beta: the standard Y_p and Y_beta (2 x n x 13 n) of the current and the previous sample, the
            sample of global index g in slot ``g % 2`` (read at the base columns: no copy per sample).
        tau0: the previous sample's torque (n,) [N m].
        s: scratch (n,); gram, factor: scratch (n x n).
    """

    x: np.ndarray
    x0: np.ndarray
    phi: np.ndarray
    z: np.ndarray
    r_last: np.ndarray
    noise_var: np.ndarray
    r_f: np.ndarray
    snaps: np.ndarray
    timers: np.ndarray
    y_p: np.ndarray
    y_beta: np.ndarray
    tau0: np.ndarray
    s: np.ndarray
    gram: np.ndarray
    factor: np.ndarray


@kernels.inline
def _gate(settings, timers, t, suspect, told):
    """Open unless a collision is suspected: always open in the warm-up and in an announced load change's
    window (``told``: t lies in one), closed for ``holdoff_s`` after the last suspect sample, re-opened once
    a suspicion has lasted ``rearm_after_s`` (a payload, not a contact)."""
    if t <= settings.warmup_s:
        return True
    if suspect:
        if math.isnan(timers[1]):
            timers[1] = t
        timers[0] = t
    if told:
        return True
    if t - timers[0] >= settings.holdoff_s:
        timers[1] = math.nan
        return True
    return (not math.isnan(timers[1])) and t - timers[1] >= settings.rearm_after_s


@kernels.inline
def _announced(settings, t):
    """Whether t [s] lies in the window of an announced load change."""
    for w in range(settings.open_from.shape[0]):  # noqa: SIM110 - numba compiles no generator in any()
        if settings.open_from[w] <= t < settings.open_to[w]:
            return True
    return False


@kernels.inline
def _filter(settings, state, model, g, tau0, r):
    """Step 1 and 2: Phi, z and r (written to ``r``), r_f and, unless suspected, sigma^2; returns whether a
    collision is suspected (some ``|r_f,j| > eta T_j``) and whether some ``|r_f,j|`` is outside its dead zone."""
    dt, k, thr, cols = settings.dt, settings.k, settings.thresholds, model.columns
    phi, z, x, s, r_f, r_last = state.phi, state.z, state.x, state.s, state.r_f, state.r_last
    y_p, y_beta, noise_var = state.y_p, state.y_beta, state.noise_var
    support, count = model.support, model.count
    n = r.shape[0]
    cur, prev = g % 2, (g + 1) % 2
    sm = settings.smoothing
    suspect = False
    for j in range(n):
        kj = k[j]
        acc = 0.0
        # Phi's entries off the regressors' support start at 0 and stay 0: they are left out.
        for t in range(count[j]):
            b = support[j, t]
            col = cols[b]
            v = phi[j, b] + kj * ((y_p[cur, j, col] - y_p[prev, j, col]) + dt * (y_beta[prev, j, col] - phi[j, b]))
            if abs(v) < _DENORMAL_FLUSH:
                v = 0.0
            phi[j, b] = v
        z[j] += kj * dt * (tau0[j] - z[j])
        for t in range(count[j]):
            b = support[j, t]
            acc += phi[j, b] * x[b]
        rj = acc - z[j]
        r[j] = rj
        s[j] = rj - r_last[j]
        r_last[j] = rj
        r_f[j] += sm * (rj - r_f[j])
        if abs(r_f[j]) > settings.gate_ratio * thr[j]:
            suspect = True
    rate = dt / settings.noise_window_s
    shrink = math.sqrt(sm / (2.0 - sm))  # r_f's noise over r's, for white noise
    lively = False
    for j in range(n):
        # Sensor noise, not a contact: a push's first steps of K dt tau_ext each would widen the dead zone
        # for seconds after it (the noise window), and with it stall the adaptation.
        if not suspect:
            noise_var[j] += rate * (0.5 * s[j] * s[j] - noise_var[j])
        if abs(r_f[j]) > max(settings.dead_zone * thr[j], settings.noise_sigmas * shrink * math.sqrt(noise_var[j])):
            lively = True
    return suspect, lively


@kernels.inline
def _rollback(settings, state, g, fresh, told):
    """Step 3: the snapshots of X_hat, and the rollback when a suspicion begins (``fresh``: none was)."""
    every = settings.rollback_every
    if every <= 0:
        return
    x, snaps, timers = state.x, state.snaps, state.timers
    c = x.shape[0]
    if fresh and not math.isnan(timers[1]) and not told:
        # A collision is suspected from now on: the steps of the last rollback_s were taken on its rising
        # edge, below the gate (r_f lags r), and learned part of it: undo them.
        for b in range(c):
            x[b] = snaps[0, b]
    elif not fresh and math.isnan(timers[1]):
        # A suspicion just ended: what was learned during it (a re-armed load, an announced one) stays, so
        # the snapshots start again from here, not from before it.
        for b in range(c):
            snaps[0, b] = x[b]
            snaps[1, b] = x[b]
    elif math.isnan(timers[1]) and g % every == 0:
        for b in range(c):
            snaps[0, b] = snaps[1, b]
            snaps[1, b] = x[b]


@kernels.inline
def _adapt_load(settings, state, model, n):
    """Step 4 along the load's direction d: ``X_hat += alpha d`` (and X0), returns the first entry beyond
    the limit or -1."""
    phi, r_f, x, x0, d = state.phi, state.r_f, state.x, state.x0, settings.load_direction
    support, count = model.support, model.count
    c = x.shape[0]
    num, den = 0.0, settings.lambda0
    for j in range(n):
        acc = 0.0
        for t in range(count[j]):
            b = support[j, t]
            acc += phi[j, b] * d[b]
        num += acc * r_f[j]
        den += acc * acc
    alpha = -settings.dt * settings.gamma * num / den
    bad = -1
    for b in range(c):
        x[b] += alpha * d[b]
        x0[b] += alpha * d[b]  # the told load joins the nominal the leakage relaxes towards
        if bad < 0 and not abs(x[b]) <= settings.limit:
            bad = b
    return bad


@kernels.inline
def _adapt_all(settings, state, model, n):
    """Step 4 in every direction: the normalized gradient step, leakage and projection; returns the first
    entry beyond the limit or -1."""
    phi, r_f, x, x0, s, gram = state.phi, state.r_f, state.x, state.x0, state.s, state.gram
    support, count, rows = model.support, model.count, model.rows
    c = x.shape[0]
    for a in range(n):
        for a2 in range(a, n):  # symmetric: the upper triangle, mirrored
            acc = 0.0
            # where row a2 can be non-zero holds every b where both can (a <= a2)
            for t in range(count[a2]):
                b = support[a2, t]
                acc += phi[a, b] * phi[a2, b]
            gram[a, a2] = acc + (settings.lambda0 if a == a2 else 0.0)
            gram[a2, a] = gram[a, a2]
        s[a] = r_f[a]
    if not kernels.solve_spd(gram, s, state.factor):
        for a in range(s.shape[0]):  # only a non-finite Phi makes the Gram matrix indefinite: diverge
            s[a] = math.nan
    dt, gamma, leak, limit = settings.dt, settings.gamma, settings.leakage, settings.limit
    bad = -1
    for b in range(c):
        step = 0.0
        for j in range(rows[b, 0], rows[b, 1] + 1):
            step += phi[j, b] * s[j]
        x[b] -= dt * (gamma * step + leak * (x[b] - x0[b]))
        if x[b] < settings.lower[b]:  # projection: a Coulomb level or an armature is >= 0
            x[b] = settings.lower[b]
        if bad < 0 and not abs(x[b]) <= limit:
            bad = b
    return bad


@kernels.inline
def adaptive_step(model, settings, state, g, q, qd, tau, r):
    """One sample of the filtered-regressor residual and its gated adaptation.

    For every sample after the first (the equations of :class:`AdaptiveResidual`; subscript 0 = the previous
    sample), with the standard ``Y_p`` and ``Y_beta`` of this sample from the kinematics pass in
    ``model.chain``:

    1. ``Phi += K[(Y_p - Y_p0) + dt (Y_beta0 - Phi)]`` (entries below 1e-150 flushed to 0: decaying entries
       would sink into denormals, which slow the arithmetic severalfold), ``z += K dt (tau0 - z)``,
       ``r = Phi X_hat - z``;
    2. ``r_f += a (r - r_f)`` with ``a = dt / smoothing_s``, and, unless a collision is suspected (some
       ``|r_f,j| > eta T_j``), ``sigma^2 += dt / noise_window (0.5 (r - r_last)^2 - sigma^2)``;
    3. when a suspicion begins (outside an announced window), ``X_hat`` = the older of two snapshots taken
       every ``rollback_s`` while none was (``rollback_every`` samples); when one ends, both snapshots
       become the current X_hat (what was learned during it, a re-armed or announced load, stays);
    4. adapt if the gate is open (at ``t = (g + 1) dt``) and some
       ``|r_f,j| > max(dead_zone T_j, noise_sigmas sigma_j sqrt(a / (2 - a)))``:
       ``X_hat -= dt (gamma Phi^T (Phi Phi^T + lambda0 I)^-1 r_f + leakage (X_hat - X0))``,
       the n x n solve by Cholesky (:func:`detector.model.kernels.solve_spd`), then each Coulomb level and
       armature projected onto ``>= 0`` (a parameter projection, not in the paper); in the window of an
       announced load change, or for ``rearm_after_s`` after a re-arm (``rearm_as_load``), instead, along
       the load's direction d alone (:func:`_load_direction`):
       ``X_hat += alpha d``, ``alpha = -dt gamma (Phi d)^T r_f / (|Phi d|^2 + lambda0)``, d added to X0 too.

    Diverged (``bad >= 0``) when an adapted entry of X_hat is beyond the limit or not finite.
    """
    n = q.shape[0]
    cur = g % 2
    tau0 = state.tau0
    kernels.momentum_regressor(model.chain, qd, state.y_p[cur])
    kernels.beta_regressor(model.chain, qd, state.y_beta[cur])
    adapt = False
    bad = -1
    if g == 0:
        for j in range(n):
            r[j] = 0.0
    else:
        suspect, lively = _filter(settings, state, model, g, tau0, r)
        timers = state.timers
        fresh = math.isnan(timers[1])
        tg = (g + 1) * settings.dt
        told = _announced(settings, tg)
        adapt = _gate(settings, timers, tg, suspect, told) and lively
        _rollback(settings, state, g, fresh, told)
        # Re-armed after a long suspicion, which is taken for a load (rearm_after_s): learned first as a load
        # at the tool, along d, for as long again, then in every direction.
        held = tg - timers[1]
        as_load = settings.rearm_as_load and settings.rearm_after_s <= held < 2.0 * settings.rearm_after_s
        if adapt and (as_load or told):
            bad = _adapt_load(settings, state, model, n)
        elif adapt:
            bad = _adapt_all(settings, state, model, n)
    for j in range(n):
        tau0[j] = tau[j]
    if bad >= 0:
        return adapt, bad, state.x[bad]
    return adapt, -1, 0.0


def _lower_bounds(model: AnalyticModel) -> np.ndarray:
    """Per base parameter, the least value the adaptation may give it: 0 for the Coulomb levels f_c (a
    friction that pushes the joint along cannot be) and the armatures I_a (an inertia), -inf for the others
    (the grouped inertial parameters may be of either sign)."""
    n = model.n
    return np.array([0.0 if col >= 11 * n else -np.inf for col in model.base.columns])


def _load_direction(model: AnalyticModel) -> np.ndarray:
    """d: the change of the base parameters X that 1 kg at the end-effector makes (exactly linear in the
    mass: ``m``, ``m p`` and ``m [p]x^T [p]x`` of the last link, grouped), the one direction an announced
    load at the tool is learned along."""
    loaded = model.with_arm(model.arm.with_payload(1.0))
    return loaded.parameters() - model.parameters()


class AdaptiveResidual(CompiledDetector):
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
    is outside its noise-aware dead zone (so that sensor noise does not drive it); the gate, the dead zone
    and the step see r smoothed over ``smoothing_s`` (5 ms), the detection sees r. The compiled step is
    :func:`adaptive_step`.

    Args:
        model: nominal model (any n); its ``parameters()`` are the initial X_hat and the target of the leakage.
        dt_s: sample time [s].
        config: settings.
        thresholds: detection thresholds T_j [N m] the gate is relative to: one number or one per joint.
        announcements: ``(from, to)`` windows [s] in which the robot was told its load changes
            (:meth:`~detector.sim.changes.ArmChanges.announcements`): the gate stays open in them, so an
            announced payload is learned at once instead of after ``rearm_after_s`` of alarm; there X_hat
            moves only along the change a point mass at the tool makes (:func:`_load_direction`), its mass
            the one unknown. Adapting every direction on the load's torque instead learned its gravity but
            not its inertia (the slow path hardly excites it), and the residual then saw the next push
            through ``M_hat M^-1``, a third of it on joint 3 (delay 360 ms instead of 13).
    """

    name = "adaptive"
    Settings = AdaptiveSettings
    State = AdaptiveState
    step = staticmethod(adaptive_step)

    @classmethod
    def build(cls, model: AnalyticModel, dt_s: float, config: object, context: Any) -> AdaptiveResidual:
        """One told the thresholds and the announced load changes of ``context``."""
        return cls(model, dt_s, config, thresholds=tuple(context.thresholds), announcements=context.announcements)

    def __init__(
        self,
        model: AnalyticModel,
        dt_s: float,
        config: AdaptiveConfig | None = None,
        thresholds: float | tuple[float, ...] = 2.0,
        announcements: tuple[tuple[float, float], ...] = (),
    ) -> None:
        super().__init__(model, dt_s)
        self.config = cfg = config if config is not None else AdaptiveConfig()
        n, c = model.n, model.base.size
        check_step("AdaptiveConfig", "gamma", np.array([cfg.gamma]), self.dt_s)
        self.thresholds = joint_vector("AdaptiveResidual", "thresholds", thresholds, n)
        k = joint_vector("AdaptiveConfig", "k", cfg.k, n)
        check_step("AdaptiveConfig", "k", k, self.dt_s)
        self.n_parameters = c
        self._settings = AdaptiveSettings(
            self.dt_s,
            k,
            self.thresholds.copy(),
            cfg.gamma,
            cfg.lambda0,
            cfg.gate_ratio,
            cfg.holdoff_s,
            cfg.rearm_after_s,
            cfg.warmup_s,
            cfg.leakage,
            cfg.dead_zone,
            cfg.noise_sigmas,
            cfg.noise_window_s,
            cfg.divergence_limit,
            _lower_bounds(model),
            np.array([a for a, _ in announcements], dtype=float),
            np.array([b for _, b in announcements], dtype=float),
            _load_direction(model),
            cfg.rearm_as_load,
            min(1.0, self.dt_s / cfg.smoothing_s) if cfg.smoothing_s > 0 else 1.0,
            max(1, round(cfg.rollback_s / self.dt_s)) if cfg.rollback_s > 0 else 0,
        )
        z = np.zeros
        self._state = AdaptiveState(
            x=model.parameters(),
            x0=model.parameters(),
            phi=z((n, c)),
            z=z(n),
            r_last=z(n),
            noise_var=z(n),
            r_f=z(n),
            snaps=np.tile(model.parameters(), (2, 1)),
            timers=np.array([-np.inf, np.nan]),
            y_p=z((2, n, model.n_standard)),
            y_beta=z((2, n, model.n_standard)),
            tau0=z(n),
            s=z(n),
            gram=z((n, n)),
            factor=z((n, n)),
        )

    def _message(self, t_s: float, index: int, value: float) -> str:
        return adaptive_divergence(self.config, self.dt_s, t_s, index, self.model.base.names[index], value)
