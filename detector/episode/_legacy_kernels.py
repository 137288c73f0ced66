r"""Compiled (numba) kernels of the hot path: kinematics, regressors, controller, detector updates.

The same mathematics as :mod:`detector.model.dynamics` and :mod:`detector.detectors`, which stay the plain numpy
reference, rewritten for speed and held to it by ``tests/test_fast.py``:

- no allocation per call: every output goes to a preallocated array;
- no array slices in the hot path (a slice view costs an atomic reference-count increment and decrement):
  6-vectors travel as tuples of floats (``_v6``), detector instances are addressed by index;
- the 6x10 products of :func:`detector.model.spatial.inertia_regressor` become the 10-vector
  ``s^T K(u)`` written out (:func:`_sk`), for ``s = [s_w; s_v]`` and ``u = [w; v]``:

.. math:: s^T K(u) = [\,s_v\cdot v,\; v\times s_\omega + s_v\times\omega,\;
          s_{\omega x}\omega_x,\; s_{\omega x}\omega_y + s_{\omega y}\omega_x,\; \dots,\; s_{\omega z}\omega_z\,]

The regressor blocks then read (``i >= j``, body i coordinates):

- ``Y_p[j, i]    = s_ij^T K(v_i)`` (eq. 3.2)
- ``Y[j, i]      = s_ij^T K(a_i - a_g) - (v_i x s_ij)^T K(v_i)`` (eq. 2.3, since ``s^T v x* = -(v x s)^T``)
- ``Y_beta[j, i] = -(v_j x s_ij)^T K(v_i) - s_ij^T K(a_g)`` (eq. 3.3)

A per-state "chain" array (3 x CHAIN_ROWS x 6) holds, for each body i, the rows ``S0..S0+2`` = s_i0..s_i2
(its body Jacobian columns), ``VJ..VJ+2`` = X_i v_0..v_2 (the velocity of body j in body i's coordinates,
``v_i`` itself at ``VJ + i``), ``AB0`` = its acceleration at zero joint acceleration and ``GB`` = gravity
``X_i a_g``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from detector import _numba_cache  # noqa: F401 - registers the cache locator before anything compiles

__all__ = [
    "CHAIN_ROWS",
    "chain_kernel",
    "momentum_regressor_kernel",
    "beta_regressor_kernel",
    "id_regressor_kernel",
    "rnea_kernel",
    "momentum_beta_kernel",
    "ee_kernel",
    "desired_kernel",
    "momentum_update",
    "momentum_update_from_regressors",
    "paper_update",
    "adaptive_update",
]

S0, VJ, AB0, GB = 0, 3, 6, 7
CHAIN_ROWS = 8
N = 3
FLUSH = 1e-150  # as detector.detectors.adaptive

# Strict IEEE arithmetic, no fast-math flags: with "contract" or "reassoc", LLVM fuses and reorders
# differently depending on how a kernel was inlined (compiled afresh in one process, loaded from numba's
# cache in another), and a sweep's results then depended on which worker ran a point, in the last bit.
jit = numba.njit(cache=True, error_model="numpy")
inline = numba.njit(cache=True, error_model="numpy", inline="always")


# ---------------------------------------------------------------- small value helpers
@inline
def _v6(a, i, r):
    """Row (i, r) of a 3-D array as a tuple of 6 floats."""
    return (a[i, r, 0], a[i, r, 1], a[i, r, 2], a[i, r, 3], a[i, r, 4], a[i, r, 5])


@inline
def _mcross(a, b):
    """Motion cross product ``a x b`` of 6-vectors (Featherstone's crm)."""
    return (
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
        a[4] * b[2] - a[5] * b[1] + a[1] * b[5] - a[2] * b[4],
        a[5] * b[0] - a[3] * b[2] + a[2] * b[3] - a[0] * b[5],
        a[3] * b[1] - a[4] * b[0] + a[0] * b[4] - a[1] * b[3],
    )


@inline
def _dot6(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] + a[4] * b[4] + a[5] * b[5]


@inline
def _sk(y, row, col, sign, s, u):
    """``y[row, col:col+10] += sign * s^T K(u)``."""
    sw0, sw1, sw2, sv0, sv1, sv2 = s
    w0, w1, w2, v0, v1, v2 = u
    y[row, col] += sign * (sv0 * v0 + sv1 * v1 + sv2 * v2)
    # h: v x s_w + s_v x w
    y[row, col + 1] += sign * ((v1 * sw2 - v2 * sw1) + (sv1 * w2 - sv2 * w1))
    y[row, col + 2] += sign * ((v2 * sw0 - v0 * sw2) + (sv2 * w0 - sv0 * w2))
    y[row, col + 3] += sign * ((v0 * sw1 - v1 * sw0) + (sv0 * w1 - sv1 * w0))
    y[row, col + 4] += sign * (sw0 * w0)
    y[row, col + 5] += sign * (sw0 * w1 + sw1 * w0)
    y[row, col + 6] += sign * (sw1 * w1)
    y[row, col + 7] += sign * (sw0 * w2 + sw2 * w0)
    y[row, col + 8] += sign * (sw1 * w2 + sw2 * w1)
    y[row, col + 9] += sign * (sw2 * w2)


@inline
def _inertia_times(pi, n, i, u):
    """``I_i u`` from body i's standard parameters ``pi[n, 10 i : 10 i + 10]``: [I_O w + h x v; m v + w x h]."""
    b = 10 * i
    m, hx, hy, hz = pi[n, b], pi[n, b + 1], pi[n, b + 2], pi[n, b + 3]
    ixx, ixy, iyy, ixz, iyz, izz = pi[n, b + 4], pi[n, b + 5], pi[n, b + 6], pi[n, b + 7], pi[n, b + 8], pi[n, b + 9]
    w0, w1, w2, v0, v1, v2 = u
    return (
        ixx * w0 + ixy * w1 + ixz * w2 + (hy * v2 - hz * v1),
        ixy * w0 + iyy * w1 + iyz * w2 + (hz * v0 - hx * v2),
        ixz * w0 + iyz * w1 + izz * w2 + (hx * v1 - hy * v0),
        m * v0 + (w1 * hz - w2 * hy),
        m * v1 + (w2 * hx - w0 * hz),
        m * v2 + (w0 * hy - w1 * hx),
    )


@inline
def _fcross_dot(s, v, f):
    """``s . (v x* f)`` for 6-vectors: ``v x* f = [w x n + v_l x f_l; w x f_l]``."""
    w0, w1, w2, l0, l1, l2 = v
    n0, n1, n2, f0, f1, f2 = f
    a0 = w1 * n2 - w2 * n1 + l1 * f2 - l2 * f1
    a1 = w2 * n0 - w0 * n2 + l2 * f0 - l0 * f2
    a2 = w0 * n1 - w1 * n0 + l0 * f1 - l1 * f0
    b0 = w1 * f2 - w2 * f1
    b1 = w2 * f0 - w0 * f2
    b2 = w0 * f1 - w1 * f0
    return s[0] * a0 + s[1] * a1 + s[2] * a2 + s[3] * b0 + s[4] * b1 + s[5] * b2


@inline
def _acceleration(chain, i, qdd):
    """Body i's spatial acceleration minus gravity at joint acceleration qdd: ``a_i - a_g``."""
    a0 = chain[i, AB0, 0] - chain[i, GB, 0]
    a1 = chain[i, AB0, 1] - chain[i, GB, 1]
    a2 = chain[i, AB0, 2] - chain[i, GB, 2]
    a3 = chain[i, AB0, 3] - chain[i, GB, 3]
    a4 = chain[i, AB0, 4] - chain[i, GB, 4]
    a5 = chain[i, AB0, 5] - chain[i, GB, 5]
    for j in range(i + 1):
        g = qdd[j]
        a0 += chain[i, S0 + j, 0] * g
        a1 += chain[i, S0 + j, 1] * g
        a2 += chain[i, S0 + j, 2] * g
        a3 += chain[i, S0 + j, 3] * g
        a4 += chain[i, S0 + j, 4] * g
        a5 += chain[i, S0 + j, 5] * g
    return (a0, a1, a2, a3, a4, a5)


@inline
def _solve3(a, b0, b1, b2):
    """``a^-1 b`` for a 3x3 matrix by Cramer's rule: (ok, x0, x1, x2), ok False if det(a) == 0."""
    c00 = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
    c01 = a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]
    c02 = a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]
    det = a[0, 0] * c00 + a[0, 1] * c01 + a[0, 2] * c02
    if det == 0.0:
        return False, 0.0, 0.0, 0.0
    c10 = a[0, 2] * a[2, 1] - a[0, 1] * a[2, 2]
    c11 = a[0, 0] * a[2, 2] - a[0, 2] * a[2, 0]
    c12 = a[0, 1] * a[2, 0] - a[0, 0] * a[2, 1]
    c20 = a[0, 1] * a[1, 2] - a[0, 2] * a[1, 1]
    c21 = a[0, 2] * a[1, 0] - a[0, 0] * a[1, 2]
    c22 = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
    return (
        True,
        (c00 * b0 + c10 * b1 + c20 * b2) / det,
        (c01 * b0 + c11 * b1 + c21 * b2) / det,
        (c02 * b0 + c12 * b1 + c22 * b2) / det,
    )


