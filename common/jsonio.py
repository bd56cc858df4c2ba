"""JSON files as camarray writes and reads them: written atomically (a temporary file renamed into place, so
that a reader never sees half a file), read with one clear error when missing or unreadable."""

from __future__ import annotations

import json
import os

from common.errors import InputError

__all__ = ["read_json", "read_json_object", "write_json"]


def read_json(path: str, error: type[Exception] = InputError, message: str | None = None):
    """The JSON at ``path``, or ``error(message)`` when it is missing or unreadable (``message`` defaults to
    one naming the file)."""
    try:
        with open(path) as f:
            return json.load(f)  # the score files carry NaN: Python's reader takes it
    except FileNotFoundError:
        raise error(message or f"{path} is missing; give a directory that has it") from None
    except (OSError, ValueError) as exc:
        raise error(message or f"{path} cannot be read as JSON ({exc}); regenerate it") from None


def read_json_object(path: str, required: bool = False) -> dict | None:
    """A JSON object from ``path``; None when it is missing, unreadable or not an object, unless
    ``required`` (then an :class:`~common.errors.InputError` saying which)."""
    try:
        data = read_json(path)
    except InputError:
        if required:
            raise
        return None
    if not isinstance(data, dict):
        if required:
            raise InputError(f"{path} holds no JSON object; regenerate it")
        return None
    return data


def write_json(path: str, data) -> None:
    """Write JSON atomically (temporary file + rename)."""
    tmp = path + ".partial"
    with open(tmp, "w") as f:
        json.dump(data, f, indent=1, sort_keys=False)
        f.write("\n")
    os.replace(tmp, path)
