r"""The analytic model's equations, written once for any serial chain of n revolute joints and compiled.

Spatial vector algebra over the chain (Featherstone 2008), 6-vectors ``[angular; linear]``. Every body
``i`` has a joint screw ``S_i`` (world), a world-to-body motion transform ``X_i`` and a constant spatial
inertia ``I_i`` from its 10 standard parameters ``pi_i``. With ``s_ij = X_i S_j`` (column j of body i's
body Jacobian), ``v_i = sum_{j<=i} S_j qd_j`` and ``a_i = sum_{j<=i} (S_j qdd_j + v_j x S_j qd_j)``:

.. math::

    M_{jk} &= \sum_{i \ge \max(j,k)} s_{ij}^T I_i s_{ik} + \delta_{jk} I_{a,j}              \\
    \tau_j &= \sum_{i \ge j} s_{ij}^T \big(I_i (a_i - a_g) + v_i \times^* I_i v_i\big) + I_{a,j}\ddot q_j
             + \tau_{f,j} \quad\text{(eq. 2.1, } \tau_{ext}=0)                             \\
    \tau_{f,j} &= f_{v,j}\dot q_j + f_{c,j} \tanh(\dot q_j / w)
             \quad\text{(eq. 2.2, and a smooth Coulomb term)}                              \\
    G_j    &= -\sum_{i \ge j} s_{ij}^T I_i a_g                                             \\
    C_{jk} &= \sum_{i \ge \max(j,k)} s_{ij}^T \big(I_i (v_k \times s_{ik}) + B(I_i, v_i) s_{ik}\big)
             \quad\text{(Echeandia \& Wensing 2021, eq. 19)}                               \\
    p_j    &= \sum_{i \ge j} s_{ij}^T I_i v_i + I_{a,j}\dot q_j \quad\text{(eq. 3.2, } p = M\dot q) \\
    \beta_j &= \sum_{i \ge j} s_{ij}^T \big(v_j \times^* I_i v_i - I_i a_g\big) + \tau_{f,j}
             = G + \tau_f - C^T \dot q \quad\text{(eq. 3.3)}

where ``a_g = [0; g]``, ``I_a,j`` is joint j's armature (the reflected rotor inertia, constant, so it adds
to M's diagonal and nothing to C or beta), every quantity of the i-th term is in body i's coordinates, and
``B(I, v) u = (v x* I u - I (v x u) + u x* I v) / 2`` makes ``M_dot - 2C`` skew-symmetric (eq. 3.1).
The last line follows from ``p_dot_j = S_dot_j . H_j + S_j . H_dot_j`` with ``H_j`` the momentum of the
subtree from body j and ``S_dot_j = v_j x S_j``.

Each sum is linear in ``pi_i`` through ``I u = K(u) pi``; the 10-vector ``s^T K(u)`` written out
(:func:`_k10`) gives the regressors over the *standard* parameters (``i >= j``, body i coordinates):

- ``Y_p[j, i]    = s_ij^T K(v_i)`` (eq. 3.2)
- ``Y[j, i]      = s_ij^T K(a_i - a_g) - (v_i x s_ij)^T K(v_i)`` (eq. 2.3, since ``s^T v x* = -(v x s)^T``)
- ``Y_beta[j, i] = -(v_j x s_ij)^T K(v_i) - s_ij^T K(a_g)`` (eq. 3.3)

The standard parameter vector is ``pi = [pi_1 .. pi_n, f_v1 .. f_vn, f_c1 .. f_cn, I_a1 .. I_an]`` (13 n
numbers; per link ``[m, m c (3), I_O (6)]`` in Pinocchio's order); the friction columns of Y and Y_beta are
``diag(qd)`` and ``diag(tanh(qd / w))``, those of Y_p zero; the armature columns are ``diag(qdd)`` in Y,
``diag(qd)`` in Y_p and zero in Y_beta.

The Coulomb term is not in the paper (its eq. 2.2 is viscous): ``f_c sign(qd)`` smoothed as
``f_c tanh(qd / w)`` with the width :data:`COULOMB_WIDTH_RAD_S`, so that the regressor stays continuous in
qd and the adaptation can learn ``f_c`` like any base parameter.

A per-state *chain* array (n x (2n + 2) x 6) holds, for each body i, the rows ``0..i`` = s_i0..s_ii
(rows beyond i are not used), ``n..n+i`` = X_i v_0..v_i (the velocity of body j in body i's coordinates, ``v_i``
itself at ``n + i``), ``2n`` = its acceleration at zero joint acceleration and ``2n + 1`` = ``X_i a_g``.

Written for speed without a second copy: no allocation per call (every output goes to an array the
caller owns), 6-vectors as tuples of floats rather than array slices, strict IEEE arithmetic (no
fast-math: with it, LLVM fuses differently depending on how a kernel was inlined, and a sweep's results
depended, in the last bit, on which worker ran a point). Compiled once and cached on disk.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from detector import _numba_cache  # noqa: F401 - registers the cache locator before anything compiles

__all__ = [
    "COULOMB_WIDTH_RAD_S",
    "Kinematics",
    "chain_rows",
    "standard_size",
    "poses",
    "chain",
    "rnea",
    "friction",
    "momentum_beta",
    "mass_matrix",
    "coriolis_matrix",
    "gravity_torque",
    "momentum_regressor",
    "beta_regressor",
    "id_regressor",
    "point_jacobian",
    "point_jacobian_dot",
    "point_positions",
    "point_jacobians",
    "poses_many",
    "regressor_support",
    "solve_spd",
    "jit",
    "counted",
    "inline",
]

COULOMB_WIDTH_RAD_S = 0.02
"""w [rad/s], the width of the smooth sign ``tanh(qd / w)`` of the Coulomb term.

