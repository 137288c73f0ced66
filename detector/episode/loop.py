"""The compiled step loop: the whole episode in numba, MuJoCo's C step called without Python in between.

``mj_step1`` and ``mj_step2`` are MuJoCo's own C functions, looked up by symbol in the ``libmujoco``
that the ``mujoco`` package ships and called from the numba loop on the same ``mjModel``/``mjData`` the
Python bindings own (``model._address``, ``data._address``); ``sensordata``, ``ctrl``, ``xfrc_applied``,
``site_xpos``, ``xipos``, ``qpos`` and ``qvel`` are numpy views of that memory, so nothing is copied.
The order of one step is that of :class:`detector.sim.simulator.Simulator` and of the reference loop in
:mod:`detector.episode.run`, and so are the results: ``tests/test_fast.py`` holds the two to 1e-12 over a
full episode.

Python runs between chunks of a few thousand steps: it samples the path and the sensor noise for the
next chunk (vectorized), reports progress, and turns a status code from the loop into the same
exception the reference raises. Everything is compiled once and cached on disk (``cache=True``): the
first run after installation compiles for about 10 s, later runs load in a fraction of a second.
"""

from __future__ import annotations

import glob
import itertools
import math
import os
from collections.abc import Callable
from dataclasses import dataclass

import llvmlite.binding as llvm
import mujoco
import numba
import numpy as np
from numba import types

from detector.control.trajectory import non_finite_path, sample_path
from detector.detectors import AdaptiveConfig, MomentumConfig, PaperConfig
from detector.detectors.adaptive import adaptive_divergence
from detector.detectors.paper import paper_divergence
from detector.episode import _legacy_kernels as kernels
from detector.exceptions import DivergenceError, SensorError, TrajectoryError
from detector.robot.arm import N_JOINTS
from detector.sim.simulator import physics_error

__all__ = ["LOG_FIELDS", "supported", "simulate", "is_compiled", "mujoco_library"]

LOG_FIELDS = (
    "q",
    "qd",
    "q_sensed",
    "qd_sensed",
    "q_des",
    "qd_des",
    "qdd_des",
    "tau",
    "tau_ext",
    "force",
    "ee",
    "ee_des",
)
"""The per-step logs, in the order of the loop's log array (each N x 3)."""
(L_Q, L_QD, L_QS, L_QDS, L_QDES, L_QDDES, L_QDDDES, L_TAU, L_TAUEXT, L_FORCE, L_EE, L_EEDES) = range(len(LOG_FIELDS))

OK, SENSOR, UNREACHABLE, SINGULAR, PAPER_DIVERGED, ADAPTIVE_DIVERGED, PHYSICS = range(7)
KIND_MOMENTUM, KIND_PAPER, KIND_ADAPTIVE = range(3)
CHUNK_STEPS = 4000
CHAIN = kernels.CHAIN_ROWS


