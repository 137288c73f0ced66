r"""Base (identifiable) parameters from the standard ones, by QR of a stacked random regressor.

Method (Gautier 1990, "Numerical calculation of the base inertial parameters of robots"): stack the
standard regressor ``Y_std(q, qd, qdd)`` at a fixed set of random states into ``W`` (3 rows per state),
take the columns in a chosen priority order and decompose ``W = Q R``. A column whose ``|R_kk|`` is
negligible lies in the span of the columns before it: its parameter cannot be identified alone and is
*grouped* into the kept ones. Writing the kept columns as ``W_1`` and the grouped ones as
``W_2 = W_1 B`` (least squares, exact to round-off), every torque is

.. math:: Y_{std}\,\pi = Y_1 (\pi_1 + B \pi_2) = Y_1 X,

so the base regressor is a column selection of the standard one and ``X = pi_1 + B pi_2``. The coefficients
of B are products of DH lengths (``a_2``, ``a_2^2`` ...): they depend only on the geometry, not on masses.

The priority order keeps rotational inertias and first moments ahead of masses and of ``I_yy`` of the
distal links, so that the grouping reads like Khalil's closed-form rules (``ZZ1R = Izz1 + Iyy2 + ...``).
Parameters whose columns are identically zero (link 1's mass, for one) are dropped, which is the same as
grouping them with coefficient 0.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["BaseParameters", "STANDARD_NAMES", "standard_names", "find_base_parameters"]

_LINK_NAMES = ("m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")


def standard_names(n: int) -> tuple[str, ...]:
    """Names of the 13 n standard parameters of an n-joint arm, in ``standard_parameters()`` order."""
    return (
        tuple(f"{name}{i + 1}" for i in range(n) for name in _LINK_NAMES)
        + tuple(f"fv{i + 1}" for i in range(n))
        + tuple(f"fc{i + 1}" for i in range(n))
        + tuple(f"Ia{i + 1}" for i in range(n))
    )


STANDARD_NAMES: tuple[str, ...] = standard_names(3)
"""Names of the 39 standard parameters of the paper's 3R arm."""

# Priority within a link for the QR: earlier columns are kept when a group forms.
_PRIORITY = ("Izz", "Ixx", "Ixy", "Ixz", "Iyz", "mx", "my", "Iyy", "mz", "m")
_N_SAMPLES = 40
_SEED = 20240909  # the paper's date: any fixed seed works, fixing it makes X reproducible to the bit
_RELATIVE_TOL = 1e-9


@dataclass(frozen=True)
class BaseParameters:
    """The base parameter set of one arm geometry.

    Attributes:
        columns: indices of the kept standard parameters (columns of the n x 13n standard regressor), in
            the order of X.
        combination: the c x 13n matrix ``P`` with ``X = P @ pi_std``.
        names: a name for each base parameter: the kept standard parameter's name with an ``R`` suffix
            when others are grouped into it.
    """

    columns: tuple[int, ...]
    combination: np.ndarray
    names: tuple[str, ...]
    standard: tuple[str, ...] = STANDARD_NAMES

    @property
    def size(self) -> int:
        """The number c of base parameters."""
        return len(self.columns)

    def from_standard(self, pi: np.ndarray) -> np.ndarray:
        """X = P pi for a 13n-vector of standard parameters."""
        return self.combination @ pi

    def definitions(self, precision: int = 6) -> list[str]:
        """Each base parameter written out, e.g. ``'Izz1R = Izz1 + Iyy2 + 0.25*m3'``."""
        out = []
        for k, name in enumerate(self.names):
            terms = []
            for col in np.flatnonzero(self.combination[k]):
                coef = float(self.combination[k, col])
                label = self.standard[col]
                if np.isclose(coef, 1.0):
                    terms.append(f"+ {label}")
                elif np.isclose(coef, -1.0):
                    terms.append(f"- {label}")
                else:
                    sign = "-" if coef < 0 else "+"
                    terms.append(f"{sign} {abs(coef):.{precision}g}*{label}")
            expr = " ".join(terms)
            out.append(f"{name} = {expr[2:] if expr.startswith('+ ') else expr}")
        return out


def find_base_parameters(
    standard_regressor: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray],
    n: int = 3,
    coulomb: bool = True,
    armature: bool = False,
) -> BaseParameters:
    """Find the base parameters of an arm from its standard regressor (the QR method above).

    Args:
        standard_regressor: ``(q, qd, qdd) -> n x 13n`` standard regressor, the columns in
            :func:`standard_names` order.
        n: the number of joints.
        coulomb: keep the Coulomb levels ``f_c`` (each is a base parameter of its own: ``tanh(qd_j / w)``
            is in the span of no other column); False drops them, the paper's viscous-only eq. 2.2.
        armature: keep the armatures ``I_a`` (column ``qdd_j`` on row j; a joint whose axis is fixed in the
            world, the first one, has it grouped with its link's inertia about that axis); False drops them.

    Returns:
        The kept columns, the combination matrix and the names.
    """
    rng = np.random.default_rng(_SEED)
    rows = [
        standard_regressor(rng.uniform(-np.pi, np.pi, n), rng.uniform(-3, 3, n), rng.uniform(-10, 10, n))
        for _ in range(max(_N_SAMPLES, 4 * n))
    ]
    w = np.vstack(rows)
    n_std = w.shape[1]
    if not coulomb:  # a zero column is dropped below, as link 1's mass is
        w[:, 11 * n : 12 * n] = 0.0
    if not armature:
        w[:, 12 * n :] = 0.0
    order = [10 * link + _LINK_NAMES.index(name) for link in range(n) for name in _PRIORITY] + list(
        range(10 * n, n_std)
    )
    _, r = np.linalg.qr(w[:, order])
    diag = np.abs(np.diag(r))
    scale = np.linalg.norm(w, axis=0).max()
    kept = sorted(order[k] for k in range(len(order)) if diag[k] > _RELATIVE_TOL * scale)
    grouped = [c for c in range(n_std) if c not in kept and np.linalg.norm(w[:, c]) > _RELATIVE_TOL * scale]
    w1 = w[:, kept]
    combination = np.zeros((len(kept), n_std))
    combination[:, kept] = np.eye(len(kept))
    if grouped:
        coef, *_ = np.linalg.lstsq(w1, w[:, grouped], rcond=None)
        coef[np.abs(coef) < 1e-10] = 0.0
        combination[:, grouped] = coef
    combination.flags.writeable = False  # shared by every model of this geometry
    standard = standard_names(n)
    names = tuple(standard[c] + ("R" if np.count_nonzero(combination[k]) > 1 else "") for k, c in enumerate(kept))
    return BaseParameters(columns=tuple(kept), combination=combination, names=names, standard=standard)