# ---------------------------------------------------------------- kinematics
@inline
def _poses(off_pos, off_rot, q, rot, org):
    """World rotation and origin of each body frame at q (as AnalyticModel._chain)."""
    for i in range(N):
        c, s = math.cos(q[i]), math.sin(q[i])
        for r in range(3):
            if i == 0:
                org[i, r] = off_pos[i, r]
                b0, b1, b2 = off_rot[i, r, 0], off_rot[i, r, 1], off_rot[i, r, 2]
            else:
                org[i, r] = org[i - 1, r] + (
                    rot[i - 1, r, 0] * off_pos[i, 0]
                    + rot[i - 1, r, 1] * off_pos[i, 1]
                    + rot[i - 1, r, 2] * off_pos[i, 2]
                )
                b0 = rot[i - 1, r, 0] * off_rot[i, 0, 0] + rot[i - 1, r, 1] * off_rot[i, 1, 0]
                b0 += rot[i - 1, r, 2] * off_rot[i, 2, 0]
                b1 = rot[i - 1, r, 0] * off_rot[i, 0, 1] + rot[i - 1, r, 1] * off_rot[i, 1, 1]
                b1 += rot[i - 1, r, 2] * off_rot[i, 2, 1]
                b2 = rot[i - 1, r, 0] * off_rot[i, 0, 2] + rot[i - 1, r, 1] * off_rot[i, 1, 2]
                b2 += rot[i - 1, r, 2] * off_rot[i, 2, 2]
            # times Rz(q_i)
            rot[i, r, 0] = b0 * c + b1 * s
            rot[i, r, 1] = -b0 * s + b1 * c
            rot[i, r, 2] = b2