def mujoco_library() -> str:
    """Path of the MuJoCo shared library inside the installed ``mujoco`` package."""
    found = sorted(glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco.so*")))
    found += sorted(glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco*.dylib")))
    if not found:
        raise ImportError(f"no libmujoco shared library next to {mujoco.__file__}")
    return found[0]


llvm.load_library_permanently(mujoco_library())
_mj_step1 = types.ExternalFunction("mj_step1", types.void(types.voidptr, types.voidptr))
_mj_step2 = types.ExternalFunction("mj_step2", types.void(types.voidptr, types.voidptr))
_mj_jac_site = types.ExternalFunction(
    "mj_jacSite", types.void(types.voidptr, types.voidptr, types.voidptr, types.voidptr, types.intc)
)


@numba.njit(cache=True, error_model="numpy")
def _run_chunk(
    k0,
    k1,
    ptrs,  # [model address, data address]
    mj,  # (sensordata, ctrl, xfrc_applied, site_xpos, xipos, qpos, qvel, warning counts): views of MuJoCo's memory
    ids,  # [ee site, link-3 body, decimation, latency, n_momentum, n_paper, n_adaptive, log_every]
    kin,  # (off_pos, off_rot, gvec, ee_off, dh_ik, branch, [dt, dt_det, min_sv, quantum, kp, kd])
    ctrl_pi,  # (1, 33) the controller's standard parameters
    drift,  # (dof_damping view, f_v at t = 0, its rate of increase, [on]): the arm's friction drift
    path,  # rows [p, p_dot, p_ddot] of this chunk
    force,  # rows [F] of this chunk
    noise,  # rows [q, qd, tau noise] of this chunk
    buffers,  # (state ring (L+1) x 6, torque ring (L+1) x 3, q_prev of the IK, counters [n_in, det_samples])
    scratch,  # work arrays, see the unpacking below
    prev,  # (qd, tau) of the previous detector sample
    mom,  # (k (nm,3), pi (nm,33), p0 (nm,3), integral (nm,3), output row (nm))
    pap,  # (cfg (np,6), x (np,c), r_hat (np,3), output row (np), divergence (np,3))
    ada,  # (cfg (na,14), thresholds (na,3), x, x0, phi (na,3,c), z (na,3), noise (na,6), timers (na,2), out, div)
    cols,  # the base columns of the standard regressors
    log,  # (12, N, 3), LOG_FIELDS
    det_r,  # (n_det, M, 3)
    det_x,  # (n_adaptive + n_paper, M, c)
    det_gate,  # (n_det, M) uint8
    det_q,  # (M, 3)
    status,  # int64 [code, step, a, b]
):
    """Physics steps [k0, k1) with controller and detectors, as the reference loop in detector.episode."""
    sensordata, ctrl, xfrc, site_xpos, xipos, qpos, qvel, warn = mj
    n_warn = warn.shape[0]
    off_pos, off_rot, gvec, ee_off, dh_ik, branch, sc = kin
    dt, dt_det, min_sv, quantum, kp, kd = sc[0], sc[1], sc[2], sc[3], sc[4], sc[5]
    ee_id, body, dec, lat = ids[0], ids[1], ids[2], ids[3]
    n_mom, n_pap, n_ada, every = ids[4], ids[5], ids[6], ids[7]
    damping, fv0, fv_rate, drift_on = drift
    state_buf, torque_buf, q_prev_des, counters = buffers
    (
        rot,
        org,
        chain,
        chain_prev,
        y_p,
        y_b,
        y_p_prev,
        y_b_prev,
        y_id,
        jac,
        jac_dot,
        work,
        jacp,
        jacr,
        pe,
        gram,
        v3,
        des,
    ) = scratch
    qd_prev, tau_prev = prev
    mom_k, mom_pi, mom_p0, mom_int, mom_out = mom
    # divergence rows: [record it (1) or stop (0), time it diverged (nan: not), the parameter]
    pap_cfg, pap_x, pap_rhat, pap_out, pap_div = pap
    ada_cfg, ada_thr, ada_x, ada_x0, ada_phi, ada_z, ada_noise, ada_timers, ada_out, ada_div = ada
    q_s, qd_s, tau_s, cmd, tau, r_tmp, tmp = v3[0], v3[1], v3[2], v3[3], v3[4], v3[5], v3[6]
    m_ptr, d_ptr = ptrs[0], ptrs[1]
    nbuf = lat + 1
    c = cols.shape[0]
    for k in range(k0, k1):
        row = k - k0
        if drift_on[0]:
            t = k * dt
            for j in range(3):
                damping[j] = fv0[j] + fv_rate[j] * t
        _mj_step1(m_ptr, d_ptr)
        # ---- broken physics: MuJoCo's checks of qpos and qvel (it resets the state on a bad one)
        for w in range(n_warn):
            if warn[w] != 0:
                status[0], status[1], status[2], status[3] = PHYSICS, k, w, 1
                return
        logged = k % every == 0
        li = k // every
        # ---- sensors (Sensors.sense_state): latency, quantization, noise
        for j in range(6):
            if not math.isfinite(sensordata[j]):
                status[0], status[1], status[2], status[3] = SENSOR, k, j // 3, j % 3
                return
        c_in = counters[0]
        if lat == 0:
            slot = old = 0
        else:
            slot = c_in % nbuf
            old = (c_in - lat) % nbuf if c_in >= lat else 0
        for j in range(6):
            state_buf[slot, j] = sensordata[j]
        for j in range(3):
            qv = state_buf[old, j]
            if quantum > 0.0:
                qv = np.round(qv / quantum) * quantum
            q_s[j] = qv + noise[row, j]
            qd_s[j] = state_buf[old, 3 + j] + noise[row, 3 + j]
        # ---- desired motion and computed torque (eq. 4.1)
        code = kernels.desired_kernel(
            dh_ik,
            off_pos,
            off_rot,
            ee_off,
            branch,
            min_sv,
            path,
            row,
            q_prev_des,
            des,
            rot,
            org,
            jac,
            jac_dot,
            pe,
            work,
        )
        if code != 0:
            status[0], status[1] = UNREACHABLE if code == 1 else SINGULAR, k
            return
        kernels.chain_kernel(off_pos, off_rot, gvec, q_s, qd_s, rot, org, chain)
        for j in range(3):
            cmd[j] = des[6 + j] + kp * (des[j] - q_s[j]) + kd * (des[3 + j] - qd_s[j])
        kernels.rnea_kernel(chain, ctrl_pi, 0, qd_s, cmd, tau)
        for j in range(3):
            ctrl[j] = tau[j]
        # ---- the push at the end-effector, and the ground truth J^T F (mj_jacSite)
        fx, fy, fz = force[row, 0], force[row, 1], force[row, 2]
        if fx != 0.0 or fy != 0.0 or fz != 0.0:
            rx = site_xpos[ee_id, 0] - xipos[body, 0]
            ry = site_xpos[ee_id, 1] - xipos[body, 1]
            rz = site_xpos[ee_id, 2] - xipos[body, 2]
            xfrc[body, 0], xfrc[body, 1], xfrc[body, 2] = fx, fy, fz
            xfrc[body, 3] = ry * fz - rz * fy
            xfrc[body, 4] = rz * fx - rx * fz
            xfrc[body, 5] = rx * fy - ry * fx
            if logged:
                _mj_jac_site(m_ptr, d_ptr, jacp.ctypes.data, jacr.ctypes.data, ee_id)
                for j in range(3):
                    log[L_TAUEXT, li, j] = jacp[0, j] * fx + jacp[1, j] * fy + jacp[2, j] * fz
        else:
            for j in range(6):
                xfrc[body, j] = 0.0
            if logged:
                for j in range(3):
                    log[L_TAUEXT, li, j] = 0.0
        if logged:
            for j in range(3):
                log[L_EE, li, j] = site_xpos[ee_id, j]
                log[L_Q, li, j] = qpos[j]
                log[L_QD, li, j] = qvel[j]
        _mj_step2(m_ptr, d_ptr)
        # ---- broken physics: bad ctrl (MuJoCo zeroes it), bad qacc (MuJoCo resets), or a non-finite state
        for w in range(n_warn):
            if warn[w] != 0:
                status[0], status[1], status[2], status[3] = PHYSICS, k, w, 2
                return
        for j in range(3):
            if not (math.isfinite(qpos[j]) and math.isfinite(qvel[j])):
                status[0], status[1], status[2], status[3] = PHYSICS, k, -1, 2
                return
        # ---- sensed torque (Sensors.sense_torque)
        for j in range(3):
            v = sensordata[6 + j]
            if not math.isfinite(v):
                status[0], status[1], status[2], status[3] = SENSOR, k, 2, j
                return
            torque_buf[slot, j] = v
        for j in range(3):
            tau_s[j] = torque_buf[old, j] + noise[row, 6 + j]
        counters[0] = c_in + 1
        if logged:
            for j in range(3):
                log[L_QS, li, j] = q_s[j]
                log[L_QDS, li, j] = qd_s[j]
                log[L_QDES, li, j] = des[j]
                log[L_QDDES, li, j] = des[3 + j]
                log[L_QDDDES, li, j] = des[6 + j]
                log[L_TAU, li, j] = tau[j]
                log[L_FORCE, li, j] = force[row, j]
                log[L_EEDES, li, j] = path[row, j]
        if k % dec != 0:
            continue
        # ---- detectors, on the sample (q_s, qd_s, tau_s) and the chain of (q_s, qd_s)
        i = counters[1]
        ts = (i + 1) * dt_det  # each detector's clock after taking the sample (Detector._advance)
        xi = i // every if i % every == 0 else -1  # row of the X_hat log, -1: not logged
        for j in range(3):
            det_q[i, j] = q_s[j]
        if n_ada > 0:  # the adaptive detectors' regressors; the momentum observers use them too
            kernels.momentum_regressor_kernel(chain, y_p)
            kernels.beta_regressor_kernel(chain, qd_s, y_b)
        for n in range(n_mom):
            if n_ada > 0:
                kernels.momentum_update_from_regressors(
                    mom_k, mom_pi, n, dt_det, y_p, y_b, tau_s, i == 0, mom_p0, mom_int, r_tmp
                )
            else:
                kernels.momentum_update(
                    mom_k, mom_pi, n, dt_det, chain, qd_s, tau_s, i == 0, mom_p0, mom_int, r_tmp, cmd, tmp
                )
            for j in range(3):
                det_r[mom_out[n], i, j] = r_tmp[j]
        if n_pap > 0 and i > 0:
            for j in range(3):
                cmd[j] = (qd_s[j] - qd_prev[j]) / dt_det  # the paper's differenced acceleration
            kernels.id_regressor_kernel(chain_prev, qd_prev, cmd, y_id)
        for n in range(n_pap):
            o = pap_out[n]
            if not math.isnan(pap_div[n, 1]):  # diverged earlier and recorded: silent from then on
                _write_nan(det_r, det_x, o, n_ada + n, i, xi, c)
                continue
            if i > 0:
                bad = kernels.paper_update(pap_cfg, n, dt_det, y_id, cols, tau_prev, pap_x, pap_rhat, r_tmp)
                if bad >= 0:
                    if pap_div[n, 0] == 0.0:
                        status[0], status[1], status[2], status[3] = PAPER_DIVERGED, k, n, bad
                        return
                    pap_div[n, 1], pap_div[n, 2], pap_div[n, 3] = i * dt_det, bad, pap_x[n, bad]
                    _write_nan(det_r, det_x, o, n_ada + n, i, xi, c)
                    continue
                for j in range(3):
                    det_r[o, i, j] = r_tmp[j]
                det_gate[o, i] = 1
            if xi >= 0:
                for b in range(c):
                    det_x[n_ada + n, xi, b] = pap_x[n, b]
        for n in range(n_ada):
            o = ada_out[n]
            if not math.isnan(ada_div[n, 1]):
                _write_nan(det_r, det_x, o, n, i, xi, c)
                continue
            if i > 0:
                res = kernels.adaptive_update(
                    ada_cfg,
                    ada_thr,
                    n,
                    dt_det,
                    ts,
                    y_p,
                    y_p_prev,
                    y_b_prev,
                    tau_prev,
                    cols,
                    ada_x,
                    ada_x0,
                    ada_phi,
                    ada_z,
                    ada_noise,
                    ada_timers,
                    r_tmp,
                    gram,
                )
                if res < 0:
                    if ada_div[n, 0] == 0.0:
                        status[0], status[1], status[2], status[3] = ADAPTIVE_DIVERGED, k, n, -2 - res
                        return
                    ada_div[n, 1], ada_div[n, 2], ada_div[n, 3] = i * dt_det, -2 - res, ada_x[n, -2 - res]
                    _write_nan(det_r, det_x, o, n, i, xi, c)
                    continue
                for j in range(3):
                    det_r[o, i, j] = r_tmp[j]
                det_gate[o, i] = res
            if xi >= 0:
                for b in range(c):
                    det_x[n, xi, b] = ada_x[n, b]
        # This sample becomes the previous one: the paper's differenced acceleration, the adaptive filter.
        if n_ada > 0:
            for j in range(3):
                for b in range(33):
                    y_p_prev[j, b] = y_p[j, b]
                    y_b_prev[j, b] = y_b[j, b]
        if n_pap > 0:
            for a in range(3):
                for b in range(CHAIN):
                    for m in range(6):
                        chain_prev[a, b, m] = chain[a, b, m]
        for j in range(3):
            qd_prev[j] = qd_s[j]
            tau_prev[j] = tau_s[j]
        counters[1] = i + 1


@numba.njit(cache=True)
def _write_nan(det_r, det_x, out_row, x_row, i, xi, c):
    """A diverged detector's sample: NaN residual and parameters (it is no longer running)."""
    for j in range(3):
        det_r[out_row, i, j] = np.nan
    if xi >= 0:
        for b in range(c):
            det_x[x_row, xi, b] = np.nan


@numba.njit(cache=True, error_model="numpy")
def _check_path(dh_ik, off_pos, off_rot, ee_off, branch, min_sv, rows, q0, out, rot, org, jac, jac_dot, pe, work):
    """Walk sampled path rows like JointTrajectory.check: (index of the first bad row or -1, its code)."""
    q_prev = q0.copy()
    for n in range(rows.shape[0]):
        code = kernels.desired_kernel(
            dh_ik, off_pos, off_rot, ee_off, branch, min_sv, rows, n, q_prev, out, rot, org, jac, jac_dot, pe, work
        )
        if code != 0:
            return n, code
    return -1, 0


def is_compiled() -> bool:
    """Whether numba's on-disk cache holds a step loop compiled from the current sources.

    Asks numba's own cache index (which is empty when the sources' stamp no longer matches); where a numba
    release lacks that private interface, falls back to looking for the index file.
    """
    try:
        return bool(_run_chunk._cache._cache_file._load_index())
    except (AttributeError, OSError):
        cache_dir = numba.config.CACHE_DIR or os.path.join(os.path.dirname(__file__), "__pycache__")
        return bool(glob.glob(os.path.join(cache_dir, "fast_episode._run_chunk*.nbi")))


def supported(plan) -> bool:
    """Whether the compiled loop can run this plan: one kinematic model for controller and detectors."""
    key = plan.kinematic_key(plan.controller_model.params)
    return all(plan.kinematic_key(m.params) == key for m in plan.detector_models)


@dataclass
class _Arrays:
    """Detector arrays for the compiled loop, built from the plan's detector instances."""

    mom: tuple
    pap: tuple
    ada: tuple
    cols: np.ndarray


def paper_row(cfg: PaperConfig) -> np.ndarray:
    """The kernel's settings row of a paper detector: [k1, k2, k3, lambda1, lambda2, divergence limit]."""
    return np.array([*cfg.k, cfg.lambda1, cfg.lambda2, cfg.divergence_limit])


def adaptive_row(cfg: AdaptiveConfig) -> np.ndarray:
    """The kernel's settings row of an adaptive detector (the layout of kernels.adaptive_update)."""
    row = [*cfg.k, cfg.gamma, cfg.lambda0, cfg.gate_ratio, cfg.holdoff_s, cfg.rearm_after_s, cfg.warmup_s]
    return np.array([*row, cfg.leakage, cfg.divergence_limit, cfg.dead_zone, cfg.noise_sigmas, cfg.noise_window_s])


def _detector_arrays(plan) -> _Arrays:
    c = plan.detector_models[0].base.size if plan.detector_models else 1
    cols = np.array(plan.detector_models[0].base.columns if plan.detector_models else [0], dtype=np.int64)
    mom, pap, ada = [], [], []
    for out, (spec, model) in enumerate(zip(plan.specs, plan.detector_models, strict=True)):
        cfg = spec.config
        if isinstance(cfg, MomentumConfig):
            mom.append((out, np.array(cfg.k), model.standard_parameters()))
        elif isinstance(cfg, PaperConfig):
            pap.append((out, paper_row(cfg), model.parameters(), spec.on_divergence == "record"))
        elif isinstance(cfg, AdaptiveConfig):
            record = spec.on_divergence == "record"
            ada.append((out, adaptive_row(cfg), np.array(spec.thresholds), model.parameters(), record))
    nm, npp, na = len(mom), len(pap), len(ada)
    mom_t = (
        np.array([m[1] for m in mom]).reshape(nm, 3),
        np.array([m[2] for m in mom]).reshape(nm, 33),
        np.zeros((nm, 3)),
        np.zeros((nm, 3)),
        np.array([m[0] for m in mom], dtype=np.int64),
    )
    pap_t = (
        np.array([p[1] for p in pap]).reshape(npp, 6),
        np.array([p[2] for p in pap]).reshape(npp, c),
        np.zeros((npp, 3)),
        np.array([p[0] for p in pap], dtype=np.int64),
        np.array([[float(p[3]), np.nan, -1.0, np.nan] for p in pap]).reshape(npp, 4),  # record, t, index, value
    )
    x0 = np.array([a[3] for a in ada]).reshape(na, c)
    ada_t = (
        np.array([a[1] for a in ada]).reshape(na, 14),
        np.array([a[2] for a in ada]).reshape(na, 3),
        x0.copy(),
        x0.copy(),
        np.zeros((na, 3, c)),
        np.zeros((na, 3)),
        np.zeros((na, 6)),
        np.tile(np.array([-np.inf, np.nan]), (na, 1)),
        np.array([a[0] for a in ada], dtype=np.int64),
        np.array([[float(a[4]), np.nan, -1.0, np.nan] for a in ada]).reshape(na, 4),
    )
    return _Arrays(mom_t, pap_t, ada_t, cols)


def _kinematics(model):
    p = model.params
    off_pos = model.kinematics.off_pos
    off_rot = model.kinematics.off_rot
    gvec = np.array([0.0, 0.0, -p.gravity])
    dh_ik = np.array([math.copysign(1.0, p.dh_alpha[0]), p.dh_a[1], p.dh_a[2], p.dh_d[1] + p.dh_d[2], p.dh_d[0]])
    return off_pos, off_rot, gvec, model.params.ee_offset(), dh_ik


def simulate(plan, progress: Callable[[float], None] | None = None) -> dict:
    """Run the plan's episode in the compiled loop; the same outputs as the reference loop."""
    sim, traj, dt = plan.sim, plan.trajectory, plan.dt
    n_steps, dec = plan.n_steps, plan.decimation
    off_pos, off_rot, gvec, ee_off, dh_ik = _kinematics(plan.controller_model)
    branch = np.array([traj.shoulder, traj.elbow])
    q0 = np.array(plan.config.arm.q_home)
    rot, org, jac, jac_dot, pe, work = (
        np.zeros((3, 3, 3)),
        np.zeros((3, 3)),
        np.zeros((3, 3)),
        np.zeros((3, 3)),
        np.zeros(3),
        np.zeros((6, 3)),
    )

    # The path, checked every 10 ms before anything runs (JointTrajectory.check).
    check_t = np.append(np.arange(0.0, plan.config.duration_s, 0.01), plan.config.duration_s)
    rows = sample_path(traj.path, check_t)
    finite = np.isfinite(rows).all(axis=1)
    if not finite.all():
        n = int(np.flatnonzero(~finite)[0])
        raise TrajectoryError(non_finite_path(float(check_t[n]), rows[n]))
    bad, code = _check_path(
        dh_ik,
        off_pos,
        off_rot,
        ee_off,
        branch,
        traj.min_singular_value,
        rows,
        q0,
        np.zeros(9),
        rot,
        org,
        jac,
        jac_dot,
        pe,
        work,
    )
    if bad >= 0:
        _raise_trajectory(code, check_t[bad], rows[bad, :3], traj.min_singular_value)

    arrays = _detector_arrays(plan)
    n_det = len(plan.specs)
    n_ada, n_pap = len(arrays.ada[0]), len(arrays.pap[0])
    m_det = plan.n_det
    c = arrays.cols.size
    log = np.zeros((len(LOG_FIELDS), plan.n_log, 3))
    det_r = np.zeros((n_det, m_det, 3))
    det_x = np.zeros((n_ada + n_pap, plan.n_param_log, c))
    det_gate = np.zeros((n_det, m_det), dtype=np.uint8)
    det_q = np.zeros((m_det, 3))
    lat = plan.config.sensors.latency_steps
    buffers = (np.zeros((lat + 1, 6)), np.zeros((lat + 1, 3)), q0.copy(), np.zeros(2, dtype=np.int64))
    chains = np.zeros((2, 3, kernels.CHAIN_ROWS, 6))
    regs = np.zeros((5, 3, 33))  # y_p, y_beta, their previous values, Y of the paper
    scratch = (
        rot,
        org,
        chains[0],
        chains[1],
        regs[0],
        regs[1],
        regs[2],
        regs[3],
        regs[4],
        jac,
        jac_dot,
        work,
        np.zeros((3, 3)),
        np.zeros((3, 3)),
        pe,
        np.zeros((3, 3)),
        np.zeros((7, 3)),
        np.zeros(9),
    )
    kin = (
        off_pos,
        off_rot,
        gvec,
        ee_off,
        dh_ik,
        branch,
        np.array(
            [
                dt,
                dt * dec,
                traj.min_singular_value,
                plan.sensors.quantum_rad,
                plan.config.gains.kp,
                plan.config.gains.kd,
            ]
        ),
    )
    model, data = sim.model, sim.data
    mj = (
        data.sensordata,
        data.ctrl,
        data.xfrc_applied,
        data.site_xpos,
        data.xipos,
        data.qpos,
        data.qvel,
        sim.warning_counts,
    )
    ee_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "ee")
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"link{N_JOINTS}")
    ids = np.array([ee_id, body, dec, lat, len(arrays.mom[0]), n_pap, n_ada, plan.log_every], dtype=np.int64)
    changes = plan.config.changes
    drift = (
        model.dof_damping,
        np.array(plan.config.arm.viscous_friction),
        np.array(changes.viscous_friction_rate),
        np.array([any(changes.viscous_friction_rate)]),
    )
    ptrs = np.array([model._address, data._address], dtype=np.uint64)
    ctrl_pi = plan.controller_model.standard_parameters()[None, :]
    status = np.zeros(4, dtype=np.int64)
    prev = (np.zeros(3), np.zeros(3))
    plan.reset()
    # Chunks of CHUNK_STEPS, split where the payload is attached (between chunks, by Python).
    splits = [plan.payload_step] if plan.payload_step is not None and plan.payload_step < n_steps else []
    bounds = sorted({*range(0, n_steps, CHUNK_STEPS), n_steps, *splits})
    for k0, k1 in itertools.pairwise(bounds):
        if k0 == plan.payload_step:
            plan.attach_payload()
        times = np.arange(k0, k1) * dt
        path = sample_path(traj.path, times)
        force = plan.force_rows(k0, k1)
        noise = plan.sensors.noise(k1 - k0)
        _run_chunk(
            k0,
            k1,
            ptrs,
            mj,
            ids,
            kin,
            ctrl_pi,
            drift,
            path,
            force,
            noise,
            buffers,
            scratch,
            prev,
            arrays.mom,
            arrays.pap,
            arrays.ada,
            arrays.cols,
            log,
            det_r,
            det_x,
            det_gate,
            det_q,
            status,
        )
        if status[0] != OK:
            _raise_status(plan, arrays, status, log, path, k0)
        if progress is not None:
            progress(k1 / n_steps)
    det_params = [None] * n_det
    diverged: list[tuple[float, str] | None] = [None] * n_det
    groups = ((arrays.ada[8], arrays.ada[9], 0), (arrays.pap[3], arrays.pap[4], n_ada))  # outputs, divergence, row
    for outs, div, offset in groups:
        for n, out in enumerate(outs):
            det_params[out] = det_x[offset + n]
            if not np.isnan(div[n, 1]):
                diverged[out] = (float(div[n, 1]), _divergence(plan, out, float(div[n, 1]), int(div[n, 2]), div[n, 3]))
    return {
        "log": {name: log[i] for i, name in enumerate(LOG_FIELDS)},
        "residuals": [det_r[i] for i in range(n_det)],
        "parameters": det_params,
        "adapting": [det_gate[i].astype(bool) for i in range(n_det)],
        "q_sensed": det_q,
        "diverged": diverged,
    }


