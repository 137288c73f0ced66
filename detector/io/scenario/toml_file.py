"""Reading a TOML file (scenario, sweep, thresholds) into a table, with one-line errors for what is not one."""

from __future__ import annotations

import codecs
import tomllib
from pathlib import Path
from typing import Any

from detector.exceptions import ConfigError

__all__ = ["read_toml", "is_scenario_file"]

_TOML_LIMIT = 16 * 2**20  # [bytes]; the built-in scenario files are under 1 kB


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """Parse the TOML file ``path``; one-line :class:`ConfigError` naming the file for anything else.

    Refuses what cannot be read, binary files, text that is not UTF-8 (UTF-16 above all, as some editors
    save) and invalid TOML. ``what`` names the kind of file in the message (``scenario``, ``sweep`` ...).
    """
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{path}: the {what} file is a directory")
    try:
        with open(path, "rb") as f:
            raw = f.read(_TOML_LIMIT + 1)  # bounded: a device or a huge file is not read whole
    except OSError as exc:
        raise ConfigError(f"cannot read {what} file {str(path)!r}: {exc.strerror}") from exc
    if len(raw) > _TOML_LIMIT:
        raise ConfigError(f"{path}: the {what} file is larger than {_TOML_LIMIT // 2**20} MiB: not a {what} file")
    if raw.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE, codecs.BOM_UTF32_LE, codecs.BOM_UTF32_BE)):
        raise ConfigError(
            f"{path}: the {what} file is UTF-16 or UTF-32 text; TOML files must be UTF-8: save it as UTF-8"
        )
    if b"\x00" in raw:
        raise ConfigError(f"{path}: the {what} file is binary (it holds NUL bytes), not TOML text")
    try:
        text = raw.decode("utf-8").removeprefix("\ufeff")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise ConfigError(
            f"{path}: the {what} file is not UTF-8 text (byte 0x{raw[exc.start]:02x} on line {line}, "
            f"offset {exc.start}); "
            "TOML files must be UTF-8"
        ) from exc
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from exc


def is_scenario_file(name: str | Path) -> bool:
    """Whether a scenario named on the command line or in a sweep is a file (``*.toml``, or any file
    there is) rather than a built-in scenario's name."""
    return Path(name).suffix == ".toml" or Path(name).is_file()