@jit
def chain_kernel(off_pos, off_rot, gvec, q, qd, rot, org, chain):
    """Fill the chain of state (q, qd) and the poses ``rot``/``org`` (world).

    ``off_pos[i]``, ``off_rot[i]``: the fixed transform from body i-1 to body i before its joint turns
    (``Tz(d) Tx(a) Rx(alpha)`` of joint i-1; identity for body 0). ``gvec``: gravity (world) [m/s^2].
    """
    _poses(off_pos, off_rot, q, rot, org)
    for i in range(N):
        for j in range(N):
            for m in range(6):
                chain[i, S0 + j, m] = 0.0
        for j in range(i + 1):
            # s_ij = [R_i^T z_j; R_i^T (z_j x (o_i - o_j))]
            dx, dy, dz = org[i, 0] - org[j, 0], org[i, 1] - org[j, 1], org[i, 2] - org[j, 2]
            zx, zy, zz = rot[j, 0, 2], rot[j, 1, 2], rot[j, 2, 2]
            lx, ly, lz = zy * dz - zz * dy, zz * dx - zx * dz, zx * dy - zy * dx
            for m in range(3):
                chain[i, S0 + j, m] = rot[i, 0, m] * zx + rot[i, 1, m] * zy + rot[i, 2, m] * zz
                chain[i, S0 + j, 3 + m] = rot[i, 0, m] * lx + rot[i, 1, m] * ly + rot[i, 2, m] * lz
        # X_i v_j = sum_{l <= j} s_il qd_l (for j > i the sum stops at i; unused)
        for m in range(6):
            acc = 0.0
            for j in range(N):
                if j <= i:
                    acc += chain[i, S0 + j, m] * qd[j]
                chain[i, VJ + j, m] = acc
        # a0_i = sum_{j <= i} (X_i v_j) x s_ij qd_j
        a0 = a1 = a2 = a3 = a4 = a5 = 0.0
        for j in range(i + 1):
            c = _mcross(_v6(chain, i, VJ + j), _v6(chain, i, S0 + j))
            g = qd[j]
            a0 += c[0] * g
            a1 += c[1] * g
            a2 += c[2] * g
            a3 += c[3] * g
            a4 += c[4] * g
            a5 += c[5] * g
        chain[i, AB0, 0], chain[i, AB0, 1], chain[i, AB0, 2] = a0, a1, a2
        chain[i, AB0, 3], chain[i, AB0, 4], chain[i, AB0, 5] = a3, a4, a5
        for m in range(3):
            chain[i, GB, m] = 0.0
            chain[i, GB, 3 + m] = rot[i, 0, m] * gvec[0] + rot[i, 1, m] * gvec[1] + rot[i, 2, m] * gvec[2]


