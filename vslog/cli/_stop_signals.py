"""Signals that stop a command.

SIGINT (Ctrl-C) and SIGTERM during ``vslog run``: finish the current step, close the log
properly with ``stopped_reason = "interrupted"``, exit 130. A second signal stops at once
(KeyboardInterrupt: the log stays under its ``.partial.mcap`` name, readable up to its last flush).

:func:`interrupt_on`: SIGINT and SIGTERM (and SIGHUP) raise KeyboardInterrupt, so that ``finally``
blocks run: every command runs under ``interrupt_on(SIGINT, SIGTERM)`` (``vslog.cli.main``), so
that Ctrl-C and ``kill PID`` alike remove what a command was writing and exit 130; ``vslog view
--serve`` adds SIGHUP (its web-viewer child is never left behind)."""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
from collections.abc import Iterator

INTERRUPTED = "interrupted"
SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(KeyboardInterrupt):
    """The KeyboardInterrupt that vslog's signal handlers raise. A subclass, because CPython 3.11
    flags a plain KeyboardInterrupt that leaves an ``exec`` of source text (rosbags compiles its
    (de)serializers that way, lazily) as unhandled, and then ends the process by SIGINT (exit
    status -2, not 130) however the program itself exits; the flag tests the exact type."""


class StopRequest:
    """Set by the first signal; ``reason()`` is the experiment loop's ``stop`` callable."""

    def __init__(self) -> None:
        self.signal: int | None = None

    def reason(self) -> str | None:
        return INTERRUPTED if self.signal is not None else None

    def _handle(self, signum: int, frame) -> None:
        if self.signal is not None:
            raise Interrupted
        self.signal = signum
        print(f"vslog run: {signal.Signals(signum).name}: finishing the current step and closing the log "
              "(again to stop at once)", file=sys.stderr, flush=True)


@contextlib.contextmanager
def stop_on_signals() -> Iterator[StopRequest]:
    """Turn SIGINT and SIGTERM into a stop request within the block (main thread only; elsewhere
    the request simply never comes). The previous handlers are restored after it."""
    req = StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield req
        return
    # a signal the parent set to be ignored (a background job's SIGINT) stays ignored
    previous = {s: signal.signal(s, req._handle) for s in SIGNALS if signal.getsignal(s) is not signal.SIG_IGN}
    try:
        yield req
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


@contextlib.contextmanager
def interrupt_on(*signals: int) -> Iterator[None]:
    """Within the block, signals raise :class:`Interrupted` (a KeyboardInterrupt) as SIGINT does (main thread only).

    Args:
        *signals: the signal numbers; one the parent set to be ignored (``nohup``'s SIGHUP, a
            background job's SIGINT) stays ignored.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handle(signum: int, frame) -> None:
        raise Interrupted

    previous = {s: signal.signal(s, handle) for s in signals if signal.getsignal(s) is not signal.SIG_IGN}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
