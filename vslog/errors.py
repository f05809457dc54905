"""Errors that mean "bad input": the CLI prints them as one line and exits with code 2.

The library's messages speak Python (a parameter's name, ``force=True``); the CLI says which
option answers them (``vslog.cli._errors``).
"""

from __future__ import annotations


class BadInput(ValueError):
    """An input the user can fix: an unreadable file, a bad option or value."""


class InvalidValue(ValueError):
    """A value refused by the object that owns it (a law's gain, a config field). ``name`` is the
    owner's name for it and ``problem`` what is wrong, so that a caller can name it in its own
    words: the CLI says ``--lambda`` where the law says ``lam``."""

    def __init__(self, name: str, problem: str) -> None:
        super().__init__(f"{name} {problem}")
        self.name, self.problem = name, problem


class OutputExists(BadInput):
    """An output that exists and that overwriting was not asked for (``force=True`` overwrites)."""

    def __init__(self, path: object) -> None:
        super().__init__(f"{path} exists; not overwriting it (force=True overwrites)")
        self.path = path