# ---------------------------------------------------------------- regressors and dynamics
@jit
def momentum_regressor_kernel(chain, y):
    """Standard Y_p (3 x 33): ``p = Y_p pi``; friction columns are zero."""
    y[:, :] = 0.0
    for i in range(N):
        vi = _v6(chain, i, VJ + i)
        for j in range(i + 1):
            _sk(y, j, 10 * i, 1.0, _v6(chain, i, S0 + j), vi)


@jit
def beta_regressor_kernel(chain, qd, y):
    """Standard Y_beta (3 x 33): ``beta = G + tau_f - C^T qd = Y_beta pi``."""
    y[:, :] = 0.0
    for i in range(N):
        vi = _v6(chain, i, VJ + i)
        gi = _v6(chain, i, GB)
        for j in range(i + 1):
            s = _v6(chain, i, S0 + j)
            _sk(y, j, 10 * i, -1.0, _mcross(_v6(chain, i, VJ + j), s), vi)
            _sk(y, j, 10 * i, -1.0, s, gi)
    for j in range(N):
        y[j, 10 * N + j] = qd[j]


@jit
def id_regressor_kernel(chain, qd, qdd, y):
    """Standard Y (3 x 33) of eq. 2.3 at acceleration qdd: ``tau = Y pi``."""
    y[:, :] = 0.0
    for i in range(N):
        acc = _acceleration(chain, i, qdd)
        vi = _v6(chain, i, VJ + i)
        for j in range(i + 1):
            s = _v6(chain, i, S0 + j)
            _sk(y, j, 10 * i, 1.0, s, acc)
            _sk(y, j, 10 * i, -1.0, _mcross(vi, s), vi)
    for j in range(N):
        y[j, 10 * N + j] = qd[j]


@jit
def rnea_kernel(chain, pi, n, qd, qdd, tau):
    """Inverse dynamics ``tau = M qdd + C qd + G + f_v qd`` with standard parameters ``pi[n]`` (eq. 2.1)."""
    for j in range(N):
        tau[j] = pi[n, 10 * N + j] * qd[j]
    for i in range(N):
        vi = _v6(chain, i, VJ + i)
        ia = _inertia_times(pi, n, i, _acceleration(chain, i, qdd))
        iv = _inertia_times(pi, n, i, vi)
        for j in range(i + 1):
            s = _v6(chain, i, S0 + j)
            tau[j] += _dot6(s, ia) + _fcross_dot(s, vi, iv)


@jit
def momentum_beta_kernel(chain, pi, n, qd, p, beta):
    """``p = M qd`` (eq. 3.2) and ``beta = G + tau_f - C^T qd`` (eq. 3.3) with standard parameters ``pi[n]``."""
    for j in range(N):
        p[j] = 0.0
        beta[j] = pi[n, 10 * N + j] * qd[j]
    for i in range(N):
        h = _inertia_times(pi, n, i, _v6(chain, i, VJ + i))  # h_i = I_i v_i
        w = _inertia_times(pi, n, i, _v6(chain, i, GB))  # I_i a_g
        for j in range(i + 1):
            s = _v6(chain, i, S0 + j)
            p[j] += _dot6(s, h)
            beta[j] += _fcross_dot(s, _v6(chain, i, VJ + j), h) - _dot6(s, w)


