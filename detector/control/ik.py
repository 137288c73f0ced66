r"""Inverse kinematics of a path point, compiled: the joint-space image (q_d, qd_d, qdd_d) of one sample.

One function, :func:`desired_sample`, turns a path sample ``[p, p_dot, p_ddot]`` (world [m, m/s, m/s^2])
into ``[q_d, qd_d, qdd_d]`` for an arm of any n; :func:`desired_rows` runs it over a chunk of samples.
Both the Python API (:class:`detector.control.trajectory.JointTrajectory`) and the episode call them.

Position (``q_d``), by one of two methods (:attr:`TaskSpaceIK.method`):

- ``ELBOW``: the closed form of the paper's 3R elbow arm (:func:`elbow_ik`), on the branch of q0, each
  angle taken as the 2 pi multiple nearest the previous sample's (so joints may turn beyond +-pi).
- ``DLS``: damped least squares from the previous sample's Taylor step (Wampler 1986; the damping after
  Sugihara 2011, adapted by Levenberg's rule), iterated to ``|p - p_e(q)| <= tol_m``:

  .. math:: \Delta q = J^T (J J^T + \mu\lambda^2 I)^{-1} e, \qquad e = p - p_e(q),
            \qquad \lambda^2 = \lambda_0^2 + |e|^2

  The ``|e|^2`` term damps the steps far from the solution and vanishes near it, where the iteration
  becomes Gauss-Newton and converges quadratically; ``lambda_0`` keeps the system positive definite at
  a singularity; ``mu`` (1 unless a step failed to reduce |e|) makes the error fall at every step, so
  that a point out of reach ends at the closest point instead of oscillating about it.

Velocity and acceleration, by inverse differential kinematics (paper section 4.5; eq. 2.4's J):

.. math:: \dot q_d = J^+ \dot p, \qquad
          \ddot q_d = J^+ (\ddot p - \dot J \dot q_d) + (I - J^+ J)\,\dot J^T (J J^T)^{-1} \dot p

``J^+`` is the pseudo-inverse: ``J^{-1}`` for n = 3, the minimum-norm right inverse
``J^T (J J^T)^{-1}`` for a redundant arm (n > 3) and the least-squares left inverse for n < 3. It is
applied through a QR factorization (modified Gram-Schmidt, twice: orthogonal to round-off) of ``J^T``
(n >= 3) or ``J`` (n < 3), never by forming ``J J^T``, whose condition number is the square of J's; the
smallest singular value of J, which decides "singular", is that of the small triangular factor R.

Redundant arms (n > 3). The desired motion has no self-motion of its own: ``qd_d`` is the
minimum-norm joint velocity that moves the point along the path, and ``q_d`` is the IK solution nearest
(to first order) the previous one, so ``q_d``'s rate is ``qd_d``. The last term of ``qdd_d`` lies in the
null space of J; it is the derivative of the pseudo-inverse, ``d(J^+)/dt p_dot = -J^+ J_dot qd_d +
(I - J^+ J) J_dot^T (J J^T)^{-1} p_dot``, and keeps ``qdd_d`` the time derivative of ``qd_d``: without it
the three rows would not be one trajectory, and the controller would fight the difference (the
acceleration of eq. 4.1 drifting away from the velocity it is given). It is zero for n <= 3. Null-space
motion towards a posture, joint limits or manipulability is not commanded: the paper's method is stated
for the joint torques of any motion, and such a secondary task would be one more choice to report.
Each sample's IK starts from the previous sample's Taylor step (:func:`desired_sample`), so the
null-space position of a redundant arm follows ``qd = J^+ p_dot`` to second order in the sample spacing
h; it still depends on h at that order, so sample the episode's desired motion at the episode's step.

Strict IEEE arithmetic and ``cache=True`` as in :mod:`detector.model.kernels`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from detector.model import kernels
from detector.model.kernels import inline, jit

__all__ = [
    "ELBOW",
    "DLS",
    "OK",
    "UNREACHABLE",
    "SINGULAR",
    "NOT_CONVERGED",
    "NOT_FINITE",
    "TaskSpaceIK",
    "IKWork",
    "ik_work",
    "elbow_ik",
    "pinv_factor",
    "pinv_solve",
    "desired_sample",
    "desired_rows",
]

ELBOW = 0
"""Method: the closed-form IK of the paper's elbow arm."""
DLS = 1
"""Method: damped least squares from the previous sample."""