Narrow enough that the term is the full level (``tanh >= 0.96``) above 2 w = 0.04 rad/s, where the
built-in paths and excitations spend nearly all their time, and close to the friction of real joints,
whose sign changes over a few 0.01 rad/s (the Panda's identified sigmoids, Gaz et al. 2019: 0.06 to
0.2 rad/s to 90 %). Wide enough against velocity noise: at the default noise (2e-3 rad/s, one tenth of w)
a sensed velocity near 0 moves the term by about 0.1 f_c per standard deviation, not by 2 f_c as a hard
sign would."""

# The kernels the step loop calls allocate nothing, so they are compiled without numba's reference
# counting (``_nrt=False``): every use of an array or of a record of arrays would otherwise be an atomic
# increment and decrement, which cost about as much as the arithmetic of a small arm. The caller (Python,
# or compiled code) holds the arrays for the call, and the compiler refuses an allocation. What needs the
# counts (typed lists, or scratch allocated by a batch helper called from Python) is ``counted``; both
# say their setting outright, since a function numba compiles for a caller otherwise inherits the caller's.
jit = numba.njit(cache=True, error_model="numpy", _nrt=False)
counted = numba.njit(cache=True, error_model="numpy", _nrt=True)
inline = numba.njit(cache=True, error_model="numpy", inline="always")


class Kinematics(NamedTuple):
    """The fixed geometry of a chain, as arrays the kernels read.

    Attributes:
        off_pos: (n, 3) origin of body i in body i-1 before joint i turns [m] (world for body 0).
        off_rot: (n, 3, 3) orientation of body i in body i-1 before joint i turns.
        axis: (n, 3) unit hinge axis of joint i in body i.
        gravity: (3,) gravity in world coordinates [m/s^2].
    """

    off_pos: np.ndarray
    off_rot: np.ndarray
    axis: np.ndarray
    gravity: np.ndarray


def chain_rows(n: int) -> int:
    """Rows per body of a chain array: n Jacobian columns, n velocities, bias acceleration, gravity."""
    return 2 * n + 2


def standard_size(n: int) -> int:
    """Standard parameters of an n-joint arm: 10 inertial per link (Pinocchio's order), then n viscous
    levels f_v, n Coulomb levels f_c and n armatures I_a."""
    return 13 * n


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
def _k10(s, u):
    """The ten coefficients of body i's standard parameters (m, h, I_O) in ``s^T I_i u``, for ``s = [s_w;
    s_v]`` and ``u = [w; v]``: ``s^T K(u)``, a row block of the regressors."""
    sw0, sw1, sw2, sv0, sv1, sv2 = s
    w0, w1, w2, v0, v1, v2 = u
    return (
        sv0 * v0 + sv1 * v1 + sv2 * v2,
        # h: v x s_w + s_v x w
        (v1 * sw2 - v2 * sw1) + (sv1 * w2 - sv2 * w1),
        (v2 * sw0 - v0 * sw2) + (sv2 * w0 - sv0 * w2),
        (v0 * sw1 - v1 * sw0) + (sv0 * w1 - sv1 * w0),
        sw0 * w0,
        sw0 * w1 + sw1 * w0,
        sw1 * w1,
        sw0 * w2 + sw2 * w0,
        sw1 * w2 + sw2 * w1,
        sw2 * w2,
    )


@inline
def _put(y, row, col, e):
    """``y[row, col:col+10] = e``."""
    for c in range(10):
        y[row, col + c] = e[c]


@inline
def _put2(y, row, col, a, e, b, f):
    """``y[row, col:col+10] = a e + b f``."""
    for c in range(10):
        y[row, col + c] = a * e[c] + b * f[c]


@inline
def _zero_off_support(y, n):
    """Zeros into link i's columns in the rows after i and into the whole friction and armature blocks of
    a standard regressor (n x 13n); the caller then writes the rest, link i's columns in rows j <= i, and
    the blocks' diagonals that are not zero. Every entry is written on every call, the link blocks once:
    adding into a zeroed matrix instead made these regressors several times slower."""
    for i in range(n):
        for j in range(i + 1, n):
            for c in range(10):
                y[j, 10 * i + c] = 0.0
    for j in range(n):
        for c in range(10 * n, 13 * n):
            y[j, c] = 0.0


@inline
def _inertia_times(pi, i, u):
    """``I_i u`` from body i's standard parameters ``pi[10 i : 10 i + 10]``: [I_O w + h x v; m v + w x h]."""
    b = 10 * i
    m, hx, hy, hz = pi[b], pi[b + 1], pi[b + 2], pi[b + 3]
    ixx, ixy, iyy, ixz, iyz, izz = pi[b + 4], pi[b + 5], pi[b + 6], pi[b + 7], pi[b + 8], pi[b + 9]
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
def _acceleration(ch, i, qdd):
    """Body i's spatial acceleration minus gravity at joint acceleration qdd: ``a_i - a_g``."""
    n = ch.shape[0]
    ab, gb = 2 * n, 2 * n + 1
    a0 = ch[i, ab, 0] - ch[i, gb, 0]
    a1 = ch[i, ab, 1] - ch[i, gb, 1]
    a2 = ch[i, ab, 2] - ch[i, gb, 2]
    a3 = ch[i, ab, 3] - ch[i, gb, 3]
    a4 = ch[i, ab, 4] - ch[i, gb, 4]
    a5 = ch[i, ab, 5] - ch[i, gb, 5]
    for j in range(i + 1):
        g = qdd[j]
        a0 += ch[i, j, 0] * g
        a1 += ch[i, j, 1] * g
        a2 += ch[i, j, 2] * g
        a3 += ch[i, j, 3] * g
        a4 += ch[i, j, 4] * g
        a5 += ch[i, j, 5] * g
    return (a0, a1, a2, a3, a4, a5)


