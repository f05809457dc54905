"""The progress bar of a command whose library reports progress as ``progress(done, total)``
(``vslog import``, ``vslog export --ros2``): drawn on stderr, on a terminal only."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator


@contextlib.contextmanager
def progress_bar(label: str, *, disabled: bool = False) -> Iterator[Callable[[int, int], None]]:
    """A rich bar on stderr; yields the callback ``progress(done, total)`` to hand to the library.

    Args:
        label: the bar's label.
        disabled: no bar (nor when stderr is not a terminal: the callback then does nothing visible).
    """
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    from vslog.cli._console import make_console

    console = make_console(stderr=True)
    with Progress(TextColumn(label), BarColumn(), MofNCompleteColumn(), TextColumn("ETA"), TimeRemainingColumn(),
                  console=console, disable=disabled or not console.is_terminal) as bar:
        task = bar.add_task(label, total=None)
        yield lambda done, total: bar.update(task, completed=done, total=total)