OK, UNREACHABLE, SINGULAR, NOT_CONVERGED, NOT_FINITE = 0, 1, 2, 3, 4
"""Status codes of :func:`desired_sample` (the Python side turns them into a TrajectoryError)."""


class TaskSpaceIK(NamedTuple):
    """What :func:`desired_sample` needs besides the geometry, as a record the compiled code reads.

    Attributes:
        method: :data:`ELBOW` or :data:`DLS`.
        elbow: (7,) ``[sigma, a_2, a_3, d_2 + d_3, d_1, shoulder, elbow]`` for ELBOW (see :func:`elbow_ik`);
            unused by DLS.
        link: the link (0-based) of the point that follows the path.
        point: (3,) that point in the link's body frame [m].
        min_sv: smallest singular value of J [m] accepted before a point counts as singular.
        tol_m: DLS convergence tolerance on ``|p - p_e(q)|`` [m].
        max_iter: DLS iterations allowed per sample.
        damping_m: DLS damping ``lambda_0`` [m].
    """

    method: int
    elbow: np.ndarray
    link: int
    point: np.ndarray
    min_sv: float
    tol_m: float
    max_iter: int
    damping_m: float


class IKWork(NamedTuple):
    """Scratch arrays of :func:`desired_sample` for an n-joint arm (allocated once, by :func:`ik_work`)."""

    rot: np.ndarray  # (n, 3, 3) body rotations, world
    org: np.ndarray  # (n, 3) body origins, world
    p: np.ndarray  # (3,) the point, world
    jac: np.ndarray  # (3, n)
    jac_dot: np.ndarray  # (3, n)
    jd: np.ndarray  # (2n, 3) scratch of point_jacobian_dot
    qm: np.ndarray  # (max(n, 3), 3) Q of the QR factorization
    r: np.ndarray  # (3, 3) R
    y: np.ndarray  # (3,)
    b: np.ndarray  # (3,)
    q: np.ndarray  # (n,) IK iterate
    u: np.ndarray  # (n,)
    chol: np.ndarray  # (3, 3) Cholesky factor of the damped system
    diag: np.ndarray  # (2,) what a failure reports: smallest singular value or IK residual, and J's there


def ik_work(n: int) -> IKWork:
    """Scratch for an n-joint arm."""
    return IKWork(
        rot=np.zeros((n, 3, 3)),
        org=np.zeros((n, 3)),
        p=np.zeros(3),
        jac=np.zeros((3, n)),
        jac_dot=np.zeros((3, n)),
        jd=np.zeros((2 * n, 3)),
        qm=np.zeros((max(n, 3), 3)),
        r=np.zeros((3, 3)),
        y=np.zeros(3),
        b=np.zeros(3),
        q=np.zeros(n),
        u=np.zeros(n),
        chol=np.zeros((3, 3)),
        diag=np.zeros(2),
    )


# ---------------------------------------------------------------- closed-form IK of the elbow arm
@jit
def elbow_ik(geom, shoulder, elbow, x, y, z, q):
    """Closed-form IK of the elbow arm (alpha = (+-pi/2, 0, any), a_1 = 0): True and q (3,), or False.

    With ``geom = [sigma, a_2, a_3, D, d_1]``, ``sigma = sign(alpha_1)``, ``D = d_2 + d_3`` (lateral
    offset), ``R = a_2 c_2 + a_3 c_23`` and ``Z = a_2 s_2 + a_3 s_23``, the forward kinematics is
    ``x = R c_1 + sigma D s_1``, ``y = R s_1 - sigma D c_1``, ``z = d_1 + sigma Z``. ``shoulder`` is the
    sign of R, ``elbow`` that of sin q_3. q_1 and q_2 come out in [-pi, pi], q_3 in [-pi, pi]; False when
    (x, y, z) [m] is out of reach.
    """
    sigma, a2, a3, lateral, d1 = geom[0], geom[1], geom[2], geom[3], geom[4]
    rr = x * x + y * y - lateral * lateral
    if rr < 0.0:
        return False
    r = shoulder * math.sqrt(rr)
    q1 = math.atan2(y, x) - math.atan2(-sigma * lateral, r)
    zz = sigma * (z - d1)
    c3 = (r * r + zz * zz - a2 * a2 - a3 * a3) / (2.0 * a2 * a3)
    if abs(c3) > 1.0:
        return False
    q3 = elbow * math.acos(c3)
    q2 = math.atan2(zz, r) - math.atan2(a3 * math.sin(q3), a2 + a3 * math.cos(q3))
    two_pi = 2.0 * math.pi
    # math.remainder(q, 2 pi), which numba lacks; exact here (Sterbenz: |q| < 2 pi before)
    q[0] = q1 - two_pi * np.round(q1 / two_pi)
    q[1] = q2 - two_pi * np.round(q2 / two_pi)
    q[2] = q3
    return True


