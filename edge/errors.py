"""The project's exception hierarchy.

Every error a user can cause (bad argument, unreadable input, invalid config)
is an :class:`EdgeError` subclass whose message is one line naming the bad
value and the fix. CLIs map them to exit codes (BRIEF §9): 2 for user errors,
1 for failures while working. Anything else that escapes is a bug and keeps
its traceback.
"""

from __future__ import annotations

__all__ = [
    "BackendError",
    "ConfigError",
    "EdgeError",
    "ExportError",
    "InputError",
]


class EdgeError(Exception):
    """Base class of the project's errors; ``exit_code`` is what a CLI returns."""

    exit_code: int = 1


class ConfigError(EdgeError, ValueError):
    """A config key, value or setup name is invalid (user error, exit 2)."""

    exit_code = 2


class InputError(EdgeError, ValueError):
    """An input file, argument, camera or tensor is unusable (user error, exit 2)."""

    exit_code = 2


class ExportError(EdgeError):
    """An export did not verify or could not be written (failure, exit 1)."""

    exit_code = 1


class BackendError(EdgeError):
    """A runtime backend failed: missing native library, lost device (exit 1)."""

    exit_code = 1
