"""The rich console the table-printing commands share."""

from __future__ import annotations

import os
import sys


def console():
    """A rich console; logs and CI pages are wider than the 80 columns rich assumes off a terminal."""
    from rich.console import Console

    tty = sys.stdout.isatty()
    return Console(highlight=False, width=None if tty or "COLUMNS" in os.environ else 120)