# ---------------------------------------------------------------- kinematics
@jit
def poses(kin, q, rot, org):
    """World rotation ``rot[i]`` (body -> world) and origin ``org[i]`` of every body frame at q.

    ``R_i = R_{i-1} R_off,i Rot(a_i, q_i)`` and ``o_i = o_{i-1} + R_{i-1} p_off,i``, with Rodrigues'
    ``Rot(a, q) = cos q 1 + sin q [a]x + (1 - cos q) a a^T``.
    """
    off_pos, off_rot, axis = kin.off_pos, kin.off_rot, kin.axis
    n = q.shape[0]
    for i in range(n):
        c, s = math.cos(q[i]), math.sin(q[i])
        ax, ay, az = axis[i, 0], axis[i, 1], axis[i, 2]
        z_axis = ax == 0.0 and ay == 0.0 and az == 1.0  # the DH case: Rot = Rz(q), 12 products fewer
        k = 1.0 - c
        r00, r01, r02 = c + k * ax * ax, k * ax * ay - s * az, k * ax * az + s * ay
        r10, r11, r12 = k * ax * ay + s * az, c + k * ay * ay, k * ay * az - s * ax
        r20, r21, r22 = k * ax * az - s * ay, k * ay * az + s * ax, c + k * az * az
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
            if z_axis:
                rot[i, r, 0] = b0 * c + b1 * s
                rot[i, r, 1] = -b0 * s + b1 * c
                rot[i, r, 2] = b2
            else:
                rot[i, r, 0] = b0 * r00 + b1 * r10 + b2 * r20
                rot[i, r, 1] = b0 * r01 + b1 * r11 + b2 * r21
                rot[i, r, 2] = b0 * r02 + b1 * r12 + b2 * r22


