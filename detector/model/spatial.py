"""Spatial vector algebra, Featherstone's convention: 6-vectors ordered ``[angular; linear]``.

A motion vector ``v = [omega; v_O]`` and a force vector ``f = [n_O; f]`` are referred to the origin of the
coordinate frame they are written in. Only what :mod:`detector.model.dynamics` needs is here, each as a small
dense matrix so that every formula in that module reads like the textbook one
(R. Featherstone, *Rigid Body Dynamics Algorithms*, 2008, ch. 2).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "cross",
    "skew",
    "motion_cross",
    "force_cross",
    "plucker_from_world",
    "spatial_inertia",
    "inertia_regressor",
    "coriolis_factor",
]


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` for 3-vectors (``np.cross`` costs ~30 us a call in its generic axis handling)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def skew(w: np.ndarray) -> np.ndarray:
    """The 3x3 matrix ``[w]x`` with ``[w]x u = w x u``."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def motion_cross(v: np.ndarray) -> np.ndarray:
    """``v x`` acting on motion vectors: ``[[w x, 0], [v_O x, w x]]`` (Featherstone eq. 2.31)."""
    out = np.zeros((6, 6))
    wx = skew(v[:3])
    out[:3, :3] = wx
    out[3:, 3:] = wx
    out[3:, :3] = skew(v[3:])
    return out


def force_cross(v: np.ndarray) -> np.ndarray:
    """``v x*`` acting on force vectors, ``-(v x)^T`` (Featherstone eq. 2.32)."""
    return -motion_cross(v).T


def plucker_from_world(rotation_world: np.ndarray, origin_world: np.ndarray) -> np.ndarray:
    """Motion transform from world coordinates to a frame with orientation R and origin p (world).

    ``X = [[E, 0], [-E [p]x, E]]`` with ``E = R^T`` (Featherstone eq. 2.24). Force vectors transform the
    other way with ``X^T``: ``f_world = X^T f_frame``.
    """
    e = rotation_world.T
    out = np.zeros((6, 6))
    out[:3, :3] = e
    out[3:, 3:] = e
    out[3:, :3] = -e @ skew(origin_world)
    return out


def spatial_inertia(pi: np.ndarray) -> np.ndarray:
    """The 6x6 spatial inertia at the frame origin from the 10 standard parameters.

    ``pi = [m, h_x, h_y, h_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]`` with ``h = m c`` and I about the origin;
    ``I = [[I_O, [h]x], [[h]x^T, m 1]]`` (Featherstone eq. 2.63).
    """
    m = pi[0]
    hx = skew(pi[1:4])
    i_o = np.array([[pi[4], pi[5], pi[7]], [pi[5], pi[6], pi[8]], [pi[7], pi[8], pi[9]]])
    out = np.zeros((6, 6))
    out[:3, :3] = i_o
    out[:3, 3:] = hx
    out[3:, :3] = hx.T
    out[3:, 3:] = m * np.eye(3)
    return out


def inertia_regressor(u: np.ndarray) -> np.ndarray:
    """The 6x10 matrix K(u) with ``spatial_inertia(pi) @ u == K(u) @ pi`` for every pi.

    From ``I u = [I_O w + h x v; m v + w x h]`` for ``u = [w; v]``.
    """
    w, v = u[:3], u[3:]
    out = np.zeros((6, 10))
    out[3:, 0] = v
    out[:3, 1:4] = -skew(v)
    out[3:, 1:4] = skew(w)
    wx, wy, wz = w
    out[:3, 4:10] = [
        [wx, wy, 0.0, wz, 0.0, 0.0],
        [0.0, wx, wy, 0.0, wz, 0.0],
        [0.0, 0.0, 0.0, wx, wy, wz],
    ]
    return out


def coriolis_factor(inertia: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The body-level factor B(I, v) of Echeandia & Wensing (2021), eq. (19).

    ``B = 1/2 (v x* I - I v x + (I v) xbar)`` where ``(f xbar) u = u x* f``. It satisfies ``B v = v x* I v``
    (the velocity-product wrench) and ``B + B^T = d/dt I`` for an inertia moving with velocity v, which is
    what makes the assembled Coriolis matrix satisfy ``M_dot - 2 C`` skew-symmetric (paper eq. 3.1).
    """
    f = inertia @ v
    fbar = np.zeros((6, 6))
    fbar[:3, :3] = -skew(f[:3])
    fbar[:3, 3:] = -skew(f[3:])
    fbar[3:, :3] = -skew(f[3:])
    return 0.5 * (force_cross(v) @ inertia - inertia @ motion_cross(v) + fbar)
