"""Small validators shared by the parameter dataclasses: each error names the field and the value."""

from __future__ import annotations

import math

import numpy as np

from detector.exceptions import InvalidParameterError

__all__ = [
    "finite",
    "positive",
    "non_negative",
    "non_negative_int",
    "positive_int",
    "vector",
    "per_joint",
    "per_joint_vector",
    "flag",
    "show",
    "fail",
]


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


def _is_number(value: object) -> bool:
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool | np.bool_)


def per_joint(
    owner: str,
    name: str,
    value: object,
    n: int | None = None,
    minimum: float | None = None,
    strict: bool = True,
) -> float | tuple[float, ...]:
    """A per-joint setting as the user wrote it: one number (the same on every joint) or one per joint.

    The one rule of the package for such settings (gains k [1/s], thresholds [N m], friction ...): a number
    gives a float, a sequence (list, tuple, 1-D array) a tuple of floats, even of one entry.

    Args:
        owner, name: what the errors name (``MomentumConfig.k``, ``--k``).
        value: the setting.
        n: the number of joints a sequence must have; None: any (non-empty) length, the caller checking it
            against its arm later.
        minimum: each entry must be > ``minimum`` (``strict``) or >= it; None: any finite number.

    Raises:
        InvalidParameterError: not a number nor a sequence of numbers, empty, of another length than n, or
            an entry that is not finite or not above ``minimum``; naming the entry (``k[1]``) in a sequence.
    """
    if _is_number(value):
        return _bounded(owner, name, finite(owner, name, value), minimum, strict)
    if isinstance(value, str | bytes) or (isinstance(value, np.ndarray) and value.ndim != 1):
        raise fail(owner, name, f"must be a number or one per joint, got {show(value)}")
    try:
        items = tuple(value)  # type: ignore[arg-type]
    except TypeError as exc:
        raise fail(owner, name, f"must be a number or one per joint, got {show(value)}") from exc
    if not items:
        raise fail(owner, name, "must be a number or one per joint, got []")
    if n is not None and len(items) != n:
        raise fail(owner, name, f"must have one entry per joint ({n}), got {show(items)}")
    return tuple(
        _bounded(owner, f"{name}[{i}]", finite(owner, f"{name}[{i}]", v), minimum, strict) for i, v in enumerate(items)
    )


def per_joint_vector(
    owner: str, name: str, value: object, n: int, minimum: float | None = None, strict: bool = True
) -> np.ndarray:
    """The n-vector of a per-joint setting (:func:`per_joint`): one number stands for n equal ones."""
    checked = per_joint(owner, name, value, n, minimum, strict)
    return np.full(n, checked) if isinstance(checked, float) else np.array(checked, dtype=float)


def _bounded(owner: str, name: str, v: float, minimum: float | None, strict: bool) -> float:
    if minimum is not None and (v <= minimum if strict else v < minimum):
        raise fail(owner, name, f"must be {'>' if strict else '>='} {minimum:g}, got {show(v)}")
    return v