@inline
def _world_axis(kin, rot, j):
    """Joint j's axis in world coordinates, ``R_j a_j``."""
    a = kin.axis
    return (
        rot[j, 0, 0] * a[j, 0] + rot[j, 0, 1] * a[j, 1] + rot[j, 0, 2] * a[j, 2],
        rot[j, 1, 0] * a[j, 0] + rot[j, 1, 1] * a[j, 1] + rot[j, 1, 2] * a[j, 2],
        rot[j, 2, 0] * a[j, 0] + rot[j, 2, 1] * a[j, 1] + rot[j, 2, 2] * a[j, 2],
    )


@jit
def chain(kin, q, qd, rot, org, ch):
    """Fill the chain array ``ch`` of state (q, qd), and the poses ``rot``/``org`` (world) on the way.

    Only what the kernels read is written: for body i, the rows of joints j <= i (the rows j > i are left
    as they are).
    """
    poses(kin, q, rot, org)
    n = q.shape[0]
    vj, ab, gb = n, 2 * n, 2 * n + 1
    g = kin.gravity
    # World axes z_j, computed once, kept in the last body's velocity rows until that body overwrites them
    # (after its own Jacobian columns, the last to need them, are done): no scratch array to allocate.
    last = n - 1
    for j in range(n):
        zx, zy, zz = _world_axis(kin, rot, j)
        ch[last, vj + j, 0], ch[last, vj + j, 1], ch[last, vj + j, 2] = zx, zy, zz
    for i in range(n):
        r00, r01, r02 = rot[i, 0, 0], rot[i, 0, 1], rot[i, 0, 2]
        r10, r11, r12 = rot[i, 1, 0], rot[i, 1, 1], rot[i, 1, 2]
        r20, r21, r22 = rot[i, 2, 0], rot[i, 2, 1], rot[i, 2, 2]
        for j in range(i + 1):
            # s_ij = [R_i^T z_j; R_i^T (z_j x (o_i - o_j))]
            dx, dy, dz = org[i, 0] - org[j, 0], org[i, 1] - org[j, 1], org[i, 2] - org[j, 2]
            zx, zy, zz = ch[last, vj + j, 0], ch[last, vj + j, 1], ch[last, vj + j, 2]
            lx, ly, lz = zy * dz - zz * dy, zz * dx - zx * dz, zx * dy - zy * dx
            ch[i, j, 0] = r00 * zx + r10 * zy + r20 * zz
            ch[i, j, 1] = r01 * zx + r11 * zy + r21 * zz
            ch[i, j, 2] = r02 * zx + r12 * zy + r22 * zz
            ch[i, j, 3] = r00 * lx + r10 * ly + r20 * lz
            ch[i, j, 4] = r01 * lx + r11 * ly + r21 * lz
            ch[i, j, 5] = r02 * lx + r12 * ly + r22 * lz
        # X_i v_j = sum_{l <= j} s_il qd_l
        for m in range(6):
            acc = 0.0
            for j in range(i + 1):
                acc += ch[i, j, m] * qd[j]
                ch[i, vj + j, m] = acc
        # a0_i = sum_{j <= i} (X_i v_j) x s_ij qd_j
        a0 = a1 = a2 = a3 = a4 = a5 = 0.0
        for j in range(i + 1):
            c = _mcross(_v6(ch, i, vj + j), _v6(ch, i, j))
            w = qd[j]
            a0 += c[0] * w
            a1 += c[1] * w
            a2 += c[2] * w
            a3 += c[3] * w
            a4 += c[4] * w
            a5 += c[5] * w
        ch[i, ab, 0], ch[i, ab, 1], ch[i, ab, 2] = a0, a1, a2
        ch[i, ab, 3], ch[i, ab, 4], ch[i, ab, 5] = a3, a4, a5
        ch[i, gb, 0] = ch[i, gb, 1] = ch[i, gb, 2] = 0.0
        ch[i, gb, 3] = r00 * g[0] + r10 * g[1] + r20 * g[2]
        ch[i, gb, 4] = r01 * g[0] + r11 * g[1] + r21 * g[2]
        ch[i, gb, 5] = r02 * g[0] + r12 * g[1] + r22 * g[2]


