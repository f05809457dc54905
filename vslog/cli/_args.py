"""Argument types shared by the commands."""

from __future__ import annotations

import argparse
from pathlib import Path


def nonempty_path(text: str) -> Path:
    """A path option's value; an empty one is bad input (``Path("")`` would mean the current directory)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path (give a file or directory name)")
    return Path(text)
