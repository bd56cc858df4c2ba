"""JSON files as camarray writes and reads them: written atomically (a temporary file renamed into place, so
that a reader never sees half a file), read with one clear error when missing or unreadable."""

from __future__ import annotations

import contextlib
import json
import os

from common.errors import InputError

__all__ = ["read_json", "read_json_object", "write_json", "write_atomic"]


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
    write_atomic(path, (json.dumps(data, indent=1, sort_keys=False) + "\n").encode())


def write_atomic(path: str, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file renamed into place: a reader sees the old file or
    the whole new one. On a failed write (a full disk) the temporary file is removed and the OSError raised."""
    tmp = path + ".partial"
    try:
        with open(tmp, "wb") as f:
            f.write(data)
    except OSError:
        with contextlib.suppress(OSError):
            os.remove(tmp)
        raise
    os.replace(tmp, path)