# ---------------------------------------------------------------- dynamics
@inline
def _smooth_sign(qd):
    """``tanh(qd / w)``: the Coulomb term's sign, and its column of the friction regressors."""
    return math.tanh(qd / COULOMB_WIDTH_RAD_S)


@inline
def _joint_friction(pi, n, j, qd):
    """Joint j's ``tau_f = f_v qd + f_c tanh(qd / w)`` [N m] (eq. 2.2 and the Coulomb term); no tanh where
    f_c = 0 (the paper's arm, every nominal model)."""
    fc = pi[11 * n + j]
    return pi[10 * n + j] * qd + (fc * _smooth_sign(qd) if fc != 0.0 else 0.0)


@jit
def friction(pi, qd, out):
    """Joint friction ``tau_f`` of every joint [N m] (:func:`_joint_friction`)."""
    n = qd.shape[0]
    for j in range(n):
        out[j] = _joint_friction(pi, n, j, qd[j])


@jit
def rnea(ch, pi, qd, qdd, tau):
    """Inverse dynamics ``tau = M qdd + C qd + G + tau_f`` (eq. 2.1, tau_ext = 0) [N m], with
    ``tau_f = f_v qd + f_c tanh(qd / w)`` and the armature in M."""
    n = ch.shape[0]
    for j in range(n):
        tau[j] = _joint_friction(pi, n, j, qd[j]) + pi[12 * n + j] * qdd[j]
    for i in range(n):
        vi = _v6(ch, i, n + i)
        ia = _inertia_times(pi, i, _acceleration(ch, i, qdd))
        iv = _inertia_times(pi, i, vi)
        for j in range(i + 1):
            s = _v6(ch, i, j)
            tau[j] += _dot6(s, ia) + _fcross_dot(s, vi, iv)


@jit
def momentum_beta(ch, pi, qd, p, beta):
    """``p = M qd`` (eq. 3.2) and ``beta = G + tau_f - C^T qd`` (eq. 3.3); the armature adds ``I_a qd`` to p."""
    n = ch.shape[0]
    for j in range(n):
        p[j] = pi[12 * n + j] * qd[j]
        beta[j] = _joint_friction(pi, n, j, qd[j])
    for i in range(n):
        h = _inertia_times(pi, i, _v6(ch, i, n + i))  # h_i = I_i v_i
        w = _inertia_times(pi, i, _v6(ch, i, 2 * n + 1))  # I_i a_g
        for j in range(i + 1):
            s = _v6(ch, i, j)
            p[j] += _dot6(s, h)
            beta[j] += _fcross_dot(s, _v6(ch, i, n + j), h) - _dot6(s, w)


@jit
def mass_matrix(ch, pi, m):
    """Joint-space inertia matrix ``M_jk = sum_{i >= max(j,k)} s_ij^T I_i s_ik + delta_jk I_a,j`` (eq. 2.1)."""
    n = ch.shape[0]
    m[:, :] = 0.0
    for j in range(n):
        m[j, j] = pi[12 * n + j]
    for i in range(n):
        for k in range(i + 1):
            isk = _inertia_times(pi, i, _v6(ch, i, k))
            for j in range(k, i + 1):
                m[j, k] += _dot6(_v6(ch, i, j), isk)
    for j in range(n):
        for k in range(j + 1, n):
            m[j, k] = m[k, j]


