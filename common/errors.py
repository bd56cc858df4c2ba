"""camarray's errors: one hierarchy, every message naming the problem and its fix.

:func:`camarray.cli.main` prints any :class:`CamarrayError` as one line, ``camarray: error: …``, and exits
with status 2 — never a traceback. Library callers catch :class:`CamarrayError` (or a subclass) the same way.
The built-in bases (``ValueError``, ``RuntimeError``) are kept so that code written against them still works.
"""

from __future__ import annotations

__all__ = ["CamarrayError", "ConfigError", "InputError", "SensorError", "CaptureError"]


class CamarrayError(Exception):
    """A user-facing failure; the message names the problem and the fix."""


class ConfigError(CamarrayError, ValueError):
    """A configuration value (option, config file, rig file, preset) is out of range or unknown."""


class InputError(ConfigError):
    """A file or directory given to a command is not what it must be (missing, wrong kind, unreadable)."""


class SensorError(CamarrayError, ValueError):
    """Bad sensor or host input: a preset, a register, an exposure, a capture or calibration the host reads."""


class CaptureError(CamarrayError, RuntimeError):
    """A capture cannot be written or read."""
