"""Writing outputs so that a failure (a full disk, a kill) never leaves a file that looks complete.

Each output is written under a temporary name in its own directory and renamed into place
when whole (a rename within a directory is atomic and needs no space); on failure the
temporary file is removed. Write errors become one line (:func:`write_error`) naming the
path and, for a full disk, "no space left on device".
"""

from __future__ import annotations

import errno
import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from .errors import BadInput

_NO_SPACE = (errno.ENOSPC, errno.EDQUOT)


def os_error_in(exc: BaseException | None) -> OSError | None:
    """The OSError behind ``exc`` (itself, or its cause/context chain), or None."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, OSError) and exc.errno is not None:
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


def is_no_space(exc: BaseException | None) -> bool:
    """Whether ``exc`` comes from a full disk (or quota)."""
    err = os_error_in(exc)
    return err is not None and err.errno in _NO_SPACE


def write_error(path: str | os.PathLike, exc: BaseException) -> BadInput:
    """The one-line error of a failed write of ``path``."""
    err = os_error_in(exc)
    if err is not None and err.errno in _NO_SPACE:
        return BadInput(f"{path}: no space left on device")
    why = (err.strerror if err is not None else None) or str(exc) or type(exc).__name__
    return BadInput(f"cannot write {path}: {why}")


def temporary_name(path: str | os.PathLike) -> Path:
    """A hidden sibling of ``path`` for this process, same suffix: ``.STEM.PID.tmp.SUFFIX``
    (``x.rrd`` -> ``.x.1234.tmp.rrd``: tools that go by the suffix still take it)."""
    path = Path(path)
    return path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")


@contextmanager
def replacing(path: str | os.PathLike) -> Iterator[Path]:
    """``with replacing(p) as tmp: write tmp`` -> ``tmp`` renamed to ``p`` on success, removed
    on any failure (then re-raised)."""
    path = Path(path)
    tmp = temporary_name(path)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write a text file whole or not at all; the directory is created.

    Args:
        path: the file.
        text: its text, written as UTF-8.

    Raises:
        BadInput: a failed write (:func:`write_error`, one line).
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with replacing(path) as tmp:
            with open(tmp, "w", encoding="utf-8") as f:
                f.write(text)
    except OSError as exc:
        raise write_error(path, exc) from None


@contextmanager
def staged_directory(out_dir: str | os.PathLike) -> Iterator[Path]:
    """``with staged_directory(d) as tmp: write files under tmp`` -> the files moved into ``d``
    (created) on success; on failure ``tmp`` is removed, and ``d`` too if this made it and it
    is still empty. Files of ``d`` that the new ones do not replace are left alone."""
    out_dir = Path(out_dir)
    tmp = temporary_name(out_dir)
    made = not out_dir.exists()
    try:
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir(parents=True)
        yield tmp
        for src in sorted(tmp.rglob("*")):
            if src.is_file():
                dst = out_dir / src.relative_to(tmp)
                dst.parent.mkdir(parents=True, exist_ok=True)
                os.replace(src, dst)
    except BaseException:
        if made and out_dir.is_dir() and not any(out_dir.iterdir()):
            out_dir.rmdir()
        raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