def _raise_trajectory(code: int, t: float, p: np.ndarray, min_sv: float) -> None:
    point = np.round(p, 4).tolist()
    if code == UNREACHABLE:
        raise TrajectoryError(f"path point p({t:.3f} s) = {point} m is out of the arm's reach")
    raise TrajectoryError(
        f"path point p({t:.3f} s) = {point} m is singular for the arm (smallest singular value of J below {min_sv:g})"
    )


def _divergence(plan, out: int, t: float, index: int, value: float) -> str:
    """The reference detectors' divergence message, for detector ``out``."""
    spec, model = plan.specs[out], plan.detector_models[out]
    message = paper_divergence if spec.kind == "paper" else adaptive_divergence
    return message(spec.config, plan.dt * plan.decimation, t, index, model.base.names[index], float(value))


def _raise_status(plan, arrays: _Arrays, status: np.ndarray, log: np.ndarray, path: np.ndarray, k0: int) -> None:
    code, k, a, b = (int(v) for v in status)
    t = k * plan.dt
    if code == PHYSICS:
        info = int(plan.sim.data.warning[a].lastinfo) if a >= 0 else 0
        raise physics_error(k, t, a, info, plan.force_rows(k, k + 1)[0])
    if code == SENSOR:
        channel = ("position", "velocity", "torque")[a]
        value = plan.sim.data.sensordata[3 * a + b]
        raise SensorError(f"joint {b + 1} {channel} sensor read {float(value)} at t = {t:.3f} s")
    if code in (UNREACHABLE, SINGULAR):
        _raise_trajectory(code, t, path[k - k0, :3], plan.trajectory.min_singular_value)
    # status[2] counts detectors of that kind; the kernel left the diverged X_hat in place.
    outputs, x = (arrays.pap[3], arrays.pap[1]) if code == PAPER_DIVERGED else (arrays.ada[8], arrays.ada[2])
    raise DivergenceError(_divergence(plan, int(outputs[a]), t, b, x[a, b]))
