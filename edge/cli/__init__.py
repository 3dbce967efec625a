"""Thin command-line shells over the library (one module per console script).

Each CLI module defines ``build_parser()`` and ``main(argv=None) -> int`` and
wraps its body in :func:`run_cli`, which turns the project's errors into a
one-line message and the exit code of BRIEF §9.
"""

from __future__ import annotations

import sys
from collections.abc import Callable

from edge.errors import EdgeError

__all__ = ["run_cli"]


def run_cli(prog: str, body: Callable[[], int | None]) -> int:
    """Run ``body`` and map errors to exit codes.

    Args:
        prog: program name used as the message prefix (``edge-export``).
        body: the command's work; returns an exit code or None for 0.

    Returns:
        0 on success, ``EdgeError.exit_code`` (1 or 2) on a project error,
        130 on Ctrl-C. Other exceptions propagate: they are bugs.
    """
    try:
        code = body()
    except EdgeError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    return 0 if code is None else int(code)