# ---------------------------------------------------------------- end-effector and desired motion
@inline
def _ee_jacobian(rot, org, ee_off, p, jac):
    """End-effector position p (world) and position Jacobian, from the poses."""
    for r in range(3):
        p[r] = (
            org[N - 1, r] + rot[N - 1, r, 0] * ee_off[0] + rot[N - 1, r, 1] * ee_off[1] + rot[N - 1, r, 2] * ee_off[2]
        )
    for j in range(N):
        zx, zy, zz = rot[j, 0, 2], rot[j, 1, 2], rot[j, 2, 2]
        rx, ry, rz = p[0] - org[j, 0], p[1] - org[j, 1], p[2] - org[j, 2]
        jac[0, j] = zy * rz - zz * ry
        jac[1, j] = zz * rx - zx * rz
        jac[2, j] = zx * ry - zy * rx


@inline
def _ee_jacobian_dot(rot, org, p, qd0, qd1, qd2, jac_dot, work):
    """Time derivative of the position Jacobian along qd, from the poses; ``work``: scratch (6, 3).

    Rows 0-2 of ``work``: angular velocity of body j; rows 3-5: velocity of its origin (world).
    """
    for r in range(3):
        work[0, r] = rot[0, r, 2] * qd0
        work[1, r] = work[0, r] + rot[1, r, 2] * qd1
        work[2, r] = work[1, r] + rot[2, r, 2] * qd2
        work[N, r] = 0.0
    for j in range(1, N):
        # o_j - o_{j-1} is fixed in body j-1: its rate is w_{j-1} x (o_j - o_{j-1})
        d0, d1, d2 = org[j, 0] - org[j - 1, 0], org[j, 1] - org[j - 1, 1], org[j, 2] - org[j - 1, 2]
        a0, a1, a2 = work[j - 1, 0], work[j - 1, 1], work[j - 1, 2]
        work[N + j, 0] = work[N + j - 1, 0] + a1 * d2 - a2 * d1
        work[N + j, 1] = work[N + j - 1, 1] + a2 * d0 - a0 * d2
        work[N + j, 2] = work[N + j - 1, 2] + a0 * d1 - a1 * d0
    e0, e1, e2 = p[0] - org[N - 1, 0], p[1] - org[N - 1, 1], p[2] - org[N - 1, 2]
    a0, a1, a2 = work[N - 1, 0], work[N - 1, 1], work[N - 1, 2]
    pd0 = work[2 * N - 1, 0] + a1 * e2 - a2 * e1
    pd1 = work[2 * N - 1, 1] + a2 * e0 - a0 * e2
    pd2 = work[2 * N - 1, 2] + a0 * e1 - a1 * e0
    for j in range(N):
        zx, zy, zz = rot[j, 0, 2], rot[j, 1, 2], rot[j, 2, 2]
        rx, ry, rz = p[0] - org[j, 0], p[1] - org[j, 1], p[2] - org[j, 2]
        a0, a1, a2 = work[j, 0], work[j, 1], work[j, 2]
        # z_dot = w_j x z_j; J_dot col = z_dot x (p - o_j) + z x (p_dot - o_dot_j)
        c0, c1, c2 = a1 * zz - a2 * zy, a2 * zx - a0 * zz, a0 * zy - a1 * zx
        u0, u1, u2 = pd0 - work[N + j, 0], pd1 - work[N + j, 1], pd2 - work[N + j, 2]
        jac_dot[0, j] = (c1 * rz - c2 * ry) + (zy * u2 - zz * u1)
        jac_dot[1, j] = (c2 * rx - c0 * rz) + (zz * u0 - zx * u2)
        jac_dot[2, j] = (c0 * ry - c1 * rx) + (zx * u1 - zy * u0)


@jit
def ee_kernel(off_pos, off_rot, ee_off, q, qd, rot, org, p, jac, jac_dot, work):
    """End-effector position p (world), position Jacobian J and its time derivative along qd.

    ``work``: scratch, at least (6, 3).
    """
    _poses(off_pos, off_rot, q, rot, org)
    _ee_jacobian(rot, org, ee_off, p, jac)
    _ee_jacobian_dot(rot, org, p, qd[0], qd[1], qd[2], jac_dot, work)


