"""Errors that mean "bad input": the CLI prints them as one line and exits with code 2."""

from __future__ import annotations


class BadInput(ValueError):
    """An input the user can fix: an unreadable file, a bad option or value."""
