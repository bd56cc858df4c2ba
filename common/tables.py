"""Strict reading of the tables of TOML and JSON files (rig files, motion files, dataset configs): an unknown
key or a value of the wrong type is refused in one line that names the file, the place and the allowed keys
— never ignored, never silently converted."""

from __future__ import annotations

import math

import tomllib

from common.errors import ConfigError

__all__ = ["reject_unknown", "number", "read_toml"]


def reject_unknown(table: dict, allowed: tuple[str, ...], where: str,
                   error: type[Exception] = ConfigError) -> None:
    """Raise ``error("{where}: unknown key 'k'; allowed: …")`` for the first key of ``table`` (sorted) that
    is not in ``allowed``."""
    extra = sorted(set(table) - set(allowed))
    if extra:
        raise error(f"{where}: unknown key {extra[0]!r}; allowed: {', '.join(allowed)}")


def number(value, what: str, where: str, error: type[Exception] = ConfigError) -> float:
    """``value`` as a float when it is a finite int or float (not a bool), else ``error`` naming ``what``."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise error(f"{where}: {what} must be a number, got {value!r}")
    return float(value)


def read_toml(path: str, what: str, example: str, error: type[Exception] = ConfigError) -> dict:
    """The TOML document at ``path`` (a ``what``: "dataset config", "motion file", …), or ``error`` saying
    why not: missing (then naming ``example``, a file to start from), unreadable, or not TOML (its line)."""
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise error(f"{what} {path} does not exist; give a TOML file (example: {example})") from None
    except OSError as exc:
        raise error(f"{what} {path} cannot be read ({exc.strerror or exc})") from None
    except tomllib.TOMLDecodeError as exc:  # its message ends "(at line L, column C)"
        raise error(f"{what} {path} is not valid TOML: {exc}; fix that line") from None
    except UnicodeDecodeError:
        raise error(f"{what} {path} is not valid TOML (not UTF-8 text)") from None