@inline
def _min_singular_value(a):
    """Smallest singular value of a 3x3 matrix: sqrt of the least eigenvalue of a^T a (Smith 1961)."""
    s00 = a[0, 0] * a[0, 0] + a[1, 0] * a[1, 0] + a[2, 0] * a[2, 0]
    s11 = a[0, 1] * a[0, 1] + a[1, 1] * a[1, 1] + a[2, 1] * a[2, 1]
    s22 = a[0, 2] * a[0, 2] + a[1, 2] * a[1, 2] + a[2, 2] * a[2, 2]
    s01 = a[0, 0] * a[0, 1] + a[1, 0] * a[1, 1] + a[2, 0] * a[2, 1]
    s02 = a[0, 0] * a[0, 2] + a[1, 0] * a[1, 2] + a[2, 0] * a[2, 2]
    s12 = a[0, 1] * a[0, 2] + a[1, 1] * a[1, 2] + a[2, 1] * a[2, 2]
    tr3 = (s00 + s11 + s22) / 3.0
    p1 = s01 * s01 + s02 * s02 + s12 * s12
    p2 = (s00 - tr3) ** 2 + (s11 - tr3) ** 2 + (s22 - tr3) ** 2 + 2.0 * p1
    if p2 <= 0.0:
        return math.sqrt(max(tr3, 0.0))
    pp = math.sqrt(p2 / 6.0)
    b00, b11, b22 = (s00 - tr3) / pp, (s11 - tr3) / pp, (s22 - tr3) / pp
    b01, b02, b12 = s01 / pp, s02 / pp, s12 / pp
    det_b = b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02)
    half = min(max(det_b / 2.0, -1.0), 1.0)
    smallest = tr3 + 2.0 * pp * math.cos(math.acos(half) / 3.0 + 2.0 * math.pi / 3.0)
    return math.sqrt(max(smallest, 0.0))


@jit
def desired_kernel(
    dh, off_pos, off_rot, ee_off, branch, min_sv, path, row, q_prev, out, rot, org, jac, jac_dot, pe, work
):
    """Desired (q, qd, qdd) from path sample ``path[row] = (p, p_dot, p_ddot)`` (JointTrajectory.__call__).

    Closed-form elbow IK on the branch ``branch = [shoulder, elbow]``, each angle the 2 pi multiple nearest
    ``q_prev``; ``qd = J^-1 p_dot``, ``qdd = J^-1 (p_ddot - J_dot qd)``. ``dh = [sigma, a2, a3, lateral
    offset, d1]``; ``pe`` (3), ``work`` (6, 3): scratch. Writes ``out`` (9) and ``q_prev``; returns 0, or 1 (out of
    reach) or 2 (singular: smallest singular value of J below min_sv).
    """
    sigma, a2, a3, lateral, d1 = dh[0], dh[1], dh[2], dh[3], dh[4]
    x, y, z = path[row, 0], path[row, 1], path[row, 2]
    rr = x * x + y * y - lateral * lateral
    if rr < 0.0:
        return 1
    r = branch[0] * math.sqrt(rr)
    q1 = math.atan2(y, x) - math.atan2(-sigma * lateral, r)
    zz = sigma * (z - d1)
    c3 = (r * r + zz * zz - a2 * a2 - a3 * a3) / (2.0 * a2 * a3)
    if abs(c3) > 1.0:
        return 1
    q3 = branch[1] * math.acos(c3)
    q2 = math.atan2(zz, r) - math.atan2(a3 * math.sin(q3), a2 + a3 * math.cos(q3))
    two_pi = 2 * math.pi
    q1 -= two_pi * np.round(q1 / two_pi)  # math.remainder(q, 2 pi), which numba lacks
    q2 -= two_pi * np.round(q2 / two_pi)
    out[0] = q1 + two_pi * np.round((q_prev[0] - q1) / two_pi)
    out[1] = q2 + two_pi * np.round((q_prev[1] - q2) / two_pi)
    out[2] = q3 + two_pi * np.round((q_prev[2] - q3) / two_pi)
    _poses(off_pos, off_rot, out, rot, org)
    _ee_jacobian(rot, org, ee_off, pe, jac)
    # sigma_min >= |det J| / (sigma_1 sigma_2) >= 2 |det J| / |J|_F^2: the exact value only when needed.
    frob = 0.0
    for a in range(3):
        for b in range(3):
            frob += jac[a, b] * jac[a, b]
    det = (
        jac[0, 0] * (jac[1, 1] * jac[2, 2] - jac[1, 2] * jac[2, 1])
        - jac[0, 1] * (jac[1, 0] * jac[2, 2] - jac[1, 2] * jac[2, 0])
        + jac[0, 2] * (jac[1, 0] * jac[2, 1] - jac[1, 1] * jac[2, 0])
    )
    if 2.0 * abs(det) < min_sv * frob and _min_singular_value(jac) < min_sv:
        return 2
    ok, qd0, qd1, qd2 = _solve3(jac, path[row, 3], path[row, 4], path[row, 5])
    if not ok:
        return 2
    out[3], out[4], out[5] = qd0, qd1, qd2
    _ee_jacobian_dot(rot, org, pe, qd0, qd1, qd2, jac_dot, work)
    b0 = path[row, 6] - (jac_dot[0, 0] * qd0 + jac_dot[0, 1] * qd1 + jac_dot[0, 2] * qd2)
    b1 = path[row, 7] - (jac_dot[1, 0] * qd0 + jac_dot[1, 1] * qd1 + jac_dot[1, 2] * qd2)
    b2 = path[row, 8] - (jac_dot[2, 0] * qd0 + jac_dot[2, 1] * qd1 + jac_dot[2, 2] * qd2)
    _, out[6], out[7], out[8] = _solve3(jac, b0, b1, b2)
    q_prev[0], q_prev[1], q_prev[2] = out[0], out[1], out[2]
    return 0