# ---------------------------------------------------------------- pseudo-inverse of J (3 x n)
@inline
def _min_singular_value3(r):
    """Smallest singular value of an upper triangular 3x3 r (non-singular): ``1 / |r^-1|_2``.

    The largest eigenvalue of ``S = r^-T r^-1`` by the closed form of a symmetric 3x3 (Smith 1961), which
    is accurate relative to itself; the smallest eigenvalue of ``r^T r`` directly would carry an absolute
    error of round-off times ``|r|^2``, none of its digits left below ``1e-8 |r|``.
    """
    i00, i11, i22 = 1.0 / r[0, 0], 1.0 / r[1, 1], 1.0 / r[2, 2]
    i01 = -r[0, 1] * i00 * i11
    i12 = -r[1, 2] * i11 * i22
    i02 = -(r[0, 1] * i12 + r[0, 2] * i22) * i00
    # S = inv^T inv with inv upper triangular [[i00, i01, i02], [0, i11, i12], [0, 0, i22]]
    s00 = i00 * i00
    s01 = i00 * i01
    s02 = i00 * i02
    s11 = i01 * i01 + i11 * i11
    s12 = i01 * i02 + i11 * i12
    s22 = i02 * i02 + i12 * i12 + i22 * i22
    tr3 = (s00 + s11 + s22) / 3.0
    p1 = s01 * s01 + s02 * s02 + s12 * s12
    p2 = (s00 - tr3) ** 2 + (s11 - tr3) ** 2 + (s22 - tr3) ** 2 + 2.0 * p1
    if p2 <= 0.0:
        return 1.0 / math.sqrt(tr3)
    pp = math.sqrt(p2 / 6.0)
    b00, b11, b22 = (s00 - tr3) / pp, (s11 - tr3) / pp, (s22 - tr3) / pp
    b01, b02, b12 = s01 / pp, s02 / pp, s12 / pp
    det_b = b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02)
    half = min(max(det_b / 2.0, -1.0), 1.0)
    largest = tr3 + 2.0 * pp * math.cos(math.acos(half) / 3.0)
    return 1.0 / math.sqrt(largest)


@jit
def pinv_factor(jac, qm, r):
    """QR of ``J^T`` (n >= 3; n x 3) or of ``J`` (n < 3; 3 x n) into qm, r; returns J's smallest singular value.

    Modified Gram-Schmidt with one reorthogonalization pass ("twice is enough", Giraud et al. 2005), so Q
    is orthonormal to round-off whatever J's conditioning. Returns 0 when a column of R vanishes.
    """
    n = jac.shape[1]
    wide = n >= 3
    rows, k = (n, 3) if wide else (3, n)
    for a in range(3):
        for b in range(3):
            r[a, b] = 0.0
    for j in range(k):
        for m in range(rows):
            qm[m, j] = jac[j, m] if wide else jac[m, j]
        for _ in range(2):
            for i in range(j):
                c = 0.0
                for m in range(rows):
                    c += qm[m, i] * qm[m, j]
                r[i, j] += c
                for m in range(rows):
                    qm[m, j] -= c * qm[m, i]
        norm = 0.0
        for m in range(rows):
            norm += qm[m, j] * qm[m, j]
        norm = math.sqrt(norm)
        r[j, j] = norm
        if norm == 0.0:
            return 0.0
        for m in range(rows):
            qm[m, j] /= norm
    if k == 3:
        return _min_singular_value3(r)
    if k == 2:
        # the same for 2x2: S = inv^T inv, inv = [[1/r00, -r01/(r00 r11)], [0, 1/r11]]
        i00, i11 = 1.0 / r[0, 0], 1.0 / r[1, 1]
        i01 = -r[0, 1] * i00 * i11
        s00, s01, s11 = i00 * i00, i00 * i01, i01 * i01 + i11 * i11
        largest = 0.5 * (s00 + s11) + math.sqrt(0.25 * (s00 - s11) ** 2 + s01 * s01)
        return 1.0 / math.sqrt(largest)
    return abs(r[0, 0])