@jit
def coriolis_matrix(ch, pi, c):
    """Coriolis matrix with ``M_dot = C + C^T`` (eq. 3.1); ``C qd`` is eq. 2.1's term.

    ``C_jk = sum_{i >= max(j,k)} s_ij^T (I_i (v_k x s_ik) + B(I_i, v_i) s_ik)``, the d/dt of body i's
    Jacobian column k being ``v_k x s_ik`` (the axis of joint k moves with body k).
    """
    n = ch.shape[0]
    c[:, :] = 0.0
    for i in range(n):
        vi = _v6(ch, i, n + i)
        iv = _inertia_times(pi, i, vi)
        for k in range(i + 1):
            u = _v6(ch, i, k)
            iu = _inertia_times(pi, i, u)
            i_vk_u = _inertia_times(pi, i, _mcross(_v6(ch, i, n + k), u))
            i_vi_u = _inertia_times(pi, i, _mcross(vi, u))
            for j in range(i + 1):
                s = _v6(ch, i, j)
                b = 0.5 * (_fcross_dot(s, vi, iu) - _dot6(s, i_vi_u) + _fcross_dot(s, u, iv))
                c[j, k] += _dot6(s, i_vk_u) + b


@jit
def gravity_torque(ch, pi, g):
    """Gravity torque ``G_j = -sum_{i >= j} s_ij^T I_i a_g`` (eq. 2.1) [N m]."""
    n = ch.shape[0]
    for j in range(n):
        g[j] = 0.0
    for i in range(n):
        w = _inertia_times(pi, i, _v6(ch, i, 2 * n + 1))
        for j in range(i + 1):
            g[j] -= _dot6(_v6(ch, i, j), w)


# ---------------------------------------------------------------- regressors (standard parameters)
@jit
def momentum_regressor(ch, qd, y):
    """Standard Y_p (n x 13n): ``p = Y_p pi`` (eq. 3.2); friction columns are zero, armature ones diag(qd)."""
    n = ch.shape[0]
    _zero_off_support(y, n)
    for i in range(n):
        vi = _v6(ch, i, n + i)
        for j in range(i + 1):
            _put(y, j, 10 * i, _k10(_v6(ch, i, j), vi))
    for j in range(n):
        y[j, 12 * n + j] = qd[j]


@jit
def beta_regressor(ch, qd, y):
    """Standard Y_beta (n x 13n): ``beta = G + tau_f - C^T qd = Y_beta pi`` (eq. 3.3); armature columns zero."""
    n = ch.shape[0]
    _zero_off_support(y, n)
    for i in range(n):
        vi = _v6(ch, i, n + i)
        gi = _v6(ch, i, 2 * n + 1)
        for j in range(i + 1):
            s = _v6(ch, i, j)
            _put2(y, j, 10 * i, -1.0, _k10(_mcross(_v6(ch, i, n + j), s), vi), -1.0, _k10(s, gi))
    for j in range(n):
        y[j, 10 * n + j] = qd[j]
        y[j, 11 * n + j] = _smooth_sign(qd[j])


@jit
def id_regressor(ch, qd, qdd, y):
    """Standard Y (n x 13n) of eq. 2.3 at acceleration qdd: ``tau = Y pi``."""
    n = ch.shape[0]
    _zero_off_support(y, n)
    for i in range(n):
        acc = _acceleration(ch, i, qdd)
        vi = _v6(ch, i, n + i)
        for j in range(i + 1):
            s = _v6(ch, i, j)
            _put2(y, j, 10 * i, 1.0, _k10(s, acc), -1.0, _k10(_mcross(vi, s), vi))
    for j in range(n):
        y[j, 10 * n + j] = qd[j]
        y[j, 11 * n + j] = _smooth_sign(qd[j])
        y[j, 12 * n + j] = qdd[j]