# ---------------------------------------------------------------- detector updates
@jit
def momentum_update(k_gain, pi, n, dt, chain, qd, tau, first, p0, integral, r_out, p, beta):
    """Momentum observer instance n (detector.detectors.momentum): ``r = K (p - p0 - sum(tau - beta + r) dt)``."""
    momentum_beta_kernel(chain, pi, n, qd, p, beta)
    for j in range(N):
        if first:
            p0[n, j] = p[j]
        r = k_gain[n, j] * (p[j] - p0[n, j] - integral[n, j])
        r_out[j] = r
        integral[n, j] += dt * (tau[j] - beta[j] + r)


@jit
def momentum_update_from_regressors(k_gain, pi, n, dt, y_p, y_b, tau, first, p0, integral, r_out):
    """:func:`momentum_update` with ``p = Y_p pi`` and ``beta = Y_beta pi`` from regressors already at hand
    (the adaptive detectors' of the same sample), which costs a few dot products instead of a chain pass."""
    for j in range(N):
        p = 0.0
        beta = 0.0
        for col in range(y_p.shape[1]):
            p += y_p[j, col] * pi[n, col]
            beta += y_b[j, col] * pi[n, col]
        if first:
            p0[n, j] = p
        r = k_gain[n, j] * (p - p0[n, j] - integral[n, j])
        r_out[j] = r
        integral[n, j] += dt * (tau[j] - beta + r)


@jit
def paper_update(cfg, n, dt, y_std, cols, tau_prev, x, r_hat, r_out):
    """Paper instance n (detector.detectors.paper) given ``y_std = Y(q_{k-1}, qd_{k-1}, qdd)``.

    ``cfg[n] = [k1, k2, k3, lambda1, lambda2, divergence limit]``; reports ``r_out = -r_hat``. Returns the
    index of the first parameter beyond the divergence limit (or not finite), -1 if none.
    """
    c = cols.shape[0]
    l1, l2 = cfg[n, 3], cfg[n, 4]
    rd0 = rd1 = rd2 = 0.0
    for j in range(N):
        acc = tau_prev[j]
        for b in range(c):
            acc -= y_std[j, cols[b]] * x[n, b]
        rd = cfg[n, j] * (acc - r_hat[n, j])
        if j == 0:
            rd0 = rd
        elif j == 1:
            rd1 = rd
        else:
            rd2 = rd
    rh0, rh1, rh2 = r_hat[n, 0], r_hat[n, 1], r_hat[n, 2]
    bad = -1
    for b in range(c):
        col = cols[b]
        y0, y1, y2 = y_std[0, col], y_std[1, col], y_std[2, col]
        g = (y0 * rh0 / l1 + y0 * rd0 / l2) + (y1 * rh1 / l1 + y1 * rd1 / l2) + (y2 * rh2 / l1 + y2 * rd2 / l2)
        x[n, b] += dt * g
        if bad < 0 and not (abs(x[n, b]) <= cfg[n, 5]):
            bad = b
    r_hat[n, 0] = rh0 + dt * rd0
    r_hat[n, 1] = rh1 + dt * rd1
    r_hat[n, 2] = rh2 + dt * rd2
    for j in range(N):
        r_out[j] = -r_hat[n, j]
    return bad