@jit
def pinv_solve(qm, r, b, x, y):
    """``x = J^+ b`` (b: 3, x: n) from :func:`pinv_factor`; ``y`` (3): scratch, left holding ``R^-T b``.

    n >= 3: ``J = R^T Q^T``, so the minimum-norm solution is ``x = Q R^{-T} b``. n < 3: ``J = Q R``, so the
    least-squares solution is ``x = R^{-1} Q^T b``.
    """
    n = x.shape[0]
    if n >= 3:
        for i in range(3):
            s = b[i]
            for m in range(i):
                s -= r[m, i] * y[m]
            y[i] = s / r[i, i]
        for m in range(n):
            x[m] = qm[m, 0] * y[0] + qm[m, 1] * y[1] + qm[m, 2] * y[2]
    else:
        for i in range(n):
            y[i] = qm[0, i] * b[0] + qm[1, i] * b[1] + qm[2, i] * b[2]
        for i in range(n - 1, -1, -1):
            s = y[i]
            for m in range(i + 1, n):
                s -= r[i, m] * x[m]
            x[i] = s / r[i, i]


# ---------------------------------------------------------------- DLS
@inline
def _point_error(kin, ik, target, w):
    """Poses, point and J at ``w.q`` into w; returns ``|target - p|^2``."""
    kernels.poses(kin, w.q, w.rot, w.org)
    kernels.point_jacobian(kin, w.rot, w.org, ik.link, ik.point, w.p, w.jac)
    e0, e1, e2 = target[0] - w.p[0], target[1] - w.p[1], target[2] - w.p[2]
    return e0 * e0 + e1 * e1 + e2 * e2


@jit
def _dls(kin, ik, target, w):
    """Iterate ``w.q`` (holding the start) to the point ``target`` (3) by damped least squares.

    A step that does not reduce the error is taken back and the damping raised tenfold (Levenberg's
    rule); one that does lowers it again. So the error never grows, and where no step reduces it (the
    damping past ``1e12`` times its base) the iteration stands at the closest point it can reach: the
    point is out of reach (UNREACHABLE). Otherwise OK, or NOT_CONVERGED after ``max_iter`` steps. Leaves
    the poses and J of the final q in w and the residual [m] in ``w.diag[0]``.
    """
    n = w.q.shape[0]
    jac, b, dq = w.jac, w.b, w.u
    lam0 = ik.damping_m * ik.damping_m
    err2 = _point_error(kin, ik, target, w)
    mu = 1.0
    code = NOT_CONVERGED
    for _ in range(ik.max_iter):
        if err2 <= ik.tol_m * ik.tol_m:
            code = OK
            break
        if mu > 1e12:
            code = UNREACHABLE
            break
        # (J J^T + mu lambda^2 I) b = e, then dq = J^T b
        lam = mu * (lam0 + err2)
        for a in range(3):
            for c in range(a + 1):
                acc = 0.0
                for m in range(n):
                    acc += jac[a, m] * jac[c, m]
                w.r[a, c] = acc
                w.r[c, a] = acc
            w.r[a, a] += lam
        b[0], b[1], b[2] = target[0] - w.p[0], target[1] - w.p[1], target[2] - w.p[2]
        kernels.solve_spd(w.r, b, w.chol)
        for m in range(n):
            dq[m] = jac[0, m] * b[0] + jac[1, m] * b[1] + jac[2, m] * b[2]
            w.q[m] += dq[m]
        trial = _point_error(kin, ik, target, w)
        if trial < err2:
            err2 = trial
            mu = max(mu * 0.1, 1.0)
        else:
            for m in range(n):
                w.q[m] -= dq[m]
            _point_error(kin, ik, target, w)
            mu *= 10.0
    else:
        if err2 <= ik.tol_m * ik.tol_m:
            code = OK
    w.diag[0] = math.sqrt(err2)
    return code


