"""The rich console every command prints through.

On a terminal rich uses its width. Off a terminal (a pipe, a file, a CI log) rich would assume 80
columns and cut paths and table cells (``runs_kin/stacked_mono.m…``): there the width is wide
enough that nothing is cut, unless ``COLUMNS`` says otherwise.
"""

from __future__ import annotations

import os
import sys
from typing import IO

#: columns off a terminal: lines are as long as their content (tables do not expand to it)
UNCUT_WIDTH = 1000


def make_console(*, stderr: bool = False, file: IO[str] | None = None):
    """A ``rich.console.Console`` writing to stdout.

    Args:
        stderr: write to stderr instead.
        file: write there instead (None: stdout or stderr).
    """
    from rich.console import Console

    stream = file if file is not None else (sys.stderr if stderr else sys.stdout)
    tty = hasattr(stream, "isatty") and stream.isatty()
    width = None if tty or "COLUMNS" in os.environ else UNCUT_WIDTH
    return Console(file=file, stderr=stderr, highlight=False, width=width)