@jit
def adaptive_update(
    cfg, thresholds, n, dt, t, y_p, y_p_prev, y_b_prev, tau_prev, cols, x, x0, phi, z, noise, timers, r_out, gram
):
    """Adaptive instance n (detector.detectors.adaptive), one sample after its first.

    ``cfg[n] = [k1, k2, k3, gamma, lambda0, eta, holdoff, rearm, warmup, leakage, divergence limit,
    dead zone, noise sigmas, noise window]`` (fast_episode.adaptive_row); ``noise[n] = [previous r (3),
    noise variance (3)]``; ``timers[n] = [last_suspect, suspect_since (nan = none)]``; ``gram``: scratch
    (3, 3). Returns 1 if it adapted, 0 if not, and -2 - b if parameter b left the divergence limit.
    """
    c = cols.shape[0]
    for j in range(N):
        kj = cfg[n, j]
        for b in range(c):
            col = cols[b]
            v = phi[n, j, b] + kj * ((y_p[j, col] - y_p_prev[j, col]) + dt * (y_b_prev[j, col] - phi[n, j, b]))
            if abs(v) < FLUSH:
                v = 0.0
            phi[n, j, b] = v
        z[n, j] += kj * dt * (tau_prev[j] - z[n, j])
    suspect = False
    lively = False  # some residual is outside the dead zone
    for j in range(N):
        acc = -z[n, j]
        for b in range(c):
            acc += phi[n, j, b] * x[n, b]
        r_out[j] = acc
        if abs(acc) > cfg[n, 5] * thresholds[n, j]:
            suspect = True
        step = acc - noise[n, j]
        noise[n, 3 + j] += dt / cfg[n, 13] * (0.5 * step * step - noise[n, 3 + j])
        noise[n, j] = acc
        if abs(acc) > max(cfg[n, 11] * thresholds[n, j], cfg[n, 12] * math.sqrt(noise[n, 3 + j])):
            lively = True
    # The gate, as AdaptiveResidual._gate.
    if t <= cfg[n, 8]:
        adapt = True
    else:
        if suspect:
            if math.isnan(timers[n, 1]):
                timers[n, 1] = t
            timers[n, 0] = t
        if t - timers[n, 0] >= cfg[n, 6]:
            timers[n, 1] = math.nan
            adapt = True
        else:
            adapt = (not math.isnan(timers[n, 1])) and t - timers[n, 1] >= cfg[n, 7]
    if not (adapt and lively):
        return 0
    for a in range(N):
        for b2 in range(a, N):  # symmetric: the upper triangle, mirrored
            acc = 0.0
            for b in range(c):
                acc += phi[n, a, b] * phi[n, b2, b]
            gram[a, b2] = acc + (cfg[n, 4] if a == b2 else 0.0)
            gram[b2, a] = gram[a, b2]
    _, s0, s1, s2 = _solve3(gram, r_out[0], r_out[1], r_out[2])
    gamma, leak, limit = cfg[n, 3], cfg[n, 9], cfg[n, 10]
    bad = -1
    for b in range(c):
        step = phi[n, 0, b] * s0 + phi[n, 1, b] * s1 + phi[n, 2, b] * s2
        x[n, b] -= dt * (gamma * step + leak * (x[n, b] - x0[n, b]))
        if bad < 0 and not (abs(x[n, b]) <= limit):
            bad = b
    return 1 if bad < 0 else -2 - bad
