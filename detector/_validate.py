"""Small validators shared by the parameter dataclasses: each error names the field and the value."""

from __future__ import annotations

import math

import numpy as np

from detector.exceptions import InvalidParameterError

__all__ = ["finite", "positive", "non_negative", "non_negative_int", "positive_int", "vector", "show", "fail"]


def show(value: object) -> str:
    """A value as the user would write it: ``-5.0``, never ``np.float64(-5.0)``; arrays as lists."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    elif isinstance(value, np.generic):
        value = value.item()
    elif isinstance(value, tuple | list):
        return "[" + ", ".join(show(v) for v in value) + "]"
    return repr(value)


def fail(owner: str, name: str, problem: str) -> InvalidParameterError:
    """``owner.name problem``, with ``name`` and ``problem`` kept apart for callers that rename the field."""
    return InvalidParameterError(f"{owner}.{name} {problem}", field=name, problem=problem)


def finite(owner: str, name: str, value: object) -> float:
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise fail(owner, name, f"must be a number, got {show(value)}") from exc
    if not math.isfinite(v):
        raise fail(owner, name, f"must be finite, got {show(value)}")
    return v


def positive(owner: str, name: str, value: object) -> float:
    v = finite(owner, name, value)
    if v <= 0.0:
        raise fail(owner, name, f"must be > 0, got {show(value)}")
    return v


def non_negative(owner: str, name: str, value: object) -> float:
    v = finite(owner, name, value)
    if v < 0.0:
        raise fail(owner, name, f"must be >= 0, got {show(value)}")
    return v


def non_negative_int(owner: str, name: str, value: object) -> int:
    whole = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if not whole or value != int(value) or value < 0:  # type: ignore[arg-type]
        raise fail(owner, name, f"must be a whole number >= 0, got {show(value)}")
    return int(value)


def positive_int(owner: str, name: str, value: object) -> int:
    try:
        v = non_negative_int(owner, name, value)
    except InvalidParameterError:
        v = 0
    if v == 0:
        raise fail(owner, name, f"must be a whole number >= 1, got {show(value)}")
    return v


def vector(owner: str, name: str, value: object, n: int = 3, broadcast: bool = False) -> tuple[float, ...]:
    """n finite numbers; with ``broadcast`` a single number stands for n equal ones."""
    if broadcast and isinstance(value, int | float) and not isinstance(value, bool):
        value = (value,) * n
    if isinstance(value, str | bytes):
        raise fail(owner, name, f"must be {n} numbers, got {show(value)}")
    try:
        items = tuple(value)  # type: ignore[arg-type]
    except TypeError as exc:
        raise fail(owner, name, f"must be {n} numbers, got {show(value)}") from exc
    if len(items) != n:
        raise fail(owner, name, f"must have {n} entries, got {show(value)}")
    return tuple(finite(owner, f"{name}[{i}]", v) for i, v in enumerate(items))


def flag(owner: str, name: str, value: object) -> bool:
    """A true/false setting: a bool, not a number or a string that looks like one."""
    if not isinstance(value, bool | np.bool_):
        raise fail(owner, name, f"must be true or false, got {show(value)}")
    return bool(value)
