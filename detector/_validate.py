"""Small validators shared by the parameter dataclasses: each error names the field and the value."""

from __future__ import annotations

import math

from detector.exceptions import InvalidParameterError

__all__ = ["finite", "positive", "non_negative", "non_negative_int", "positive_int", "vector"]


def finite(owner: str, name: str, value: object) -> float:
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(f"{owner}.{name} must be a number, got {value!r}") from exc
    if not math.isfinite(v):
        raise InvalidParameterError(f"{owner}.{name} must be finite, got {value!r}")
    return v


def positive(owner: str, name: str, value: object) -> float:
    v = finite(owner, name, value)
    if v <= 0.0:
        raise InvalidParameterError(f"{owner}.{name} must be > 0, got {value!r}")
    return v


def non_negative(owner: str, name: str, value: object) -> float:
    v = finite(owner, name, value)
    if v < 0.0:
        raise InvalidParameterError(f"{owner}.{name} must be >= 0, got {value!r}")
    return v


def non_negative_int(owner: str, name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, int | float) or value != int(value) or value < 0:
        raise InvalidParameterError(f"{owner}.{name} must be a whole number >= 0, got {value!r}")
    return int(value)


def positive_int(owner: str, name: str, value: object) -> int:
    v = non_negative_int(owner, name, value)
    if v == 0:
        raise InvalidParameterError(f"{owner}.{name} must be a whole number >= 1, got {value!r}")
    return v


def vector(owner: str, name: str, value: object, n: int = 3, broadcast: bool = False) -> tuple[float, ...]:
    """n finite numbers; with ``broadcast`` a single number stands for n equal ones."""
    if broadcast and isinstance(value, int | float) and not isinstance(value, bool):
        value = (value,) * n
    if isinstance(value, str | bytes):
        raise InvalidParameterError(f"{owner}.{name} must be {n} numbers, got {value!r}")
    try:
        items = tuple(value)  # type: ignore[arg-type]
    except TypeError as exc:
        raise InvalidParameterError(f"{owner}.{name} must be {n} numbers, got {value!r}") from exc
    if len(items) != n:
        raise InvalidParameterError(f"{owner}.{name} must have {n} entries, got {value!r}")
    return tuple(finite(owner, f"{name}[{i}]", v) for i, v in enumerate(items))
