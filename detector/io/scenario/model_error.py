"""``model_error``: how wrong a detector's or the controller's model of the arm is (scaled links)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import numpy as np

from detector.exceptions import InvalidParameterError
from detector.io.scenario.reader import Reader, guard
from detector.robot.arm import ArmParams
from detector.robot.description import SerialArm

__all__ = ["with_model_error", "read_model_error"]


def with_model_error(arm: ArmParams | SerialArm, error: float | Mapping[str, Any]) -> ArmParams | SerialArm:
    """A nominal model that is wrong: ``arm`` with its links' masses, centres of mass and inertias scaled.

    The factors multiply the arm's own ``mass_scale``, ``com_scale`` and ``inertia_scale`` (an error of 0
    leaves ``arm`` as it is); a :class:`SerialArm` (a robot read from a URDF) has its links scaled by them
    (:meth:`SerialArm.scaled`).

    Args:
        arm: the true arm.
        error: a fraction (0.3: every link's mass, centre-of-mass offset and inertia x 1.3), or a table
            ``{"mass": [e1, ..., en], "com": [...], "inertia": [...]}`` of per-link fractions (missing ones
            0), or ``{"random": P, "seed": S}``: each of the 3 n factors drawn uniformly in [1 - P, 1 + P].

    Raises:
        InvalidParameterError: a fraction that is not a number > -1, an unknown key, a bad seed.
    """

    def fraction(value: Any, where: str) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value <= -1.0:
            problem = f"must be a fraction > -1, got {value!r}"
            raise InvalidParameterError(f"{where} {problem}", field=where, problem=problem)
        return float(value)

    n = arm.n
    if isinstance(error, Mapping):
        keys = set(error)
        if "random" in keys:
            if keys - {"random", "seed"}:
                raise InvalidParameterError(f"model_error: 'random' goes with 'seed' only, got keys {sorted(keys)}")
            spread = fraction(error["random"], "model_error.random")
            if not 0.0 <= spread < 1.0:
                raise InvalidParameterError(f"model_error.random must be in [0, 1), got {spread!r}")
            seed = error.get("seed", 0)
            if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
                raise InvalidParameterError(f"model_error.seed must be a whole number >= 0, got {seed!r}")
            factors = 1.0 + np.random.default_rng(seed).uniform(-spread, spread, (3, n))
        else:
            unknown = keys - {"mass", "com", "inertia"}
            if unknown:
                name = sorted(unknown)[0]
                hint = "needs 'random'" if name == "seed" else "is unknown (mass, com, inertia, or random and seed)"
                raise InvalidParameterError(f"model_error.{name} {hint}")
            factors = np.ones((3, n))
            for row, key in enumerate(("mass", "com", "inertia")):
                values = error.get(key, (0.0,) * n)
                if not isinstance(values, list | tuple) or len(values) != n:
                    raise InvalidParameterError(f"model_error.{key} must be {n} fractions, got {values!r}")
                factors[row] = [1.0 + fraction(v, f"model_error.{key}[{i}]") for i, v in enumerate(values)]
    else:
        factors = np.full((3, n), 1.0 + fraction(error, "model_error"))
    if isinstance(arm, SerialArm):  # a described arm (a URDF's) has no scale fields: its links are scaled
        return arm.scaled(
            mass=tuple(float(f) for f in factors[0]),
            com=tuple(float(f) for f in factors[1]),
            inertia=tuple(float(f) for f in factors[2]),
        )
    return replace(
        arm,
        mass_scale=tuple(float(a * f) for a, f in zip(arm.mass_scale, factors[0], strict=True)),
        com_scale=tuple(float(a * f) for a, f in zip(arm.com_scale, factors[1], strict=True)),
        inertia_scale=tuple(float(a * f) for a, f in zip(arm.inertia_scale, factors[2], strict=True)),
    )


def read_model_error(reader: Reader, default: float | dict = 0.0) -> float | dict:
    """``model_error``: a fraction, or a table (per-link fractions, or random with a seed)."""
    if not reader.has("model_error"):
        return default
    value = reader.raw("model_error")
    if isinstance(value, dict):
        guard(reader, "model_error", lambda: with_model_error(ArmParams(), value))
        return value
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise reader.error("model_error", f"must be a fraction or a table, got {value!r}")
    return float(value)