# ---------------------------------------------------------------- one sample, many samples
@inline
def _solve3(a, b0, b1, b2):
    """``a^-1 b`` for a 3x3 matrix by its cofactors: (det, x0, x1, x2); det == 0 leaves x undefined."""
    c00 = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
    c01 = a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]
    c02 = a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]
    det = a[0, 0] * c00 + a[0, 1] * c01 + a[0, 2] * c02
    if det == 0.0:
        return det, 0.0, 0.0, 0.0
    c10 = a[0, 2] * a[2, 1] - a[0, 1] * a[2, 2]
    c11 = a[0, 0] * a[2, 2] - a[0, 2] * a[2, 0]
    c12 = a[0, 1] * a[2, 0] - a[0, 0] * a[2, 1]
    c20 = a[0, 1] * a[1, 2] - a[0, 2] * a[1, 1]
    c21 = a[0, 2] * a[1, 0] - a[0, 0] * a[1, 2]
    c22 = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
    return (
        det,
        (c00 * b0 + c10 * b1 + c20 * b2) / det,
        (c01 * b0 + c11 * b1 + c21 * b2) / det,
        (c02 * b0 + c12 * b1 + c22 * b2) / det,
    )


@inline
def _square(kin, ik, t, row, state, out, w):
    """The end of :func:`desired_sample` for a square J (n = 3), where J^+ = J^-1: the singularity check
    by the bound ``sigma_min >= 2 |det J| / |J|_F^2`` (the exact value, by QR, only when the bound does
    not clear it) and the two solves by cofactors, about a quarter of the QR path's cost."""
    jac = w.jac
    frob = 0.0
    for a in range(3):
        for b in range(3):
            frob += jac[a, b] * jac[a, b]
    det, qd0, qd1, qd2 = _solve3(jac, row[3], row[4], row[5])
    if 2.0 * abs(det) < ik.min_sv * frob:
        sv = pinv_factor(jac, w.qm, w.r)
        if sv < ik.min_sv:
            w.diag[0] = sv
            return SINGULAR
    out[3], out[4], out[5] = qd0, qd1, qd2
    kernels.point_jacobian_dot(kin, w.rot, w.org, ik.link, w.p, out[3:6], w.jac_dot, w.jd)
    jd = w.jac_dot
    b0 = row[6] - (jd[0, 0] * qd0 + jd[0, 1] * qd1 + jd[0, 2] * qd2)
    b1 = row[7] - (jd[1, 0] * qd0 + jd[1, 1] * qd1 + jd[1, 2] * qd2)
    b2 = row[8] - (jd[2, 0] * qd0 + jd[2, 1] * qd1 + jd[2, 2] * qd2)
    _, out[6], out[7], out[8] = _solve3(jac, b0, b1, b2)
    for m in range(3):
        out[m] = w.q[m]
    for m in range(9):
        state[m] = out[m]
    state[9] = t
    return OK


@jit
def desired_sample(kin, ik, t, row, state, out, w):
    """``out = [q_d, qd_d, qdd_d]`` (3n) at time ``t`` [s] from its path sample ``row = [p, p_dot, p_ddot]`` (9).

    ``state`` (3n + 1): the previous sample ``[q_d, qd_d, qdd_d, t]`` (``[q0, 0, 0, 0]`` before the first),
    replaced by this one on success. The closed form takes each angle as the 2 pi multiple nearest the
    previous q_d. DLS starts from the previous sample's second-order Taylor step,
    ``q + qd h + qdd h^2 / 2`` with ``h = t - t_prev``: on a redundant arm the IK keeps the null-space
    position it is started at, so this start makes q_d the solution of ``qd = J^+ p_dot`` to O(h^2) over
    the episode (from the previous q itself it would be O(h), and q_d's rate would differ from qd_d by
    O(h)); on other arms it only saves iterations.

    Returns a status code (OK, UNREACHABLE, SINGULAR, NOT_CONVERGED, NOT_FINITE); on SINGULAR
    ``w.diag[0]`` holds J's smallest singular value [m], on UNREACHABLE / NOT_CONVERGED from DLS the IK
    residual [m] (NaN from the closed form) and ``w.diag[1]`` J's smallest singular value at the last
    iterate.
    """
    n = (state.shape[0] - 1) // 3
    for a in range(9):
        if not math.isfinite(row[a]):
            return NOT_FINITE
    code = _position(kin, ik, t, row, state, w)
    if code != OK:
        return code
    if n == 3:
        return _square(kin, ik, t, row, state, out, w)
    code = _rates(kin, ik, row, out, w)
    if code != OK:
        return code
    for m in range(n):
        out[m] = w.q[m]
    for m in range(3 * n):
        state[m] = out[m]
    state[3 * n] = t
    return OK


