"""Typed access to a TOML table (:class:`Reader`), naming the key and the file in every error, and the
building of a frozen dataclass from a table's keys (:func:`dataclass_from`)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

from detector._validate import per_joint
from detector.exceptions import ConfigError, InvalidParameterError

__all__ = ["Reader", "BROADCAST", "attribute", "guard", "dataclass_from"]


class Reader:
    """Typed access to one TOML table, recording which keys were used."""

    def __init__(self, table: Mapping[str, Any], where: str, source: str, base_dir: Path | None = None) -> None:
        self.table, self.where, self.source, self.base_dir = dict(table), where, source, base_dir
        self.used: set[str] = set()

    def _key(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def error(self, key: str, message: str) -> ConfigError:
        return ConfigError(f"{self.source}: key '{self._key(key)}': {message}")

    def has(self, key: str) -> bool:
        return key in self.table

    def raw(self, key: str) -> Any:
        self.used.add(key)
        return self.table[key]

    def number(self, key: str, default: float | None = None) -> float | None:
        if key not in self.table:
            return default
        value = self.raw(key)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(key, f"must be a number, got {value!r}")
        return float(value)

    def integer(self, key: str, default: int | None = None) -> int | None:
        if key not in self.table:
            return default
        value = self.raw(key)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"must be a whole number, got {value!r}")
        return value

    def string(self, key: str, default: str | None = None) -> str | None:
        if key not in self.table:
            return default
        value = self.raw(key)
        if not isinstance(value, str):
            raise self.error(key, f"must be a string, got {value!r}")
        return value

    def numbers(self, key: str, n: int | None = 3, allow_scalar: bool = False) -> tuple[float, ...] | None:
        """A list of ``n`` numbers (of any length for None, the caller checking it); where ``allow_scalar``, a
        per-joint setting (:meth:`per_joint`) written out for n joints."""
        if key not in self.table:
            return None
        if allow_scalar:
            value = self.per_joint(key, n)
            return value if isinstance(value, tuple) else (value,) * (n or 1)
        value = self.raw(key)
        what = f"a list of {n} numbers" if n is not None else "a list of numbers"
        if not isinstance(value, list) or (len(value) != n if n is not None else not value):
            raise self.error(key, f"must be {what}, got {value!r}")
        for v in value:
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise self.error(key, f"must be {what}, got {value!r}")
        return tuple(float(v) for v in value)

    def per_joint(self, key: str, n: int | None = None) -> float | tuple[float, ...] | None:
        """One number (every joint) or a list of one per joint, of ``n`` entries if given
        (:func:`detector._validate.per_joint`); the bounds are the config class's to check."""
        if key not in self.table:
            return None
        value = self.raw(key)
        if not isinstance(value, list | int | float) or isinstance(value, bool):
            raise self.error(key, f"must be a number or a list of numbers, one per joint, got {value!r}")
        try:
            return per_joint(self.where or "scenario", key, value, n)
        except InvalidParameterError as exc:
            raise self.error(exc.field or key, exc.problem) from exc

    def table_(self, key: str) -> Reader | None:
        if key not in self.table:
            return None
        value = self.raw(key)
        if not isinstance(value, dict):
            raise self.error(key, f"must be a table, got {value!r}")
        return Reader(value, self._key(key), self.source, self.base_dir)

    def finish(self) -> None:
        unknown = sorted(set(self.table) - self.used)
        if unknown:
            raise self.error(unknown[0], "unknown key")


# One number: the same for every joint.
BROADCAST = (
    "k",
    "thresholds",
    "viscous_friction_rate",
    "coulomb_friction",
    "viscous_friction",
    "radii",
    "mass_scale",
    "com_scale",
    "inertia_scale",
)


def attribute(
    reader: Reader, exc: InvalidParameterError, fallback: str | None = None, rename: Mapping[str, str] | None = None
) -> ConfigError:
    """The error of a value a dataclass refused, naming the key of ``reader`` it came from.

    The field the exception names (``force_world[0]``) is the key (``force_N[0]``, through ``rename``) when
    the table has it; else ``fallback``; else the table itself with the full message.
    """
    field_name = exc.field or ""
    base = field_name.split("[", 1)[0].split(".", 1)[0]
    key = (rename or {}).get(base, base)
    if base and reader.has(key):
        rest = field_name[len(base) :]
        if rest.startswith("[") and not isinstance(reader.table[key], list):
            rest = rest.split("]", 1)[1]  # one number for every joint: its key, without an index
        return reader.error(key + rest, exc.problem)
    if fallback is not None:
        return reader.error(fallback, str(exc))
    return ConfigError(f"{reader.source}: [{reader.where or 'top level'}] {exc}")


def guard(reader: Reader, key: str, make: Any, rename: Mapping[str, str] | None = None) -> Any:
    """``make()``, its :class:`InvalidParameterError` named after the key it came from (``key`` if unknown)."""
    try:
        return make()
    except InvalidParameterError as exc:
        raise attribute(reader, exc, key, rename) from exc


def _field_default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    return f.default_factory()  # type: ignore[misc]


def _per_joint_field(f: dataclasses.Field) -> bool:
    """Whether a config field is a per-joint setting: one number or one per joint."""
    return f.name in BROADCAST or f.type == "float | tuple[float, ...]"


def dataclass_from(
    reader: Reader, cls: type, base: Any = None, skip: tuple[str, ...] = (), joints: int | None = None
) -> Any:
    """Build ``cls`` (a frozen dataclass) from the keys of ``reader`` matching its fields, over ``base``.

    A per-joint field (:func:`_per_joint_field`) takes one number or one per joint, ``joints`` of them if
    given (else the class checks the count against its arm); a tuple of fixed length keeps its length."""
    kwargs = {}
    for f in fields(cls):
        if f.name in skip or not reader.has(f.name):
            continue
        default = getattr(base, f.name) if base is not None else _field_default(f)
        if _per_joint_field(f):
            value = reader.per_joint(f.name, joints)
            # A tuple field keeps a tuple: one number stands for as many entries as its default has.
            kwargs[f.name] = (
                (value,) * len(default) if isinstance(default, tuple) and isinstance(value, float) else value
            )
        elif isinstance(default, tuple):
            kwargs[f.name] = reader.numbers(f.name, len(default))
        elif isinstance(default, bool):
            kwargs[f.name] = reader.raw(f.name)
        elif isinstance(default, str):
            kwargs[f.name] = reader.string(f.name)
        elif isinstance(default, int):
            kwargs[f.name] = reader.integer(f.name)
        else:
            kwargs[f.name] = reader.number(f.name)
    try:
        return replace(base, **kwargs) if base is not None else cls(**kwargs)
    except InvalidParameterError as exc:
        raise attribute(reader, exc) from exc
