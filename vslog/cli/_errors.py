"""What the command line says of a library error (one line, exit 2).

The library's errors speak Python: :class:`vslog.errors.InvalidValue` names the parameter,
:class:`vslog.errors.OutputExists` says ``force=True``, the viewer's errors say what failed. Here
each becomes the option that answers it: a command module's ``OPTION_OF`` (parameter -> option),
else the option whose destination is the parameter, and the hints of :data:`HINTS`.
"""

from __future__ import annotations

import argparse
import importlib

from vslog.errors import BadInput, InvalidValue, OutputExists

#: (library error class name, command) -> what the command line adds: the option that answers it
HINTS = {
    ("ViewerExited", "view"): "use --save FILE.rrd or --serve instead",
    ("ViewerExited", "run"): "use --rerun save or --rerun serve instead",
    ("PortUnavailable", "view"): "pick another with --serve PORT",
    ("PortUnavailable", "run"): "pick another with --rerun serve PORT",
}


def option_of(name: str, args: argparse.Namespace) -> str:
    """The command-line option of the library's parameter ``name`` for this command."""
    module = getattr(args, "_module", None)
    mapping = getattr(importlib.import_module(module), "OPTION_OF", {}) if module else {}
    if name in mapping:
        return mapping[name]
    parser = getattr(args, "_parser", None)
    for action in getattr(parser, "_actions", ()):
        if action.dest == name and action.option_strings:
            return max(action.option_strings, key=len)
    return name


def message(exc: BadInput | InvalidValue, args: argparse.Namespace) -> str:
    """The one line the command prints for ``exc``."""
    if isinstance(exc, OutputExists):
        return f"{exc.path} exists; not overwriting it (use --force)"
    if isinstance(exc, InvalidValue):
        return f"{option_of(exc.name, args)} {exc.problem}"
    hint = HINTS.get((type(exc).__name__, getattr(args, "command", "")))
    return f"{exc}; {hint}" if hint else str(exc)