@inline
def _position(kin, ik, t, row, state, w):
    """``q_d`` into ``w.q`` and J(q_d) into ``w.jac`` for the path point ``row[0:3]`` [m].

    By the closed form (``ELBOW``) or DLS from the previous sample's Taylor step (:func:`desired_sample`).
    Returns OK, UNREACHABLE, SINGULAR or NOT_CONVERGED, with ``w.diag`` as :func:`desired_sample` says.
    """
    n = (state.shape[0] - 1) // 3
    q = w.q
    if ik.method == ELBOW:
        geom = ik.elbow
        w.diag[0] = math.nan
        if not elbow_ik(geom, geom[5], geom[6], row[0], row[1], row[2], q):
            return UNREACHABLE
        two_pi = 2.0 * math.pi
        for m in range(n):
            q[m] = q[m] + two_pi * np.round((state[m] - q[m]) / two_pi)
        kernels.poses(kin, q, w.rot, w.org)
        kernels.point_jacobian(kin, w.rot, w.org, ik.link, ik.point, w.p, w.jac)
        return OK
    h = t - state[3 * n]
    for m in range(n):
        q[m] = state[m] + h * (state[n + m] + 0.5 * h * state[2 * n + m])
    code = _dls(kin, ik, row[0:3], w)
    if code != OK:
        # Near a singularity qdd grows without bound and the Taylor step overshoots: start again from
        # the previous q itself, so that the failure is classified where it happens (singular there).
        for m in range(n):
            q[m] = state[m]
        code = _dls(kin, ik, row[0:3], w)
        if code != OK:
            w.diag[1] = pinv_factor(w.jac, w.qm, w.r)
    return code


@inline
def _rates(kin, ik, row, out, w):
    """``qd_d = J^+ p_dot`` and ``qdd_d`` (module docstring) into ``out[n:3n]`` for n != 3, at ``w.q``.

    ``w.jac`` holds J(q_d) and ``w.rot``, ``w.org``, ``w.p`` its poses (:func:`_position`). Returns OK, or
    SINGULAR with J's smallest singular value [m] in ``w.diag[0]``.
    """
    n = w.q.shape[0]
    sv = pinv_factor(w.jac, w.qm, w.r)
    if sv < ik.min_sv:
        w.diag[0] = sv
        return SINGULAR
    qd = out[n : 2 * n]
    qdd = out[2 * n : 3 * n]
    pinv_solve(w.qm, w.r, row[3:6], qd, w.y)
    kernels.point_jacobian_dot(kin, w.rot, w.org, ik.link, w.p, qd, w.jac_dot, w.jd)
    jd = w.jac_dot
    for a in range(3):
        s = row[6 + a]
        for m in range(n):
            s -= jd[a, m] * qd[m]
        w.b[a] = s
    if n > 3:
        _null_space_term(jd, w)
    pinv_solve(w.qm, w.r, w.b, qdd, w.y)
    if n > 3:
        for m in range(n):
            qdd[m] += w.u[m]
    return OK


@inline
def _null_space_term(jd, w):
    """``w.u = (I - J^+ J) J_dot^T (J J^T)^-1 p_dot`` (n > 3), from ``y = R^-T p_dot`` in ``w.y``.

    ``(J J^T)^-1 p_dot = R^-1 y`` with ``J^T = Q R`` (:func:`pinv_factor`); ``w.y`` is overwritten by it.
    """
    n = w.u.shape[0]
    r = w.r
    for i in range(2, -1, -1):
        s = w.y[i]
        for m in range(i + 1, 3):
            s -= r[i, m] * w.y[m]
        w.y[i] = s / r[i, i]
    for m in range(n):
        w.u[m] = jd[0, m] * w.y[0] + jd[1, m] * w.y[1] + jd[2, m] * w.y[2]
    c0 = c1 = c2 = 0.0
    for m in range(n):
        c0 += w.qm[m, 0] * w.u[m]
        c1 += w.qm[m, 1] * w.u[m]
        c2 += w.qm[m, 2] * w.u[m]
    for m in range(n):
        w.u[m] -= w.qm[m, 0] * c0 + w.qm[m, 1] * c1 + w.qm[m, 2] * c2


@jit
def desired_rows(kin, ik, times, path, state, out, w):
    """:func:`desired_sample` at ``times`` (N, increasing) with path rows ``path`` (N, 9) into ``out`` (N, 3n).

    Returns (the index of the first bad row, its status code), or (-1, OK); ``state`` carries the previous
    sample from one call to the next (chunk by chunk).
    """
    for k in range(path.shape[0]):
        code = desired_sample(kin, ik, times[k], path[k], state, out[k], w)
        if code != OK:
            return k, code
    return -1, OK
