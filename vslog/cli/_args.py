"""Argument types shared by the commands."""

from __future__ import annotations

import argparse
from pathlib import Path


def nonempty_path(text: str) -> Path:
    """A path option's value; an empty one is bad input (``Path("")`` would mean the current directory)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path (give a file or directory name)")
    return Path(text)


def port_pair(text: str) -> int:
    """A TCP port that has a neighbour: 1..65534 (``PORT`` and ``PORT + 1`` are both taken)."""
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a port number, got {text!r}") from None
    if not 0 < port < 65535:
        raise argparse.ArgumentTypeError(f"a port in 1..65534 (it takes PORT and PORT+1), got {port}")
    return port