def regressor_support(n: int, columns: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the standard regressors of an n-joint chain can be non-zero, at the base columns ``columns``.

    Row j of :func:`id_regressor`, :func:`momentum_regressor` and :func:`beta_regressor` holds link i's
    ten columns only for i >= j (a link's parameters act on the joints between it and the base), and
    joint j's own viscous, Coulomb and armature columns; every other entry is written as an exact zero.
    So a sum over row j (or over a column) restricted to this support is the sum over all of it, to the
    bit, wherever the other factor is finite: the terms left out are +-0.

    Args:
        n: the number of joints.
        columns: (c,) the standard columns (of 13 n) of the base parameters, in the order of X.

    Returns:
        ``support`` (n, c) int64 and ``count`` (n,) int64: row j's positions b in ``columns`` that can be
        non-zero are ``support[j, :count[j]]``, ascending (the rest of the row is -1); and ``rows`` (c, 2)
        int64: the first and last row in which column b can be non-zero.
    """
    cols = np.asarray(columns, dtype=np.int64)
    rows = np.empty((cols.size, 2), dtype=np.int64)
    for b, col in enumerate(cols):
        # link i's ten columns: rows 0..i; the three friction and armature blocks: joint j's row alone
        rows[b] = (0, col // 10) if col < 10 * n else (col % n, col % n)
    support = np.full((n, cols.size), -1, dtype=np.int64)
    count = np.zeros(n, dtype=np.int64)
    for j in range(n):
        inside = np.flatnonzero((rows[:, 0] <= j) & (j <= rows[:, 1]))
        support[j, : inside.size] = inside
        count[j] = inside.size
    return support, count, rows


# ---------------------------------------------------------------- points of links
@jit
def point_jacobian(kin, rot, org, link, point, p, jac):
    """Position p (world) of ``point`` (body frame of ``link``) and its position Jacobian (3 x n), from the
    poses: column j is ``z_j x (p - o_j)`` for the joints j <= link before the point, 0 beyond (eq. 2.4)."""
    n = org.shape[0]
    for r in range(3):
        p[r] = org[link, r] + rot[link, r, 0] * point[0] + rot[link, r, 1] * point[1] + rot[link, r, 2] * point[2]
    for j in range(n):
        if j > link:
            jac[0, j] = jac[1, j] = jac[2, j] = 0.0
            continue
        zx, zy, zz = _world_axis(kin, rot, j)
        rx, ry, rz = p[0] - org[j, 0], p[1] - org[j, 1], p[2] - org[j, 2]
        jac[0, j] = zy * rz - zz * ry
        jac[1, j] = zz * rx - zx * rz
        jac[2, j] = zx * ry - zy * rx


@jit
def point_jacobian_dot(kin, rot, org, link, p, qd, jac_dot, work):
    """Time derivative along qd of :func:`point_jacobian` (3 x n), from the poses and the point p (world).

    Column j is ``(w_j x z_j) x (p - o_j) + z_j x (p_dot - o_dot_j)``, with ``w_j`` the angular velocity
    of body j and ``o_dot_j`` that of its origin (world). ``work``: scratch (2n, 3).
    """
    n = org.shape[0]
    for j in range(n):
        zx, zy, zz = _world_axis(kin, rot, j)
        base0 = work[j - 1, 0] if j > 0 else 0.0
        base1 = work[j - 1, 1] if j > 0 else 0.0
        base2 = work[j - 1, 2] if j > 0 else 0.0
        work[j, 0], work[j, 1], work[j, 2] = base0 + zx * qd[j], base1 + zy * qd[j], base2 + zz * qd[j]
        if j == 0:
            work[n, 0] = work[n, 1] = work[n, 2] = 0.0
        else:
            # o_j - o_{j-1} is fixed in body j-1: its rate is w_{j-1} x (o_j - o_{j-1})
            d0, d1, d2 = org[j, 0] - org[j - 1, 0], org[j, 1] - org[j - 1, 1], org[j, 2] - org[j - 1, 2]
            a0, a1, a2 = work[j - 1, 0], work[j - 1, 1], work[j - 1, 2]
            work[n + j, 0] = work[n + j - 1, 0] + a1 * d2 - a2 * d1
            work[n + j, 1] = work[n + j - 1, 1] + a2 * d0 - a0 * d2
            work[n + j, 2] = work[n + j - 1, 2] + a0 * d1 - a1 * d0
    e0, e1, e2 = p[0] - org[link, 0], p[1] - org[link, 1], p[2] - org[link, 2]
    a0, a1, a2 = work[link, 0], work[link, 1], work[link, 2]
    pd0 = work[n + link, 0] + a1 * e2 - a2 * e1
    pd1 = work[n + link, 1] + a2 * e0 - a0 * e2
    pd2 = work[n + link, 2] + a0 * e1 - a1 * e0
    for j in range(n):
        if j > link:
            jac_dot[0, j] = jac_dot[1, j] = jac_dot[2, j] = 0.0
            continue
        zx, zy, zz = _world_axis(kin, rot, j)
        rx, ry, rz = p[0] - org[j, 0], p[1] - org[j, 1], p[2] - org[j, 2]
        a0, a1, a2 = work[j, 0], work[j, 1], work[j, 2]
        c0, c1, c2 = a1 * zz - a2 * zy, a2 * zx - a0 * zz, a0 * zy - a1 * zx
        u0, u1, u2 = pd0 - work[n + j, 0], pd1 - work[n + j, 1], pd2 - work[n + j, 2]
        jac_dot[0, j] = (c1 * rz - c2 * ry) + (zy * u2 - zz * u1)
        jac_dot[1, j] = (c2 * rx - c0 * rz) + (zz * u0 - zx * u2)
        jac_dot[2, j] = (c0 * ry - c1 * rx) + (zx * u1 - zy * u0)


@jit
def poses_many(kin, qs, rots, orgs):
    """:func:`poses` at many configurations: qs (N, n), rots (N, n, 3, 3), orgs (N, n, 3)."""
    for k in range(qs.shape[0]):
        poses(kin, qs[k], rots[k], orgs[k])


@counted
def point_positions(kin, qs, link, point, out):
    """Positions (N, 3) [m], world, of a point of ``link`` at many configurations qs (N, n)."""
    n = qs.shape[1]
    rot, org = np.empty((n, 3, 3)), np.empty((n, 3))
    jac = np.empty((3, n))
    for k in range(qs.shape[0]):
        poses(kin, qs[k], rot, org)
        point_jacobian(kin, rot, org, link, point, out[k], jac)


@counted
def point_jacobians(kin, qs, link, point, out):
    """Position Jacobians (N, 3, n) of a point of ``link`` at many configurations qs (N, n)."""
    n = qs.shape[1]
    rot, org = np.empty((n, 3, 3)), np.empty((n, 3))
    p = np.empty(3)
    for k in range(qs.shape[0]):
        poses(kin, qs[k], rot, org)
        point_jacobian(kin, rot, org, link, point, p, out[k])


@counted
def mass_row_norms(kin, qs, pi, out):
    """``out[k, j] = ||row j of M(q_k)||_2`` (N, n) at many configurations qs (N, n) (:func:`mass_matrix`)."""
    n = qs.shape[1]
    rot, org = np.empty((n, 3, 3)), np.empty((n, 3))
    ch = np.zeros((n, 2 * n + 2, 6))  # chain_rows(n), which numba cannot call
    m = np.empty((n, n))
    qd = np.zeros(n)
    for k in range(qs.shape[0]):
        chain(kin, qs[k], qd, rot, org, ch)
        mass_matrix(ch, pi, m)
        for j in range(n):
            acc = 0.0
            for i in range(n):
                acc += m[j, i] * m[j, i]
            out[k, j] = math.sqrt(acc)


# ---------------------------------------------------------------- linear algebra
@jit
def solve_spd(a, b, work):
    """Solve ``a x = b`` in place (x returned in b) for a symmetric positive definite a (m x m), by
    Cholesky; ``work`` (m x m) receives the factor. Returns False if a is not positive definite."""
    m = a.shape[0]
    for i in range(m):
        for j in range(i + 1):
            s = a[i, j]
            for k in range(j):
                s -= work[i, k] * work[j, k]
            if i == j:
                if not s > 0.0:
                    return False
                work[i, i] = math.sqrt(s)
            else:
                work[i, j] = s / work[j, j]
    for i in range(m):
        s = b[i]
        for k in range(i):
            s -= work[i, k] * b[k]
        b[i] = s / work[i, i]
    for i in range(m - 1, -1, -1):
        s = b[i]
        for k in range(i + 1, m):
            s -= work[k, i] * b[k]
        b[i] = s / work[i, i]
    return True
